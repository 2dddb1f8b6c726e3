"""scourhpc: two-phase liquid-sediment SPH (Fourtakas & Rogers 2016) on NVIDIA Warp, with MPI slabs.

The Python API (api.py): `scourhpc.load`, `scourhpc.change`, `scourhpc.run` (a Run: directory, run.json,
gauges / profiles as xarray, snapshots). Imported on first use, so `python -m scourhpc.watch` and the sweep
tools start without Warp or h5py."""

__version__ = "0.1.0"
__all__ = ["Run", "__version__", "change", "load", "run"]


def __getattr__(name: str):
    if name in ("Run", "change", "load", "run"):
        from scourhpc import api

        return getattr(api, name)
    raise AttributeError(f"module 'scourhpc' has no attribute {name!r}")
