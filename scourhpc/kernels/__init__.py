"""Warp kernels: neighbour search on cell-sorted arrays, interaction passes generated per effect plan,
the predictor-corrector integrator, reductions and recorder sampling."""

# The solver never differentiates its kernels: without adjoint code a plan compiles in about half the time
# (dambreak2d on the CPU: 13.4 s -> 6.9 s to its first step from an empty kernel cache).
FORWARD_ONLY = {"enable_backward": False}
