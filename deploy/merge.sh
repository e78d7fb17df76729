#!/usr/bin/env bash
# The last step of a cluster fit: the shards' parts → OUT/fit (report, BVH, glTF, npz, MCAP...).
#
#   deploy/merge.sh SESSION OUT [extra aircap-gs merge flags...]
#
# A shard with no block (more shards than blocks) writes no part; the rest must cover the
# session without a gap, or the merge names the missing span.
set -euo pipefail
if (($# < 2)); then
  echo "usage: $0 SESSION OUT [aircap-gs merge flags...]" >&2
  exit 2
fi
session="$1" out="$2"
shift 2
shopt -s nullglob
parts=("$out"/parts/*/part.bin)
if ((${#parts[@]} == 0)); then
  echo "merge: no parts under $out/parts (did the shards run?)" >&2
  exit 1
fi
exec "${AIRCAP_GS:-aircap-gs}" merge --quiet --session "$session" --out "$out/fit" "$@" "${parts[@]}"
