"""Learning: MAUP (MADDPG), DDPG, Tiny MAUP sizing, pruning and export.

Modules (imported as ``maup_mj.train.<name>``):

* :mod:`~maup_mj.train.trainer` -- ``maup-mj train``: the training run, CleanRL style;
  :mod:`~maup_mj.train.train_args` its arguments, :mod:`~maup_mj.train.episodes` its
  training rounds and evaluations, :mod:`~maup_mj.train.run_log` its CSV / TensorBoard logs,
  :mod:`~maup_mj.train.resume` ``--resume``, :mod:`~maup_mj.train.warm_start` ``--init-from``
  and fresh learners.
* :mod:`~maup_mj.train.maddpg`, :mod:`~maup_mj.train.ddpg` -- the update rules.
* :mod:`~maup_mj.train.networks`, :mod:`~maup_mj.train.buffer` -- MLPs and replay.
* :mod:`~maup_mj.train.checkpoint` -- checkpoint format, validation, ``CheckpointPolicy``.
* :mod:`~maup_mj.train.prune` -- ``maup-mj prune``: L1 magnitude pruning, sparsity sweep.
* :mod:`~maup_mj.train.export` -- ``maup-mj export``: ONNX, int8 C
  (:mod:`~maup_mj.train.c_export`, :mod:`~maup_mj.train.quantisation`) and policy files.
* :mod:`~maup_mj.train.size` -- ``maup-mj size``: parameters, MACs and bytes per width.
* :mod:`~maup_mj.train.arguments` -- argparse options from the argument dataclasses.
"""
