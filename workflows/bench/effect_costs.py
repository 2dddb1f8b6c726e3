"""What effects cost (issue 25 item 4): ms/step of one scene with each effect it uses switched off in turn, and of
the same water scene with the code of effects it does not use compiled in (the `wp.static` switches forced on).

  python workflows/bench/effect_costs.py --device cuda:0 [--water-dx 0.01] [--sediment-dx 0.002] [--steps 40]

Water: dambreak3d (laminar + delta-SPH, the scene's own) against delta-SPH off, artificial viscosity, + shifting,
+ LES, mirror-pressure walls, and "+ unused sediment code": the plan's sediment switches forced on over a table
with no sediment row (every sediment branch compiled and evaluated with sed = 0; its results must be the water
scene's, bit for bit: the row is checked). Sediment: erodible_dambreak2d (all its effects) against each sediment
effect off in turn, LES off and the interface viscosity off. Prints a table and writes effect_costs.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import os
import time
from pathlib import Path

import numpy as np
import warp as wp

import scourhpc.model as model_module
from scourhpc.scene import load_scene

_spec = importlib.util.spec_from_file_location("bench_dambreak3d", Path(__file__).with_name("bench_dambreak3d.py"))
_b3d = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_b3d)
time_steps = _b3d.time_steps

WATER = [("scene (laminar + delta-SPH)", []), ("delta-SPH off", ["physics.delta_sph=0.0"]),
         ("artificial viscosity", ['physics.viscosity="artificial"']), ("+ shifting", ["physics.shifting=true"]),
         ("+ LES", ["physics.les=true"]), ("mirror-pressure walls", ['physics.boundary="mdbc"']),
         ("+ unused sediment code", "unused")]
SEDIMENT = [("scene (all effects)", []), ("seepage off", ["physics.seepage=false"]),
            ("suspension off", ["physics.suspension=false"]), ("pore pressure off", ["physics.pore_pressure=false"]),
            ("LES off", ["physics.les=false"]), ("interface viscosity off", ["physics.interface_viscosity=false"])]
UNUSED = dict(sediment=True, yield_dp=True, pore_pressure=True, rheology=True, seepage=True, suspension=True)


def forced_resolve(real):
    def resolve(scene):
        plan, effects = real(scene)
        return dataclasses.replace(plan, **UNUSED), effects
    return resolve


def row(name: str, scene_name: str, sets, dx: float, steps: int, device: str) -> dict:
    real = model_module.resolve
    if sets == "unused":
        model_module.resolve = forced_resolve(real)
        sets = []
    try:
        r = time_steps(load_scene(scene_name, [f"scene.dx={dx}", *sets]), steps, device)
    finally:
        model_module.resolve = real
    s = r.pop("solver")
    h = s.state.host()
    order = np.argsort(h["id"])
    r.update(name=name, scene=scene_name, dx=dx, sets=sets, plan={k: v for k, v in
                                                                 dataclasses.asdict(s.model.plan).items() if v},
             final=h["position"][order])
    return r


def table(rows: list[dict], base: dict) -> list[str]:
    out = [f"{'effects':<28} {'particles':>10} {'ms/step':>9} {'vs scene':>9}"]
    for r in rows:
        out.append(f"{r['name']:<28} {r['particles']:>10} {r['ms_per_step']:>9.3f} "
                   f"{100 * (r['ms_per_step'] / base['ms_per_step'] - 1):>+8.1f}%")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--water-dx", type=float, default=0.01)
    ap.add_argument("--sediment-dx", type=float, default=0.002)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--out", default=os.environ.get("OUT", "workflows/bench/results"))
    a = ap.parse_args()
    wp.config.quiet = True
    wp.init()
    results = {}
    for group, scene_name, dx, variants in (("water", "dambreak3d", a.water_dx, WATER),
                                            ("sediment", "erodible_dambreak2d", a.sediment_dx, SEDIMENT)):
        rows = [row(n, scene_name, sets, dx, a.steps, a.device) for n, sets in variants]
        base = rows[0]
        for r in rows:
            if r["name"] == "+ unused sediment code":  # compiled in, never taken: the water scene's results
                r["bit_identical"] = bool(np.array_equal(r["final"], base["final"]))
        print(f"\n{group}: {scene_name} at dx = {dx}, {a.steps} steps on {a.device}")
        print("\n".join(table(rows, base)), flush=True)
        results[group] = [{k: v for k, v in r.items() if k != "final"} for r in rows]
    meta = {"card": wp.get_device(a.device).name, "warp": wp.__version__, "date": time.strftime("%Y-%m-%d")}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "effect_costs.json").write_text(json.dumps({"meta": meta, **results}, indent=2, default=str))


if __name__ == "__main__":
    main()
