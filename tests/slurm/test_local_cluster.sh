#!/usr/bin/env bash
# Smoke test of the local one-node Slurm cluster (deploy/slurm/start-local-cluster.sh):
#   1. the cluster starts and the node becomes idle;
#   2. a throttled job array (%1) runs every task, one at a time, with the expected output;
#   3. scancel stops a running job: its batch shell gets SIGTERM, and it leaves the queue;
#   4. a signal sent to the batch shell (what --signal=B:USR1@T does before a time limit)
#      reaches the job's trap;
#   5. the worker batch template runs a stand-in worker with the right arguments, its array
#      throttle holds, and the time-limit warning (USR1 to the batch shell) reaches the worker;
#   6. the cluster stops and no daemon it started is left.
# Exit 77 (ctest SKIP_RETURN_CODE) when the Slurm/munge binaries are missing or we are not root.
#
# Usage: test_local_cluster.sh [SOURCE_DIR]   (default: two levels above this script)
set -euo pipefail

src="${1:-$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)}"
export PATH="$PATH:/usr/sbin"

missing=()
for bin in munged mungekey munge slurmctld slurmd sbatch squeue scancel sinfo scontrol; do
  command -v "$bin" >/dev/null 2>&1 || missing+=("$bin")
done
if (( ${#missing[@]} )); then
  echo "SKIP: Slurm/munge binaries not found (${missing[*]}); apt-get install -y slurm-wlm munge"
  exit 77
fi
if [[ "$(id -u)" -ne 0 ]]; then
  echo "SKIP: the local Slurm cluster needs root (slurmd starts jobs; SlurmUser=root)"
  exit 77
fi

fail() { echo "FAIL: $*" >&2; exit 1; }

# wait_until TIMEOUT_S CMD...: poll CMD every 0.2 s until it succeeds or the time is up.
wait_until() {
  local deadline=$(( $(date +%s) + $1 )); shift
  until "$@"; do
    (( $(date +%s) < deadline )) || return 1
    sleep 0.2
  done
}
job_state() { scontrol show job -o "$1" 2>/dev/null | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' | head -n 1; }
is_running() { [[ "$(job_state "$1")" == RUNNING ]]; }
not_in_queue() { [[ -z "$(squeue -h -j "$1" 2>/dev/null)" ]]; }
file_has() { [[ -f "$1" ]] && grep -q -- "$2" "$1"; }

work=$(mktemp -d "${TMPDIR:-/tmp}/shearjam-slurm-test.XXXXXX")
cluster_dir=""
finish() {
  local rc=$?
  if [[ -n "$cluster_dir" && -d "$cluster_dir" ]]; then
    if [[ $rc -ne 0 ]]; then
      echo "--- slurmctld.log (tail) ---" >&2; tail -n 20 "$cluster_dir/log/slurmctld.log" >&2 || true
      echo "--- slurmd.log (tail) ---" >&2; tail -n 20 "$cluster_dir/log/slurmd.log" >&2 || true
    fi
    "$src/deploy/slurm/stop-local-cluster.sh" "$cluster_dir" || true
  fi
  rm -rf -- "$work"
  exit $rc
}
trap finish EXIT
# A plain SIGTERM/SIGINT (ctest timeout, Ctrl-C) would skip the EXIT trap and leak daemons.
trap 'exit 143' TERM
trap 'exit 130' INT

# 1. start
t0=$(date +%s.%N)
env_lines=$("$src/deploy/slurm/start-local-cluster.sh")
eval "$env_lines"
cluster_dir="$SHEARJAM_SLURM_DIR"
echo "cluster started in $(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN{printf "%.1f", b-a}') s; SLURM_CONF=$SLURM_CONF"
[[ "$(sinfo -h -o '%T')" == idle ]] || fail "node not idle after start"
pids=()
for d in munged slurmctld slurmd; do pids+=("$(cat "$cluster_dir/run/$d.pid.ours")"); done

# 2. throttled array: 3 tasks, at most 1 at a time, each prints its id and id^2 and its times.
cd "$work"
# shellcheck disable=SC2016  # expanded by the job's shell, not here
timeout 120 sbatch --wait --array=0-2%1 --time=5 --signal=B:USR1@30 \
  -o "$work/arr_%a.out" \
  --wrap 'echo "begin $(date +%s.%N)"; echo "task $SLURM_ARRAY_TASK_ID square $((SLURM_ARRAY_TASK_ID*SLURM_ARRAY_TASK_ID))"; sleep 1; echo "end $(date +%s.%N)"' \
  >"$work/array.submit" || fail "array job did not finish within 120 s or failed: $(cat "$work/array.submit")"
for i in 0 1 2; do
  f="$work/arr_$i.out"
  [[ -f "$f" ]] || fail "array task $i wrote no output"
  grep -qx "task $i square $((i*i))" "$f" || fail "array task $i output wrong: $(cat "$f")"
done
# Throttle %1: sorted by start time, each task must begin after the previous one ended.
for i in 0 1 2; do
  echo "$i $(awk '/^begin/{print $2}' "$work/arr_$i.out") $(awk '/^end/{print $2}' "$work/arr_$i.out")"
done | sort -g -k2,2 \
  | awk 'NR>1 && $2 < prev_end {bad=1; print "tasks overlap: " $0 " starts before " prev_end} {prev_end=$3} END{exit bad}' \
  || fail "array throttle %1 not honoured"
echo "array 0-2%1: 3 tasks ran one at a time with correct output"

# 3. scancel a sleeping job; its batch shell must see SIGTERM and the job must leave the queue.
cat >"$work/sleeper.sh" <<'SH'
#!/bin/bash
trap 'echo "got TERM"; exit 0' TERM
trap 'echo "got USR1"' USR1
echo "started"
# sleep in the background and wait: bash runs a trap only between commands, so a foreground
# sleep would delay it until the sleep ends.
while true; do sleep 1 & wait $!; done
SH
jid=$(sbatch --parsable -o "$work/sleeper_%j.out" "$work/sleeper.sh")
wait_until 30 is_running "$jid" || fail "job $jid not RUNNING within 30 s (state $(job_state "$jid"))"
wait_until 10 file_has "$work/sleeper_$jid.out" started || fail "job $jid did not start its script"

# 4. USR1 to the batch shell only (-b), the same delivery as --signal=B:USR1@T.
scancel --signal=USR1 --batch "$jid"
wait_until 10 file_has "$work/sleeper_$jid.out" "got USR1" || fail "USR1 did not reach job $jid's batch shell"
is_running "$jid" || fail "job $jid should survive USR1 (it traps it), state $(job_state "$jid")"
echo "USR1 reached the batch shell's trap; job still running"

scancel "$jid"
wait_until 30 not_in_queue "$jid" || fail "job $jid still in the queue 30 s after scancel: $(squeue -h -j "$jid")"
[[ "$(job_state "$jid")" == CANCELLED ]] || fail "job $jid state $(job_state "$jid"), expected CANCELLED"
wait_until 10 file_has "$work/sleeper_$jid.out" "got TERM" || fail "job $jid's batch shell did not see SIGTERM"
echo "scancel: job $jid got SIGTERM, is CANCELLED and gone from the queue"

# 5. the worker template (deploy/slurm/shearjam-worker.sbatch) with a stand-in worker: it is
#    exec'd with the server/token arguments, its array throttle holds task 1 back, and the
#    batch-shell USR1 (the time-limit warning) reaches the worker itself, which exits 0.
printf 'not-a-real-token\n' >"$work/token"; chmod 0600 "$work/token"
cat >"$work/fake-worker.sh" <<'SH'
#!/bin/bash
trap 'echo "USR1: checkpoint and exit"; exit 0' USR1
echo "args: $*"
while true; do sleep 1 & wait $!; done
SH
chmod +x "$work/fake-worker.sh"
wjid=$(sbatch --parsable --array=0-1%1 --time=5 -o "$work/worker_%a.out" \
  --export="ALL,SHEARJAM_SERVER=127.0.0.1:1,SHEARJAM_TOKEN_FILE=$work/token,SHEARJAM_WORKER=$work/fake-worker.sh" \
  "$src/deploy/slurm/shearjam-worker.sbatch")
wait_until 30 is_running "${wjid}_0" || fail "worker task 0 not RUNNING within 30 s (state $(job_state "${wjid}_0"))"
wait_until 10 file_has "$work/worker_0.out" "args: " || fail "stand-in worker did not start: $(cat "$work/worker_0.out" 2>/dev/null)"
grep -qx -- "args: --server 127.0.0.1:1 --token-file $work/token --threads 1" "$work/worker_0.out" \
  || fail "worker got unexpected arguments: $(cat "$work/worker_0.out")"
[[ "$(squeue -h -j "$wjid" -t PD -o '%r')" == *JobArrayTaskLimit* ]] \
  || fail "worker task 1 should wait for the %1 throttle: $(squeue -h -j "$wjid" -o '%i %T %r')"
scancel --signal=USR1 --batch "${wjid}_0"
wait_until 10 file_has "$work/worker_0.out" "USR1: checkpoint and exit" || fail "USR1 did not reach the exec'd worker"
wait_until 30 is_running "${wjid}_1" || fail "worker task 1 did not start after task 0 exited (state $(job_state "${wjid}_1"))"
[[ "$(job_state "${wjid}_0")" == COMPLETED ]] || fail "worker task 0 state $(job_state "${wjid}_0"), expected COMPLETED"
scancel "$wjid"
wait_until 30 not_in_queue "$wjid" || fail "worker array $wjid still queued 30 s after scancel"
echo "worker template: arguments passed, %1 throttle held, USR1 reached the worker, exit 0"

# 6. stop; every daemon the start script launched must be gone.
trap - EXIT
"$src/deploy/slurm/stop-local-cluster.sh" "$cluster_dir"
for p in "${pids[@]}"; do
  if kill -0 "$p" 2>/dev/null; then fail "process $p still alive after stop-local-cluster.sh"; fi
done
[[ ! -e "$cluster_dir" ]] || fail "cluster directory $cluster_dir not removed"
rm -rf -- "$work"
echo "PASS"
