#!/usr/bin/env bash
# The whole test suite from a fresh machine: set-up (packages, Python tools, models), then
# every test of the workspace — unit, property, real-process and real-model tests.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
scripts/setup.sh
export ORT_DYLIB_PATH="${ORT_DYLIB_PATH:-$ROOT/models/cache/onnxruntime/libonnxruntime.so.1.32.0}"
cargo test --workspace --no-fail-fast -j2 "$@"
