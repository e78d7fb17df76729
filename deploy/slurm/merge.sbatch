#!/usr/bin/env bash
# Slurm job: merge the array's parts once every task succeeded.
#   sbatch --dependency=afterok:<array job id> deploy/slurm/merge.sbatch SESSION OUT
#SBATCH --job-name=aircap-merge
#SBATCH --cpus-per-task=2
#SBATCH --mem=8G
#SBATCH --time=01:00:00
#SBATCH --output=aircap-merge-%j.out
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
exec "$here/merge.sh" "$@"
