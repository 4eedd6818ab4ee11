#!/usr/bin/env bash
# One shard of a `sil sweep` campaign per array task. Submit from the repository (or set SIL):
#
#   sbatch --array=0-15 scripts/slurm/sweep.sbatch campaigns/single-fault.toml out/single-fault
#   # then, once every task is done (or with --dependency=afterok:JOBID):
#   sil sweep merge out/single-fault
#
# The array starts at 0. The shard index K is SLURM_ARRAY_TASK_ID, read by `sil sweep --shard N`
# itself; the shard count N is SWEEP_SHARDS if set, else the array's task count. Each task
# writes OUT/shard-K-of-N.parquet (under a temporary name until it is complete). To rerun shard
# K alone, keep N: `SWEEP_SHARDS=16 sbatch --array=K scripts/slurm/sweep.sbatch ...`; its new
# file replaces the old one.
#
# Environment: SIL, the sil binary (default: `sil` on PATH, else target/release/sil under the
# submit directory). Threads per task: the CPUs Slurm gives it (--cpus-per-task).
#SBATCH --job-name=ftquad-sweep
#SBATCH --cpus-per-task=1
#SBATCH --output=ftquad-sweep-%A_%a.out
set -euo pipefail

if [ $# -ne 2 ]; then
  echo "usage: sbatch --array=0-(N-1) $0 CAMPAIGN.toml OUT_DIR" >&2
  exit 2
fi
campaign=$1
out=$2
: "${SLURM_ARRAY_TASK_ID:?not an array task: submit with sbatch --array=0-(N-1)}"
n=${SWEEP_SHARDS:-${SLURM_ARRAY_TASK_COUNT:?}}

sil=${SIL:-}
if [ -z "$sil" ]; then
  if command -v sil >/dev/null 2>&1; then
    sil=$(command -v sil)
  else
    sil=${SLURM_SUBMIT_DIR:-.}/target/release/sil
  fi
fi

exec "$sil" sweep "$campaign" --out "$out" --shard "$n" --jobs "${SLURM_CPUS_PER_TASK:-1}"
