"""Learning: MAUP (MADDPG), DDPG, Tiny MAUP sizing, pruning and export.

Modules (imported as ``maup_mj.train.<name>``):

* :mod:`~maup_mj.train.trainer` -- ``maup-mj train``: the training run, CleanRL style.
* :mod:`~maup_mj.train.maddpg`, :mod:`~maup_mj.train.ddpg` -- the update rules.
* :mod:`~maup_mj.train.networks`, :mod:`~maup_mj.train.buffer` -- MLPs and replay.
* :mod:`~maup_mj.train.checkpoint` -- checkpoint format, validation, ``CheckpointPolicy``.
* :mod:`~maup_mj.train.prune` -- ``maup-mj prune``: L1 magnitude pruning, sparsity sweep.
* :mod:`~maup_mj.train.export` -- ``maup-mj export``: ONNX and int8 C.
* :mod:`~maup_mj.train.size` -- ``maup-mj size``: parameters, MACs and bytes per width.
"""
