"""Warp kernels: neighbour search on cell-sorted arrays, interaction passes generated per effect plan,
the predictor-corrector integrator, reductions and recorder sampling."""
