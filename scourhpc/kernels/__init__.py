"""Warp kernels: neighbour search on cell-sorted arrays, interaction passes generated per effect plan,
the predictor-corrector integrator, reductions and recorder sampling."""

# The solver never differentiates its kernels: without adjoint code a plan compiles in about half the time
# (dambreak2d on the CPU: 13.4 s -> 6.9 s from an empty kernel cache to the end of a 9-step run).
FORWARD_ONLY = {"enable_backward": False}
