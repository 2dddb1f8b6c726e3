"""scourhpc: two-phase liquid-sediment SPH (Fourtakas & Rogers 2016) on NVIDIA Warp, with MPI slabs."""

__version__ = "0.1.0"
