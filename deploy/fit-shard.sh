#!/usr/bin/env bash
# One task of a cluster fit: shard K of N of a session's time blocks → OUT/parts/K/part.bin.
# Called by the Slurm array script and the Kubernetes Indexed Job (deploy/README.md).
#
#   deploy/fit-shard.sh K N SESSION OUT [extra aircap-gs fit flags...]
#
# Every shard runs Step 2 (detector, fleet filter, smoother) over the whole session and fits
# whole blocks, so `aircap-gs merge` of the N parts equals one `aircap-gs fit` of the session.
# The keypoint cache OUT/cache is shared by the shards (a cache: concurrent saves keep each
# other's entries; a lost entry is only recomputed).
set -euo pipefail
if (($# < 4)); then
  echo "usage: $0 K N SESSION OUT [aircap-gs fit flags...]" >&2
  exit 2
fi
k="$1" n="$2" session="$3" out="$4"
shift 4
mkdir -p "$out/parts" "$out/cache"
exec "${AIRCAP_GS:-aircap-gs}" fit --quiet --session "$session" --out "$out/parts/$k" \
  --shard "$k/$n" --cache-dir "$out/cache" "$@"
