"""Sweeps of scourhpc runs over scene parameters (m, n, c, dx, ...): expansion, executors, collection."""

from scourhpc.sweep.spec import Parameter, SweepError, SweepSpec, load_sweep, parse_sweep

__all__ = ["Parameter", "SweepError", "SweepSpec", "load_sweep", "parse_sweep"]
