#!/usr/bin/env bash
# A cluster fit's first pass: the person detector over shard K of N of the session's blocks,
# into the shared cache OUT/cache (every fit shard needs Step 2 over the whole session; with
# this pass each frame is detected once in all, not once per shard).
#
#   deploy/detect-shard.sh K N SESSION OUT [extra aircap-gs fit flags...]
set -euo pipefail
if (($# < 4)); then
  echo "usage: $0 K N SESSION OUT [aircap-gs fit flags...]" >&2
  exit 2
fi
k="$1" n="$2" session="$3" out="$4"
shift 4
mkdir -p "$out/detect" "$out/cache"
exec "${AIRCAP_GS:-aircap-gs}" fit --quiet --session "$session" --out "$out/detect/$k" \
  --shard "$k/$n" --detect-only --cache-dir "$out/cache" "$@"
