"""Everything MPI: slab decomposition, halo exchange, migration, load balancing, one device per rank.

The solver sees a rank-local particle set plus read-only halos (solver.py); the CLI enters through
`run.run_parallel` when launched under mpiexec. Settings and the fault-injection switch: config.py.
"""
