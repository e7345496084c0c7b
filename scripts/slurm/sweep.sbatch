#!/usr/bin/env bash
# One shard of a covsim sweep per task of a Slurm job array:
#
#   sbatch --array=0-K scripts/slurm/sweep.sbatch SWEEP.toml DIR [covsim sweep options…]
#
# Task I of the N = K+1 tasks runs `covsim sweep SWEEP.toml --out DIR
# --shard I/N --no-collect` with the covsim found on PATH (or $COVSIM), one
# member per CPU of the task (--cpus-per-task, default 1). Use a contiguous
# range (0-K or 0-K%M); the shard is (task id − min) / step of N tasks.
# Collect when every task is done: `covsim collect DIR`, or submit with
# scripts/slurm-sweep.sh, which adds a collect job that waits for the array.
# Slurm's SIGTERM (preemption, time limit) checkpoints the running members;
# resubmitting the same array continues them.
#SBATCH --job-name=covsim-sweep
#SBATCH --cpus-per-task=1
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: sbatch --array=0-K $0 SWEEP.toml DIR [covsim sweep options]" >&2
  exit 2
fi
sweep=$1
dir=$2
shift 2
count=${SLURM_ARRAY_TASK_COUNT:?not an array task: submit with sbatch --array=0-K}
step=${SLURM_ARRAY_TASK_STEP:-1}
index=$(( (SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN) / step ))
exec "${COVSIM:-covsim}" sweep "$sweep" --out "$dir" \
  --shard "$index/$count" --jobs "${SLURM_CPUS_PER_TASK:-1}" --no-collect --quiet "$@"
