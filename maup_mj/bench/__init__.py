"""Throughput benchmarks, one module per target of ``maup-mj bench TARGET`` (printed
figures, never asserted by tests):

* ``physics`` (:mod:`maup_mj.bench.physics`): bare MuJoCo against the full physics stack,
  and the training rate on MuJoCo;
* ``kinematic`` (:mod:`maup_mj.bench.kinematic`): the kinematic backend's step rates;
* ``render`` (:mod:`maup_mj.bench.render`): cameras, render settings and a short video;
* ``distributed`` (:mod:`maup_mj.bench.distributed`): a sweep on the local and Ray executors.

The registry of targets and the subcommand live in :mod:`maup_mj.bench.command`. Nothing is
imported here, so that each target loads only what it measures.
"""
