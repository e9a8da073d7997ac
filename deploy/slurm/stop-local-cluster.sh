#!/usr/bin/env bash
# Stop a cluster started by start-local-cluster.sh: kill slurmd, slurmctld and munged by the
# PIDs that script recorded (never by name: other Slurm or munge daemons may run here).
#
# Usage: stop-local-cluster.sh [DIR]   (default: $SHEARJAM_SLURM_DIR)
# Env:   SHEARJAM_SLURM_KEEP=1 keeps DIR (logs) instead of deleting it.
set -uo pipefail

log() { echo "stop-local-cluster: $*" >&2; }
dir="${1:-${SHEARJAM_SLURM_DIR:-}}"
[[ -n "$dir" ]] || { log "error: give the cluster directory or set SHEARJAM_SLURM_DIR"; exit 2; }
[[ -d "$dir/run" ]] || { log "error: '$dir' is not a cluster directory (no run/)"; exit 2; }

stop_pid() {  # name: SIGTERM, wait up to 10 s, then SIGKILL
  local name=$1 f="$dir/run/$1.pid.ours" pid
  [[ -f "$f" ]] || return 0
  pid=$(cat "$f")
  if kill -0 "$pid" 2>/dev/null; then
    kill -TERM "$pid" 2>/dev/null
    for _ in $(seq 1 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    if kill -0 "$pid" 2>/dev/null; then
      log "$name (pid $pid) ignored SIGTERM for 10 s; sending SIGKILL"
      kill -KILL "$pid" 2>/dev/null
    fi
  fi
  rm -f "$f"
}

# slurmd first: it kills the job steps it still runs; munged last: the others need it to talk.
stop_pid slurmd
stop_pid slurmctld
stop_pid munged

if [[ "${SHEARJAM_SLURM_KEEP:-0}" == 1 ]]; then
  log "stopped; kept $dir"
else
  rm -rf -- "$dir"
  log "stopped; removed $dir"
fi
