#!/usr/bin/env bash
# Submits a session's fit: the detection pass (N tasks), the fit (N tasks, after it) and the
# merge (after that). Submit from the repository root.
#   deploy/slurm/submit.sh SESSION OUT N
set -euo pipefail
if (($# != 3)); then
  echo "usage: $0 SESSION OUT N" >&2
  exit 2
fi
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
session="$1" out="$2" n="$3"
det=$(AIRCAP_PASS=detect sbatch --parsable --export=ALL --array="1-$n" "$here/fit-array.sbatch" "$session" "$out")
fit=$(AIRCAP_PASS=fit sbatch --parsable --export=ALL --array="1-$n" --dependency="afterok:${det%%;*}" \
  "$here/fit-array.sbatch" "$session" "$out")
sbatch --dependency="afterok:${fit%%;*}" "$here/merge.sbatch" "$session" "$out"
echo "detect array $det, fit array $fit: $n shards of $session; merge into $out/fit after them"
