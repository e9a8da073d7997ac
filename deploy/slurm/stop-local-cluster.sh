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

stop_pids() {  # NAME...: SIGTERM to each, wait up to 10 s for all, then SIGKILL the rest
  local name f pid live=()
  for name in "$@"; do
    f="$dir/run/$name.pid.ours"
    [[ -f "$f" ]] || continue
    pid=$(cat "$f")
    if kill -0 "$pid" 2>/dev/null; then kill -TERM "$pid" 2>/dev/null && live+=("$name:$pid"); fi
  done
  local deadline=$(( $(date +%s) + 10 )) entry any
  while (( $(date +%s) < deadline )); do
    any=0
    for entry in "${live[@]}"; do kill -0 "${entry#*:}" 2>/dev/null && any=1; done
    (( any )) || break
    sleep 0.1
  done
  for entry in "${live[@]}"; do
    if kill -0 "${entry#*:}" 2>/dev/null; then
      log "${entry%%:*} (pid ${entry#*:}) ignored SIGTERM for 10 s; sending SIGKILL"
      kill -KILL "${entry#*:}" 2>/dev/null
    fi
  done
  for name in "$@"; do rm -f "$dir/run/$name.pid.ours"; done
}

# Jobs first, while all daemons still run. slurmstepd (one per job step, reparented to init)
# outlives slurmd by design and ignores SIGTERM, so stopping the daemons alone would leave the
# job's processes running. scancel them and wait until slurmctld reports them finished.
conf="$dir/slurm.conf"
ctld_pid=$(cat "$dir/run/slurmctld.pid.ours" 2>/dev/null || true)
if [[ -f "$conf" && -n "$ctld_pid" ]] && kill -0 "$ctld_pid" 2>/dev/null; then
  export SLURM_CONF="$conf"
  jobs=$(squeue -h -o '%F' 2>/dev/null | sort -u | tr '\n' ' ')
  if [[ -n "${jobs// /}" ]]; then
    log "cancelling jobs still queued or running: $jobs"
    # shellcheck disable=SC2086
    scancel $jobs 2>/dev/null || true
    # KillWait=5 s between SIGTERM and SIGKILL, plus the steps' epilogue and report.
    for _ in $(seq 1 200); do
      [[ -z "$(squeue -h -o '%A' 2>/dev/null)" ]] && break
      sleep 0.1
    done
    left=$(squeue -h -o '%A %T' 2>/dev/null | tr '\n' ' ')
    [[ -z "$left" ]] || log "warning: jobs still not finished after 20 s: $left (their processes may outlive the cluster)"
  fi
elif [[ -f "$dir/run/slurmd.pid.ours" ]]; then
  log "warning: slurmctld is not running; jobs that were running may have left slurmstepd processes behind"
fi

# Then slurmd. Then slurmctld (saves its state) and
# munged together: each takes ~2 s to exit, and slurmctld's shutdown does not need munge.
stop_pids slurmd
stop_pids slurmctld munged

if [[ "${SHEARJAM_SLURM_KEEP:-0}" == 1 ]]; then
  log "stopped; kept $dir"
else
  rm -rf -- "$dir"
  log "stopped; removed $dir"
fi
