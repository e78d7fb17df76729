#!/usr/bin/env bash
# Runs every cargo-fuzz target for a fixed time budget each (default 60 s), nightly toolchain.
#
#   scripts/fuzz.sh [SECONDS] [TARGET…]
#
# Needs: `rustup toolchain install nightly`, `cargo install cargo-fuzz`. The seed corpora are
# committed under fuzz/corpus/<target>/; new inputs libFuzzer finds go to a scratch corpus
# (fuzz/target-corpus/, git-ignored) so the committed one stays small. A crash is copied to
# fuzz/regressions/<target>/ — commit it: campaign/tests/fuzz_corpus.rs replays it on stable in
# the normal test suite — and the script exits 1. Prints a table: target, runs, coverage, result.
# Not on CI's critical path; the suite's smoke run is `cargo test -p aircap-campaign --test fuzz_corpus`.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT/fuzz"
SECONDS_EACH="${1:-60}"
shift || true
TARGETS=("$@")
if ((${#TARGETS[@]} == 0)); then
  TARGETS=(protocol_codec mavlink_frames mavlink_messages mcap_read companion_config model_description)
fi
command -v cargo-fuzz >/dev/null || { echo "fuzz.sh: cargo-fuzz missing: cargo install cargo-fuzz" >&2; exit 2; }
rustup toolchain list | grep -q nightly || { echo "fuzz.sh: no nightly toolchain: rustup toolchain install nightly" >&2; exit 2; }
# Its own target dir: nightly + coverage instrumentation never shares artifacts with stable builds.
TARGET_DIR="${AIRCAP_FUZZ_TARGET_DIR:-$HOME/.cache/aircap-fuzz-target}"
# No sanitizer (safe Rust: panics and aborts are what we look for, at full speed); debug
# assertions on, so integer overflow panics as in the test profile.
FLAGS=(-O -a -s none --target-dir "$TARGET_DIR")
cargo +nightly fuzz build "${FLAGS[@]}"
failed=0
report=()
for t in "${TARGETS[@]}"; do
  scratch="target-corpus/$t"
  mkdir -p "$scratch" "corpus/$t" "artifacts/$t" "regressions/$t"
  log="artifacts/$t/run.log"
  set +e
  cargo +nightly fuzz run "${FLAGS[@]}" "$t" "$scratch" "corpus/$t" -- \
    -max_total_time="$SECONDS_EACH" -max_len=65536 -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 >"$log" 2>&1
  rc=$?
  set -e
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | grep -o '[0-9]*' || echo "?")
  if ((rc != 0)); then
    failed=1
    for a in artifacts/"$t"/crash-* artifacts/"$t"/oom-* artifacts/"$t"/timeout-*; do
      [[ -f $a ]] && cp "$a" "regressions/$t/" && echo "fuzz.sh: $t: $a → fuzz/regressions/$t/ (replay: cd fuzz && cargo +nightly fuzz run $t $a)"
    done
    report+=("$(printf '%-20s %10s %6s  FAIL (see fuzz/%s)' "$t" "$runs" "$cov" "$log")")
  else
    report+=("$(printf '%-20s %10s %6s  ok' "$t" "$runs" "$cov")")
  fi
done
printf '%-20s %10s %6s  %s\n' target runs cov "result (${SECONDS_EACH} s each)"
printf '%s\n' "${report[@]}"
exit $failed
