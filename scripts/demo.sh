#!/usr/bin/env bash
# The main job: a simulated capture, end to end, on the embedded default scenario.
#
# Starts the world simulator (3 MAVs with ArduPilot-like autopilots over MAVLink, a walking
# person, rendered cameras over Zenoh), three real companion processes (one per MAV) that
# track the person with the real ONNX detector and record MCAP files, then, as an operator:
# take off, start recording, follow, and after the capture stop, land, and print each MAV's
# tracking error against the simulator's ground truth. Then the offline job (`aircap-gs fit`)
# turns the session's recordings into the person's 3D motion: report.md with the accuracy
# against the simulator's truth, motion.bvh, motion.glb, fit.npz / fit.json.
#
# Binaries are release builds (what a user runs is what is measured); the first build takes
# a while on 2 cores.
#
# The whole loop runs on the simulation clock (`aircap-hil --clock sim`, companions with
# `--clock sim`): the world waits for its renderers instead of dropping frames, so the
# recordings hold the configured camera rate on any machine, and everything runs slower than
# real time where the CPUs are few. --capture-s is simulated seconds. At the end the demo
# prints, per MAV, frames rendered vs recorded vs the configured rate × the recorded sim span.
#
# The fit runs Step 3 at --fit-hz (10 by default: keypoints on every fourth 35 Hz frame, the
# costliest stage) to stay within ~10 minutes on 2 cores; the detector and Step 2 see every
# frame. --fit-hz 0 fits every frame.
#
#   scripts/demo.sh [--capture-s 40] [--fit-range START..END] [--fit-hz 10]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
capture_s=40
fit_range=()
fit_hz=10
while (($#)); do
  case "$1" in
    --capture-s) capture_s="$2"; shift 2 ;;
    --fit-range) fit_range=(--range "$2"); shift 2 ;;
    --fit-hz) fit_hz="$2"; shift 2 ;;
    -h|--help) sed -n '2,25p' "$0"; exit 0 ;;
    *) echo "demo: unknown argument $1" >&2; exit 2 ;;
  esac
done

scripts/setup.sh
export ORT_DYLIB_PATH="${ORT_DYLIB_PATH:-$ROOT/models/cache/onnxruntime/libonnxruntime.so.1.32.0}"
echo "== building, release (first time: many minutes on 2 cores)"
cargo build --release -q -p aircap-hil -p aircap-companion -p aircap-groundstation --bins
BIN="${CARGO_TARGET_DIR:-$ROOT/target}/release"

session="demo-$(date +%Y%m%d-%H%M%S)"
sessdir="$ROOT/recordings/$session"
logs="$sessdir/logs"
mkdir -p "$logs"
pids=()
hil_pid=""
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap cleanup EXIT

ZENOH_HUB=7447
body=()
[[ -n "${AIRCAP_DEMO_BODY:-}" ]] && body=(--body-model "$AIRCAP_DEMO_BODY")
echo "== world simulator (logs in $logs)"
scenario=hil/scenarios/default.toml
"$BIN/aircap-hil" --scenario "$scenario" --clock sim --zenoh-listen $ZENOH_HUB "${body[@]}" \
  --truth-record "$sessdir/truth.mcap" >"$logs/hil.log" 2>&1 &
hil_pid=$!
pids+=($hil_pid)
sleep 2
for i in 1 2 3; do
  echo "== companion mav$i"
  "$BIN/aircap-companion" --config "companion/config/hil-mav$i.toml" --clock sim >"$logs/companion-mav$i.log" 2>&1 &
  pids+=($!)
done

gcs=("$BIN/aircap-gcs" --fleet aircap --connect "tcp/127.0.0.1:$ZENOH_HUB")
echo "== waiting for the companions"
for _ in $(seq 60); do
  n=$("${gcs[@]}" status --duration-s 1 2>/dev/null | grep -c "^mav" || true)
  [[ $n -ge 3 ]] && break
done
"${gcs[@]}" status --duration-s 1 || true
# The operator's ground station stays up for the whole flight (its heartbeat is the companions'
# ground link: silent 5 s → they hold, 20 s → they land, see docs/flight.md).
"${gcs[@]}" status --duration-s 100000 >"$logs/gcs-status.log" 2>&1 &
pids+=($!)

# Recording starts on the ground (`aircap-gs fit --ground takeoff` can use the take-off points).
echo "== record $session"
"${gcs[@]}" cmd record-start "$session"
# The operator's timeouts are wall time; the sim runs slower than real time on few cores.
echo "== takeoff to 8 m (the autopilots refuse arming until their GPS has a fix)"
# A MAV whose autopilot link is not up yet (sim time runs slow) refuses: ask it again.
out=$("${gcs[@]}" cmd takeoff 8 --timeout-s 900 --wait completed | tee /dev/stderr)
for _ in $(seq 20); do
  retry=$(grep -o '^mav[0-9]*: Rejected' <<<"$out" | grep -o '[0-9]*' || true)
  [[ -z "$retry" ]] && break
  sleep 5
  out=""
  for m in $retry; do
    out+=$("${gcs[@]}" cmd takeoff 8 --mav "$m" --timeout-s 900 --wait completed | tee /dev/stderr)$'\n'
  done
done
echo "== follow"
"${gcs[@]}" cmd follow
echo "== capturing for $capture_s s of simulated time"
wall0=$(date +%s.%N)
"$BIN/aircap-eval-tracking" --fleet aircap --connect "tcp/127.0.0.1:$ZENOH_HUB" --clock sim \
  --duration-s "$capture_s" --warmup-s 8 --csv "$logs/tracking.csv" | tee "$logs/tracking-error.txt"
wall1=$(date +%s.%N)
echo "== stop recording, land"
"${gcs[@]}" cmd record-stop
"${gcs[@]}" cmd land --timeout-s 900 --wait completed || true
# The simulator closes its truth file on SIGINT.
kill -INT "$hil_pid" 2>/dev/null || true
wait "$hil_pid" 2>/dev/null || true
mv "$ROOT"/recordings/"${session}"_mav*.mcap "$sessdir"/
echo "== recordings"
find "$sessdir" -maxdepth 1 -name '*.mcap' -printf '%p  %s bytes\n' | sort
echo "== frames per MAV (hil: rendered in the whole run; recordings: over their sim span)"
grep "aircap-hil: done" "$logs/hil.log" || true
python3 scripts/frame_report.py "$sessdir" "$logs/hil.log" "$scenario" | tee "$logs/frames.txt"
python3 -c "import sys; c, w = float(sys.argv[1]), float(sys.argv[2]) - float(sys.argv[3]); print(f'capture: {c:.0f} sim s in {w:.0f} wall s (real-time factor {c / w:.2f})')" \
  "$capture_s" "$wall1" "$wall0" | tee -a "$logs/frames.txt"
echo "== offline job: aircap-gs fit (detector, track smoothing, 2D keypoints, body fit, evaluation)"
fit_rate=()
[[ "$fit_hz" != 0 ]] && fit_rate=(--fit-hz "$fit_hz")
"$BIN/aircap-gs" fit --session "$sessdir" --out "$sessdir/fit" "${fit_range[@]}" "${fit_rate[@]}"
echo "== done: tracking errors above, logs in $logs"
echo "   report: $sessdir/fit/report.md"
echo "   BVH:    $sessdir/fit/motion.bvh"
echo "   glTF:   $sessdir/fit/motion.glb (skinned body + animation: Blender File > Import > glTF 2.0)"
echo "   Foxglove: $sessdir/fit/result.mcap (open it with the session's recordings)"
echo "   data:   $sessdir/fit/fit.npz, $sessdir/fit/fit.json"
