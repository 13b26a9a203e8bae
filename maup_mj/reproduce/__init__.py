"""Regenerate the paper's experiments as CSV + PNG: ``maup-mj reproduce``.

What runs (every run is a trial of :mod:`maup_mj.distributed`, so ``--executor ray`` spreads
them over a cluster and a re-run skips the finished ones):

1. Training on the kinematic backend (built-in ``train`` trials): MAUP for every learning
   rate of Fig. 3 and soft-update rate of Fig. 4, DDPG at the base setting, the Table II
   widths, and MAUP + DDPG for every number of UAVs (Fig. 6) and speed (Fig. 8).
2. With the MuJoCo backend: training on physics from random initialisation (default physics:
   bemt rotor, stop waypoints) of every Fig. 3 / 4 setting, the DDPG base run (Fig. 5) and
   the Table II widths, and evaluations (built-in ``eval`` trials) of the kinematic-trained
   policies and of Random, Hover and Oracle in every setting of Figs. 6-8, on the kinematic
   backend and on the MuJoCo backend. Fig. 7 (number of slots) evaluates the
   policies trained with the base number of slots: the observation holds the elapsed
   fraction of the episode, and the per-slot optimum does not depend on T.
3. Aggregation into ``<out>``: one CSV and one PNG per figure and backend, Table II,
   ``summary.csv`` (the headline numbers), ``trials.csv`` (every trial with its cost),
   ``timing.csv`` and a generated ``README.md`` whose numbers all come from those CSVs.

Budgets (:data:`maup_mj.reproduce.budgets.BUDGETS`): ``quick`` (tests; numbers not
meaningful), ``default`` (384 episodes per kinematic run, 2 seeds; ``--backend both`` adds
the physics trainings) and ``paper`` (the paper's episode counts, for a cluster).

Energies are in J; ``ratio`` is energy over the oracle lower bound of the same setting and
always travels with ``out_of_area`` (a UAV that leaves stops spending energy, so ``ratio``
drops) and ``ratio_per_slot`` (energy per UAV-slot flown over the best slot energy).

Modules, one concept each: :mod:`~maup_mj.reproduce.budgets` (compute presets),
:mod:`~maup_mj.reproduce.plan` (the trials and the figures they serve),
:mod:`~maup_mj.reproduce.run` (running the stages), :mod:`~maup_mj.reproduce.aggregate`
(results to table rows), :mod:`~maup_mj.reproduce.figures` (CSV and PNG files),
:mod:`~maup_mj.reproduce.readme` (the generated README) and :mod:`~maup_mj.reproduce.cli`
(the subcommand).
"""
