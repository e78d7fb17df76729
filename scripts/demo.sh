#!/usr/bin/env bash
# The main job: a simulated capture, end to end, on the embedded default scenario.
#
# Starts the world simulator (3 MAVs with ArduPilot-like autopilots over MAVLink, a walking
# person, rendered cameras over Zenoh), three real companion processes (one per MAV) that
# track the person with the real ONNX detector and record MCAP files, then, as an operator:
# take off, start recording, follow, and after the capture stop, land, and print each MAV's
# tracking error against the simulator's ground truth.
#
#   scripts/demo.sh [--capture-s 40] [--keep-logs]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
capture_s=40
while (($#)); do
  case "$1" in
    --capture-s) capture_s="$2"; shift 2 ;;
    -h|--help) sed -n '2,11p' "$0"; exit 0 ;;
    *) echo "demo: unknown argument $1" >&2; exit 2 ;;
  esac
done

scripts/setup.sh
export ORT_DYLIB_PATH="${ORT_DYLIB_PATH:-$ROOT/models/cache/onnxruntime/libonnxruntime.so.1.32.0}"
echo "== building (first time: several minutes on 2 cores)"
cargo build -q -p aircap-hil -p aircap-companion -p aircap-groundstation --bins
BIN="${CARGO_TARGET_DIR:-$ROOT/target}/debug"

session="demo-$(date +%Y%m%d-%H%M%S)"
logs="$ROOT/recordings/$session/logs"
mkdir -p "$logs"
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap cleanup EXIT

ZENOH_HUB=7447
body=()
[[ -n "${AIRCAP_DEMO_BODY:-}" ]] && body=(--body-model "$AIRCAP_DEMO_BODY")
echo "== world simulator (logs in $logs)"
"$BIN/aircap-hil" --scenario hil/scenarios/default.toml --zenoh-listen $ZENOH_HUB "${body[@]}" >"$logs/hil.log" 2>&1 &
pids+=($!)
sleep 2
for i in 1 2 3; do
  echo "== companion mav$i"
  "$BIN/aircap-companion" --config "companion/config/hil-mav$i.toml" >"$logs/companion-mav$i.log" 2>&1 &
  pids+=($!)
done

gcs=("$BIN/aircap-gcs" --fleet aircap --connect "tcp/127.0.0.1:$ZENOH_HUB")
echo "== waiting for the companions"
for _ in $(seq 60); do
  n=$("${gcs[@]}" status --duration-s 1 2>/dev/null | grep -c "^mav" || true)
  [[ $n -ge 3 ]] && break
done
"${gcs[@]}" status --duration-s 1 || true

echo "== takeoff to 8 m (the autopilots refuse arming until their GPS has a fix)"
"${gcs[@]}" cmd takeoff 8 --timeout-s 90 --wait completed
echo "== record $session, follow"
"${gcs[@]}" cmd record-start "$session"
"${gcs[@]}" cmd follow
echo "== capturing for $capture_s s"
"$BIN/aircap-eval-tracking" --fleet aircap --connect "tcp/127.0.0.1:$ZENOH_HUB" \
  --duration-s "$capture_s" --warmup-s 8 --csv "$logs/tracking.csv" | tee "$logs/tracking-error.txt"
echo "== stop recording, land"
"${gcs[@]}" cmd record-stop
"${gcs[@]}" cmd land --timeout-s 60 --wait completed || true
echo "== recordings"
find recordings -name '*.mcap' -newer "$logs/hil.log" -printf '%p  %s bytes\n' | sort
echo "== done: tracking errors above, logs in $logs"
