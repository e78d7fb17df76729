#!/usr/bin/env bash
# CPU-pressure benchmark (issue 14: under CPU pressure the loop degrades visibly and safely).
#
# Flies the main job's simulated 3-MAV capture (release builds, wall clock — the field's case:
# a busy onboard computer cannot slow the world down) once per hog level: 0, 1 and 2 cores kept
# busy by `stress-ng --cpu N` from take-off to landing. Each run prints the tracking error
# against the simulator's truth (incl. the worst error of an estimate reported as Tracking),
# the formation, and the companions' own health from their heartbeats (detector rate, data
# age, frames captured / recorded / dropped / skipped, control-loop overruns, the alerts
# raised, the mission states flown). Results: bench-results/cpu-pressure-<time>/hog<N>/.
#
#   scripts/cpu_pressure.sh [--capture-s 40] [--hogs "0 1 2"]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
capture_s=40
hogs="0 1 2"
while (($#)); do
  case "$1" in
    --capture-s) capture_s="$2"; shift 2 ;;
    --hogs) hogs="$2"; shift 2 ;;
    -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
    *) echo "cpu_pressure: unknown argument $1" >&2; exit 2 ;;
  esac
done
command -v stress-ng >/dev/null || { echo "cpu_pressure: stress-ng is missing (apt-get install stress-ng)" >&2; exit 1; }

scripts/setup.sh
export ORT_DYLIB_PATH="${ORT_DYLIB_PATH:-$ROOT/models/cache/onnxruntime/libonnxruntime.so.1.32.0}"
echo "== building, release"
cargo build --release -q -p aircap-hil -p aircap-companion -p aircap-groundstation --bins
BIN="${CARGO_TARGET_DIR:-$ROOT/target}/release"
out="$ROOT/bench-results/cpu-pressure-$(date +%Y%m%d-%H%M%S)"
mkdir -p "$out"
{ echo "machine: $(nproc) cores, $(uname -r)"; echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"; } | tee "$out/conditions.txt"

pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  pids=()
}
trap cleanup EXIT

ZENOH_HUB=7447  # the hil configs connect there
gcs=("$BIN/aircap-gcs" --fleet aircap --connect "tcp/127.0.0.1:$ZENOH_HUB")

one_run() {
  local hog="$1" dir="$out/hog$1"
  mkdir -p "$dir"
  echo "== hog $hog core(s): world simulator, 3 companions (logs in $dir)"
  echo "load before: $(cut -d" " -f1-3 /proc/loadavg)" >"$dir/load.txt"
  "$BIN/aircap-hil" --scenario hil/scenarios/default.toml --zenoh-listen $ZENOH_HUB >"$dir/hil.log" 2>&1 &
  local hil_pid=$!
  pids+=($hil_pid)
  sleep 2
  for i in 1 2 3; do
    "$BIN/aircap-companion" --config "companion/config/hil-mav$i.toml" \
      >"$dir/companion-mav$i.log" 2>&1 &
    pids+=($!)
  done
  for _ in $(seq 60); do
    n=$("${gcs[@]}" status --duration-s 1 2>/dev/null | grep -c "^mav" || true)
    [[ $n -ge 3 ]] && break
  done
  "${gcs[@]}" status --duration-s 100000 >"$dir/gcs-status.log" 2>&1 &
  pids+=($!)
  if ((hog > 0)); then
    stress-ng --cpu "$hog" --timeout "$((capture_s + 200))s" --quiet &
    pids+=($!)
  fi
  "${gcs[@]}" cmd record-start "cpu-hog$hog"
  "${gcs[@]}" cmd takeoff 8 --timeout-s 120 --wait completed
  "${gcs[@]}" cmd follow
  "$BIN/aircap-eval-tracking" --fleet aircap --connect "tcp/127.0.0.1:$ZENOH_HUB" \
    --duration-s "$capture_s" --warmup-s 8 --csv "$dir/tracking.csv" | tee "$dir/result.txt"
  echo "load at the end of the capture: $(cut -d' ' -f1-3 /proc/loadavg)" >>"$dir/load.txt"
  "${gcs[@]}" cmd record-stop
  "${gcs[@]}" cmd land --timeout-s 60 --wait completed || true
  # The simulator prints its frame counts on SIGINT.
  kill -INT "$hil_pid" 2>/dev/null || true
  wait "$hil_pid" 2>/dev/null || true
  cleanup
  mv "$ROOT"/recordings/cpu-hog"$hog"_mav*.mcap "$dir"/ 2>/dev/null || true
  grep -h "frames queued" "$dir/hil.log" | tee -a "$dir/result.txt" || true
}

for h in $hogs; do
  one_run "$h"
done
echo "== results in $out"
for h in $hogs; do
  echo "--- hog $h"
  cat "$out/hog$h/load.txt" "$out/hog$h/result.txt"
done
