"""Physical effects, one module each. Every module exposes Warp functions (compiled into the interaction
passes only when the scene's effect plan names the effect) and float64 numpy references for the tests."""
