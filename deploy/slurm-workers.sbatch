#!/usr/bin/env bash
# A Slurm job array of remote granpack workers. Each task claims runs from the server over
# HTTP, renews its leases and posts results; it exits once the queue has been empty for a
# while. A task killed by Slurm (time limit, preemption) loses nothing: its leases expire and
# the runs go back to the queue.
#   sbatch --array=1-8 deploy/slurm-workers.sbatch http://SERVER:8750
# The server must listen where the nodes can reach it (granpack serve --host 0.0.0.0).
#SBATCH --job-name=granpack-worker
#SBATCH --cpus-per-task=1
#SBATCH --time=24:00:00
#SBATCH --output=granpack-worker-%A_%a.log
set -euo pipefail
server=${1:-${GRANPACK_SERVER:-http://127.0.0.1:8750}}
exec "${GRANPACK:-granpack}" worker --server "$server" --threads "${SLURM_CPUS_PER_TASK:-1}" \
  --name "slurm-${SLURM_ARRAY_JOB_ID:-0}-${SLURM_ARRAY_TASK_ID:-0}" --exit-when-idle "${GRANPACK_IDLE_EXIT:-120}"
