#!/bin/bash
# Slurm batch template for shearjam workers: each array task runs one worker that connects
# back to shearjamd, leases jobs from it and runs them on the cores Slurm gave it.
#
# `shearjamd --executor slurm` submits this script itself (see docs/DEPLOY.md, section 3):
#   sbatch --parsable --job-name=shearjam-worker --array=0-<n-1>%<K> --cpus-per-task=<c> --time=<t> \
#     [--partition=<p>] [--output=<log-dir>/shearjam-worker-%A_%a.out] \
#     --export=ALL,SHEARJAM_SERVER=<addr>,SHEARJAM_TOKEN_FILE=<file>[,SHEARJAM_WORKER=<path>] \
#     [--slurm-extra-args...] deploy/slurm/shearjam-worker.sbatch
# It can also be submitted by hand, e.g. to add workers to a daemon:
#   sbatch --array=0-31%8 \
#     --export=ALL,SHEARJAM_SERVER=daemon-host:50051,SHEARJAM_TOKEN_FILE=$HOME/.shearjam/token \
#     deploy/slurm/shearjam-worker.sbatch
# Each worker leases jobs until none has been runnable for 30 s (shearjam-worker --idle-exit-s),
# then exits 0.
# Options given to sbatch override the #SBATCH lines below.
#
# Array with %K: N workers, at most K at once (K bounds the load on the daemon and the share
# of the cluster taken). Every worker is interchangeable: which job it runs is decided by the
# daemon's lease, not by SLURM_ARRAY_TASK_ID.
#SBATCH --job-name=shearjam-worker
#SBATCH --array=0-7%4
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=04:00:00
# USR1 to the batch shell (B:) about 60 s before the time limit (Slurm may send it up to a
# minute earlier still). The worker then checkpoints its job and exits, so the lease is
# released before Slurm's SIGTERM/SIGKILL at the limit.
#SBATCH --signal=B:USR1@60
# Requeue the Slurm job after a node failure or preemption instead of ending it.
#SBATCH --requeue
# Requeued runs append to the same log.
#SBATCH --open-mode=append
#SBATCH --output=%x-%A_%a.out

set -euo pipefail

: "${SHEARJAM_SERVER:?set SHEARJAM_SERVER=host:port of shearjamd (sbatch --export=ALL,SHEARJAM_SERVER=...)}"
: "${SHEARJAM_TOKEN_FILE:?set SHEARJAM_TOKEN_FILE to the file holding the daemon token (mode 0600)}"
[[ -r "$SHEARJAM_TOKEN_FILE" ]] || { echo "shearjam-worker.sbatch: cannot read token file '$SHEARJAM_TOKEN_FILE'" >&2; exit 2; }
worker="${SHEARJAM_WORKER:-shearjam-worker}"

args=(--server "$SHEARJAM_SERVER" --token-file "$SHEARJAM_TOKEN_FILE"
      --threads "${SLURM_CPUS_PER_TASK:-1}")
# TLS: the CA that signed the daemon's certificate (see docs/DEPLOY.md, "TLS").
[[ -z "${SHEARJAM_TLS_CA:-}" ]] || args+=(--tls-ca "$SHEARJAM_TLS_CA")

echo "shearjam-worker.sbatch: job ${SLURM_JOB_ID:-?} task ${SLURM_ARRAY_TASK_ID:-0}" \
     "restart ${SLURM_RESTART_COUNT:-0} on $(hostname): $worker ${args[*]}" >&2
# exec: the worker replaces this shell, so the B:USR1 warning reaches the worker itself (bash
# would run a trap only after its foreground child ends), and scancel's SIGTERM has no shell
# in between.
exec "$worker" "${args[@]}"
