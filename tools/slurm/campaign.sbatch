#!/bin/bash
# A campaign as a Slurm job array: each array task plays one shard.
#
#   sbatch --array=0-(N-1) tools/slurm/campaign.sbatch SPEC.toml OUT_DIR
#   marineblue campaign report OUT_DIR          # once the array is done
#
# Each task runs `marineblue campaign SPEC --out OUT_DIR`, which takes its
# shard from SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT and plays
# SLURM_CPUS_PER_TASK games at once. OUT_DIR must be on a file system every
# node sees; shards append to their own results file, so they never clash,
# and a task that is re-run skips the games it already recorded.
#
# The program: $MARINEBLUE, else target/release/marineblue under the
# folder sbatch was run from, else marineblue on PATH. Rendering needs a
# Vulkan or GL driver on the nodes (Mesa's lavapipe is enough:
# mesa-vulkan-drivers).
#SBATCH --job-name=marineblue-campaign
#SBATCH --output=slurm-%x-%A_%a.out
#SBATCH --cpus-per-task=1
#SBATCH --mem-per-cpu=2G
set -euo pipefail
spec=${1:?usage: sbatch --array=0-(N-1) campaign.sbatch SPEC.toml OUT_DIR}
out=${2:?usage: sbatch --array=0-(N-1) campaign.sbatch SPEC.toml OUT_DIR}
program=${MARINEBLUE:-}
if [ -z "$program" ]; then
    if [ -x "${SLURM_SUBMIT_DIR:-.}/target/release/marineblue" ]; then
        program="${SLURM_SUBMIT_DIR:-.}/target/release/marineblue"
    else
        program=marineblue
    fi
fi
echo "task ${SLURM_ARRAY_TASK_ID:-?} of ${SLURM_ARRAY_TASK_COUNT:-?} on $(hostname): $program campaign $spec --out $out"
exec "$program" campaign "$spec" --out "$out"
