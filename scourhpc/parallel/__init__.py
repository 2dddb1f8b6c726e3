"""Everything MPI: slab decomposition, halo exchange, migration, load balancing, one device per rank.

  mpiexec -n 4 scourhpc run dambreak3d --device auto        # rank r on cuda:<local rank mod GPUs>, else CPU

The solver (solver.py) runs on a rank-local particle set plus read-only halos through the slab strategy (slab.py:
halos.py, migration.py, overlap.py, state.py); the CLI enters through
`run.run_parallel` when launched under mpiexec. Modules: comm (interruptible MPI waits, failure channel),
decomp (slab geometry, cuts), kernels (the (cell, id) sort, halo and migration selection), buffers (pinned
staging), recorders (owner-summed gauges/probes/profiles), monitor (the serial stability checks, decided
collectively), config (environment settings, fault injection).
"""
