"""The sediment bed row by row from a snapshot: yielded fraction, concentration c_v (eq. 3.40), pressure and speed
of each particle row under the bed's top, within an x range (how deep the flow reaches into the bed).

  python workflows/bench/bed_rows.py SNAPSHOT.h5 [--x 0.0 0.15] [--rows 6] [--phase sediment]
"""

from __future__ import annotations

import argparse

import h5py
import numpy as np


def bed_rows(path: str, x0: float, x1: float, rows: int, phase: str) -> list[dict]:
    with h5py.File(path) as f:
        names = [str(n.decode() if isinstance(n, bytes) else n) for n in f.attrs["phase_names"]]
        k = names.index(phase)
        pos, ph, dx = f["position"][:], f["phase"][:], float(f.attrs["dx"])
        sel = (ph == k) & (pos[:, 0] > x0) & (pos[:, 0] < x1)
        if not sel.any():
            raise SystemExit(f"no {phase} particles in x = [{x0}, {x1}]")
        top = pos[sel, -1].max()
        speed = np.linalg.norm(f["velocity"][:], axis=1)
        fields = {"yielded": f["yielded"][:].astype(float) if "yielded" in f else None,
                  "c_v": f["concentration"][:] if "concentration" in f else None,
                  "p": f["pressure"][:], "speed": speed}
        out = []
        for r in range(rows):
            m = sel & (np.abs(pos[:, -1] - (top - r * dx)) < 0.5 * dx)
            if m.any():
                row = {"row": r, "z": top - r * dx, "n": int(m.sum())}
                row.update({name: float(v[m].mean()) for name, v in fields.items() if v is not None})
                out.append(row)
        return out, float(f.attrs["time"])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("snapshot")
    ap.add_argument("--x", type=float, nargs=2, default=(-np.inf, np.inf))
    ap.add_argument("--rows", type=int, default=6)
    ap.add_argument("--phase", default="sediment")
    a = ap.parse_args()
    out, t = bed_rows(a.snapshot, a.x[0], a.x[1], a.rows, a.phase)
    print(f"t = {t:.3f} s, x in [{a.x[0]}, {a.x[1]}]")
    print(f"{'row':>3} {'z [m]':>8} {'n':>5} {'yielded':>8} {'c_v':>6} {'p [Pa]':>8} {'|u| [mm/s]':>11}")
    for r in out:
        print(f"{r['row']:>3} {r['z']:>8.4f} {r['n']:>5} {r.get('yielded', np.nan):>8.2f} {r.get('c_v', np.nan):>6.2f} "
              f"{r['p']:>8.0f} {1e3 * r['speed']:>11.2f}")


if __name__ == "__main__":
    main()
