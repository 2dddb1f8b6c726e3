#!/usr/bin/env bash
# One lent-GPU measurement batch (run from the repo root on the device machine, PYTHONPATH set, $OUT given).
#   bash workflows/bench/device_batch.sh A [ITEM]  device-step modes, dambreak3d laminar timings, H1-H4 gauges to 2 s
#   bash workflows/bench/device_batch.sh erodible MODE [SECONDS] [DX] [END]  erodible_dambreak2d to END (1 s), dx 0.002 (resumable)
#   bash workflows/bench/device_batch.sh collapse MODE [SECONDS] [END]  sediment_collapse2d dx=0.002 to END (1.0 s; resumable)
#   bash workflows/bench/device_batch.sh mobile SCENE DX [SECONDS] [END]  mobile_bed3d(_truncated) at DX to END (20 s;
#                                                  resumable; snapshots every 2 s; gauges, profiles and bed map back)
#   bash workflows/bench/device_batch.sh spheric VISCOSITY [SECONDS] [DX]  dambreak3d at DX (0.01) to 6 s (resumable)
#   bash workflows/bench/device_batch.sh i25       DualSPHysics's case (both integrators), effect costs, device steps
#   bash workflows/bench/device_batch.sh i27 [SECONDS]  gauge modes over dx to 6 s (resumable) + wallimpact2d at H/120
# Each item runs under its own timeout and is packed into one $OUT/<item>.tgz, so a killed call still returns
# what finished (the device returns at most 8 files). Long runs live under $BATCH_TMP/runs (/tmp/runs) and resume
# on the next call; each call also sends back the newest snapshot (<name>.h5.gz.*, name = <scene>_dx<dx>), which
# a fresh machine resumes from when it is carried as .device/resume/<name>.h5 ($BATCH_RESUME; the run then spans
# leases and sessions; at millions of particles the parts exceed what a call returns: those runs resume only on
# the machine that holds them). BATCH_DEVICE=cpu runs it here (tests/test_device_batch.py).
set -u
OUT=${OUT:?}
T=${BATCH_TMP:-/tmp}  # runs, packing and item results live under $T (tests/test_device_batch.py: a tmp dir)
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader > "$OUT/gpu.txt" 2>&1
pack() { tar czf "$OUT/$1.tgz" -C "$2" . 2>/dev/null; }
ONLY=${2:-}  # A [ITEM]: run only that item of A
item() {  # name seconds command...
  local name=$1 secs=$2; shift 2
  [ -n "$ONLY" ] && [ "$ONLY" != "$name" ] && return
  mkdir -p "$T/res/$name"
  echo "== $name ($(date +%T))" | tee -a "$OUT/log.txt"
  timeout "$secs" "$@" > "$T/res/$name/stdout.txt" 2>&1; echo "rc=$?" >> "$T/res/$name/stdout.txt"
  tail -25 "$T/res/$name/stdout.txt" >> "$OUT/log.txt"
  pack "$name" "$T/res/$name"
}
long_run() {  # name scene dx end mode seconds [--set k=v ...]: each call is a new segment that resumes from the
  # last one's snapshot; snapshots every $BATCH_SNAP s (0.02)
  local name=$1 scene=$2 dx=$3 end=$4 mode=$5 secs=$6
  shift 6
  local root=$T/runs/$name
  mkdir -p "$root"
  local k prev resume=()
  k=$(ls -d "$root"/seg*/ 2>/dev/null | wc -l)
  for ((j = k - 1; j >= 0; j--)); do  # the newest segment that wrote a snapshot
    prev=$root/seg$j
    ls "$prev"/particles/snap_*.h5 >/dev/null 2>&1 && { resume=(--resume "$prev"); break; }
  done
  # a fresh machine continues from the snapshot an earlier lease sent back (carry .device/resume)
  local carried=${BATCH_RESUME:-.device/resume}/$name.h5
  [ ${#resume[@]} -eq 0 ] && [ -f "$carried" ] && resume=(--resume "$carried")
  local dir=$root/seg$k
  echo "== $name seg$k $mode resume=${resume[*]:-none} ($(date +%T))" | tee -a "$OUT/log.txt"
  SCOURHPC_DEVICE_STEPS=$mode timeout "$secs" python3 -m scourhpc run "$scene" --device "${BATCH_DEVICE:-cuda:0}" --no-progress \
    --set scene.dx="$dx" --end-time "$end" --set output.snapshot_interval="${BATCH_SNAP:-0.02}" "$@" \
    --out "$dir" "${resume[@]}" > "$dir.log" 2>&1
  echo "rc=$?" >> "$dir.log"
  tail -30 "$dir.log" >> "$OUT/log.txt"
  # every segment's files; a small run (the collapse: 6 k particles, < 40 MB of snapshots) also brings its
  # snapshots back, for the deposit's history (at 330 k particles they are GBs: copying them would cost minutes)
  local snaps=""
  [ "$(du -scm "$root"/seg*/particles 2>/dev/null | tail -1 | cut -f1)" -lt 40 ] && snaps=1
  rm -rf "$T/pack/$name" "$T/pack/${name}_snaps" && mkdir -p "$T/pack/$name" "$T/pack/${name}_snaps"
  for d in "$root"/seg*/; do
    d=${d%/}
    mkdir -p "$T/pack/$name/${d##*/}"
    cp "$d"/*.nc "$d"/*.json "$d.log" "$T/pack/$name/${d##*/}/" 2>/dev/null
    [ -n "$snaps" ] && mkdir -p "$T/pack/${name}_snaps/${d##*/}" \
      && cp "$d"/particles/snap_*.h5 "$T/pack/${name}_snaps/${d##*/}/" 2>/dev/null
  done
  pack "$name" "$T/pack/$name"
  if [ -n "$snaps" ]; then
    pack "${name}_snaps" "$T/pack/${name}_snaps"
    [ "$(stat -c %s "$OUT/${name}_snaps.tgz")" -lt 15000000 ] || rm -f "$OUT/${name}_snaps.tgz"
  fi
  # the newest snapshot travels apart, gzipped in parts of < 16 MiB (the device returns no larger file):
  # cat <name>.h5.gz.* | gunzip > .device/resume/<name>.h5 resumes it on a fresh machine
  local snap
  snap=$(ls -t "$root"/seg*/particles/snap_*.h5 2>/dev/null | head -1)
  rm -f "$OUT/$name.h5.gz."*
  # (BATCH_PARTS=0: not sent, where a batch runs several long runs and the 8 files a call returns are short)
  [ -n "$snap" ] && [ "${BATCH_PARTS:-1}" = 1 ] && [ "$(stat -c %s "$snap")" -lt 200000000 ] \
    && gzip -c "$snap" | split -b 15M - "$OUT/$name.h5.gz."
}
case "${1:-A}" in
  A)
    item device_steps 180 python3 workflows/bench/device_steps.py \
      --cases collapse:0.002:0.003 erodible:0.005:0.003 --modes off plain graph --out $T/res/device_steps
    item laminar3d 110 python3 workflows/bench/bench_dambreak3d.py --dx 0.01 0.006 --settings laminar --steps 20 \
      --out $T/res/laminar3d
    item gauges3d 200 python3 workflows/bench/bench_dambreak3d.py --dx 0.01 --settings artificial --steps 5 \
      --gauges-to 2.0 --out $T/res/gauges3d
    ;;
  i25)  # issue 25's GPU rows: DualSPHysics's case (both integrators), what effects cost, device-step modes
    item dualsphysics 200 python3 workflows/bench/bench_dambreak3d.py --dx 0.01 0.006 \
      --settings dualsphysics dualsphysics_leapfrog laminar --steps 20 --out $T/res/dualsphysics
    item effect_costs 200 python3 workflows/bench/effect_costs.py --device cuda:0 --out $T/res/effect_costs
    item device_steps 180 python3 workflows/bench/device_steps.py \
      --cases collapse:0.002:0.003 erodible:0.002:0.003 --modes off plain graph --out $T/res/device_steps
    ;;
  i27)  # issue 27's GPU items side by side: gauge modes over dx 0.04 / 0.02 / 0.01 to 6 s (resumable: repeat the
    # call until gauge_modes.tgz holds the table) and the wallimpact2d noise table at H/120
    item gauge_modes "${2:-540}" python3 workflows/bench/gauge_modes.py run --dx 0.04 0.02 0.01 --end 6.0 \
      --device cuda:0 --out $T/res/gauge_modes --work $T/gauge_modes_work --set 'wall_probes=[]' &
    [ -f "$T/wall_pressure_h120.done" ] || { item wall_pressure_h120 "${2:-540}" python3 workflows/bench/wall_pressure.py \
      --dx-over-h 120 --device cuda:0 --jobs 6 --out $T/res/wall_pressure_h120 && touch "$T/wall_pressure_h120.done"; } &
    wait
    ;;
  erodible) long_run "erodible_dambreak2d_dx${4:-0.002}" erodible_dambreak2d "${4:-0.002}" "${5:-1.0}" "${2:-graph}" "${3:-540}" ;;
  collapse) long_run sediment_collapse2d_dx0.002 sediment_collapse2d 0.002 "${4:-1.0}" "${2:-graph}" "${3:-540}" ;;
  mobile) BATCH_SNAP=${BATCH_SNAP:-2.0} long_run "${2}_dx$3" "$2" "$3" "${5:-20.0}" off "${4:-540}" ;;
  spheric) BATCH_SNAP=${BATCH_SNAP:-0.5} long_run "spheric_${2}_dx${4:-0.01}" dambreak3d "${4:-0.01}" 6.0 off "${3:-540}" \
    --set physics.viscosity="\"$2\"" ;;
esac
echo "done $(date +%T)" >> "$OUT/log.txt"
