#!/usr/bin/env bash
# Session 17 GPU batch (issues 27 and 22), run from the repo root on the device machine with PYTHONPATH set:
#   bash workflows/bench/device_s17.sh SECONDS
# Runs side by side on one GPU, each under `timeout SECONDS`, and packs what it has into $OUT/<item>.tgz:
#   spheric_laminar, spheric_artificial  dambreak3d at dx = 0.01 to 6 s (H1-H4, P1-P8 probes and wall sensors);
#                                        resumable: a second call continues from the last snapshot (0.5 s apart)
#   wall_pressure                        wallimpact2d noise table at H/60 and H/120 (issue 27 item 3)
#   erosion                              erodible_dambreak2d_shallow after the plug fix, dx 0.0025 / 0.002 (issue 22)
set -u
OUT=${OUT:?}
SECS=${1:-540}
T=/tmp/s17
mkdir -p "$T"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader > "$OUT/gpu.txt" 2>&1
python3 -c "import warp; print('warp', warp.__version__)" >> "$OUT/gpu.txt" 2>&1
pack() { tar czf "$OUT/$1.tgz" -C "$T" "$2" 2>/dev/null; }

spheric() {  # name viscosity
  local name=$1 root=$T/$1
  mkdir -p "$root"
  local k resume=()
  k=$(ls -d "$root"/seg*/ 2>/dev/null | wc -l)
  [ "$k" -gt 0 ] && ls "$root/seg$((k - 1))"/particles/snap_*.h5 >/dev/null 2>&1 && resume=(--resume "$root/seg$((k - 1))")
  timeout "$SECS" python3 -m scourhpc run dambreak3d --device cuda:0 --no-progress --out "$root/seg$k" "${resume[@]}" \
    --set scene.dx=0.01 --set physics.viscosity="\"$2\"" --set output.snapshot_interval=0.5 > "$root/seg$k.log" 2>&1
  echo "rc=$?" >> "$root/seg$k.log"
  mkdir -p "$T/pack_$name"
  for d in "$root"/seg*/; do d=${d%/}; mkdir -p "$T/pack_$name/${d##*/}"; cp "$d"/*.nc "$d"/*.json "$d.log" "$T/pack_$name/${d##*/}/" 2>/dev/null; done
  (cd "$T" && tar czf "$OUT/$name.tgz" "pack_$name")
}

spheric spheric_laminar laminar &
spheric spheric_artificial artificial &
if [ ! -f "$T/wall_pressure.done" ]; then
  ( timeout "$SECS" python3 workflows/bench/wall_pressure.py --dx-over-h 60 120 --device cuda:0 --jobs 6 \
      --out "$T/wall_pressure" > "$T/wall_pressure.log" 2>&1; echo "rc=$?" >> "$T/wall_pressure.log"
    touch "$T/wall_pressure.done"
    mkdir -p "$T/pack_wp"; cp "$T"/wall_pressure/*.json "$T"/wall_pressure/*.md "$T/wall_pressure.log" "$T/pack_wp/" 2>/dev/null
    pack wall_pressure pack_wp ) &
fi
if [ ! -f "$T/erosion.done" ]; then
  ( timeout "$SECS" python3 workflows/bench/erosion_sweep.py "$T/erosion" --device cuda:0 --dx 0.0025 0.002 \
      --mu-max 50 --end-time 1.0 --jobs 4 > "$T/erosion.log" 2>&1; echo "rc=$?" >> "$T/erosion.log"
    touch "$T/erosion.done"
    mkdir -p "$T/pack_er"; cp "$T/erosion.log" "$T"/erosion/*.json "$T/pack_er/" 2>/dev/null
    for d in "$T"/erosion/*/; do d=${d%/}; mkdir -p "$T/pack_er/${d##*/}"; cp "$d"/*.nc "$d"/*.json "$T/pack_er/${d##*/}/" 2>/dev/null; done
    pack erosion pack_er ) &
fi
wait
nvidia-smi > "$OUT/smi_end.txt" 2>&1
