#!/usr/bin/env bash
# Slurm array job: one task per shard of a session's fit (AIRCAP_PASS=detect: the detection
# pass before it). deploy/slurm/submit.sh chains detect → fit → merge:
#   AIRCAP_PASS=detect sbatch --array=1-8 deploy/slurm/fit-array.sbatch SESSION OUT
#   sbatch --array=1-8 --dependency=afterok:<detect job> deploy/slurm/fit-array.sbatch SESSION OUT
#   sbatch --dependency=afterok:<fit job> deploy/slurm/merge.sbatch SESSION OUT
#SBATCH --job-name=aircap-fit
#SBATCH --cpus-per-task=4
#SBATCH --mem=8G
#SBATCH --time=04:00:00
#SBATCH --output=aircap-fit-%A_%a.out
set -euo pipefail
# Slurm runs a copy of this script from its spool folder: find deploy/ from the submit folder
# (submit from the repository root) unless AIRCAP_DEPLOY names it.
if [[ -n "${AIRCAP_DEPLOY:-}" ]]; then
  here="$AIRCAP_DEPLOY"
elif [[ -n "${SLURM_SUBMIT_DIR:-}" && -x "$SLURM_SUBMIT_DIR/deploy/fit-shard.sh" ]]; then
  here="$SLURM_SUBMIT_DIR/deploy"
else
  here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
fi
n="${SLURM_ARRAY_TASK_COUNT:?run as an array job: sbatch --array=1-N}"
k="${SLURM_ARRAY_TASK_ID:?run as an array job: sbatch --array=1-N}"
# The fit's blocks run in parallel on the task's CPUs.
export RAYON_NUM_THREADS="${SLURM_CPUS_PER_TASK:-4}"
case "${AIRCAP_PASS:-fit}" in
  detect) exec "$here/detect-shard.sh" "$k" "$n" "$@" ;;
  fit) exec "$here/fit-shard.sh" "$k" "$n" "$@" ;;
  *) echo "AIRCAP_PASS=$AIRCAP_PASS: expected detect or fit" >&2; exit 2 ;;
esac
