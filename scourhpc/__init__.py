"""scourhpc: two-phase liquid-sediment SPH (Fourtakas & Rogers 2016) on NVIDIA Warp, with MPI slabs.

The Python API is `scourhpc.api` (`from scourhpc import api`: `api.load`, `api.change`, `api.run`, a `Run` with
its directory, run.json, gauges / profiles as xarray and snapshots). This module imports nothing, so
`python -m scourhpc.watch` and the sweep tools start without Warp or h5py."""

__version__ = "0.1.0"
