"""Reference data the tests compare against, read from reference/ in the repository (never copied into a test)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MARTIN_MOYCE_CSV = ROOT / "reference" / "martin_moyce_1952" / "mm1952_n2_2_a2.25in.csv"


def martin_moyce(t_max: float = np.inf) -> np.ndarray:
    """Martin & Moyce (1952) n^2 = 2 surge front: rows (T = t sqrt(2g/a), Z = z/a) with T <= t_max."""
    mm = np.loadtxt(MARTIN_MOYCE_CSV, delimiter=",", skiprows=1)
    return mm[mm[:, 0] <= t_max]


def front_errors(T: np.ndarray, Z: np.ndarray, t_max: float, max_shift: float = 0.4) -> tuple[np.ndarray, float, float]:
    """(relative errors Z_SPH / Z_MM - 1 at the data points T <= t_max, the worst of them after the best single time
    offset |dT| <= max_shift, that offset). The offset stands for the experiment's release time, which the SPH
    column (released at once) does not have."""
    mm = martin_moyce(t_max)
    raw = np.interp(mm[:, 0], T, Z) / mm[:, 1] - 1
    shifts = np.linspace(-max_shift, max_shift, 161)
    worst = [np.max(np.abs(np.interp(mm[:, 0] - s, T, Z) / mm[:, 1] - 1)) for s in shifts]
    k = int(np.argmin(worst))
    return raw, float(worst[k]), float(shifts[k])



def block_mass(scene) -> dict[str, float | None]:
    """Mass of each phase as the scene declares it: rho0 times the volume of the phase's fluid boxes, independent of
    the particle count; None for a phase with a block its lattice cannot fill exactly (a sphere, or a side that is
    not a whole number of dx) or a block that overlaps another (the builder gives the shared lattice points to one
    of them)."""
    rho0 = {p.name: p.rho0 for p in scene.phases}
    out: dict[str, float | None] = {}
    dim = scene.dim
    blocks = list(scene.fluid)
    for k, b in enumerate(blocks):
        sides = np.subtract(b.max, b.min)[:dim] if b.shape == "box" else np.array([np.nan])
        exact = bool(np.all(np.abs(sides / scene.dx - np.round(sides / scene.dx)) < 1e-9))
        for m, o in enumerate(blocks):
            if m == k or not exact:
                continue
            # a block of another shape may reach into this one: not exact (conservative)
            if o.shape != "box" or np.all(np.minimum(b.max, o.max)[:dim] - np.maximum(b.min, o.min)[:dim] > 1e-9):
                exact = False
        prev = out.get(b.phase, 0.0)
        out[b.phase] = None if prev is None or not exact else prev + rho0[b.phase] * float(np.prod(sides))
    return out


def assert_scene_mass(info: dict, scene) -> None:
    """run.json's final mass of every phase whose blocks give it exactly is the scene's rho0 x volume (a closed
    scene: nothing counted out). A lost, duplicated or wrongly weighed particle shows here; mass_final ==
    mass_initial would not see a wrong particle mass, and holds by construction in a closed scene."""
    ref = {n: m for n, m in block_mass(scene).items() if m is not None}
    assert ref, "no phase whose mass the scene gives exactly"
    assert not info.get("outflow"), info.get("outflow")
    for n, m in ref.items():
        assert abs(info["mass_final"][n] - m) <= 1e-12 * m, (n, info["mass_final"][n], m)
