"""Run-directory writers: gauges/profiles (netCDF, CF-1.8), particle snapshots (HDF5 + XDMF), run.json."""

from scourhpc.io.atomic import atomic_write, to_jsonable, write_json_atomic
from scourhpc.io.gauges import GaugeWriter
from scourhpc.io.profiles import ProfileWriter
from scourhpc.io.progress import Progress
from scourhpc.io.runinfo import RUN_JSON, STATUSES, RunInfo, versions
from scourhpc.io.snapshots import SnapshotError, latest_snapshot, prune_after, read_snapshot, write_snapshot, write_xdmf

__all__ = [
    "RUN_JSON",
    "STATUSES",
    "GaugeWriter",
    "ProfileWriter",
    "Progress",
    "RunInfo",
    "SnapshotError",
    "atomic_write",
    "latest_snapshot",
    "prune_after",
    "read_snapshot",
    "to_jsonable",
    "versions",
    "write_json_atomic",
    "write_snapshot",
    "write_xdmf",
]
