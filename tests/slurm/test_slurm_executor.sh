#!/usr/bin/env bash
# shearjamd --executor slurm on a local one-node Slurm cluster (deploy/slurm/start-local-cluster.sh):
#   1. a sweep (N = 64, omega = 0.1, 2 phi x 2 gamma0 x 1 theta) runs through sbatch-started
#      shearjam-worker processes, and every result and per-cycle G', G'' equals, to the last bit
#      (CSV at full precision), the same sweep run by the local executor;
#   2. a longer oscillation: its worker is killed mid-job with scancel (SIGTERM); the worker posts
#      its checkpoint and releases the job, which is requeued, leased again (attempt 2), resumes
#      from the checkpoint, and ends with results and loop samples identical to the local run's;
#   3. another oscillation's worker is SIGKILLed (no release): its lease (6 s here) expires, the
#      daemon's reaper requeues the job, which resumes from its checkpoint (attempt 2), results
#      identical to the local run's;
#   4. a running remote job cancelled with `shearjam cancel` ends CANCELLED (the worker learns it
#      from its heartbeat's reply).
# Exit 77 (ctest SKIP_RETURN_CODE) without the Slurm/munge binaries or root.
#
# Usage: test_slurm_executor.sh SOURCE_DIR SHEARJAMD SHEARJAM_WORKER SHEARJAM_CLI
set -euo pipefail

src="$1"; shearjamd="$2"; worker="$3"; cli="$4"
export PATH="$PATH:/usr/sbin"
missing=()
for bin in munged mungekey munge slurmctld slurmd sbatch squeue scancel sinfo scontrol; do
  command -v "$bin" >/dev/null 2>&1 || missing+=("$bin")
done
if (( ${#missing[@]} )); then echo "SKIP: Slurm/munge binaries not found (${missing[*]})"; exit 77; fi
if [[ "$(id -u)" -ne 0 ]]; then echo "SKIP: the local Slurm cluster needs root"; exit 77; fi
py=/usr/bin/python3

fail() { echo "FAIL: $*" >&2; exit 1; }
wait_until() {
  local deadline=$(( $(date +%s) + $1 )); shift
  until "$@"; do (( $(date +%s) < deadline )) || return 1; sleep 0.2; done
}
free_port() {
  local p
  for _ in $(seq 1 200); do
    p=$(( 20000 + RANDOM % 40000 ))
    ss -Htln "sport = :$p" 2>/dev/null | grep -q . || { echo "$p"; return 0; }
  done
  return 1
}
# sql DB QUERY: one read-only query, rows as "a|b|c"
sql() {
  "$py" - "$1" "$2" <<'PY'
import sqlite3, sys
c = sqlite3.connect("file:" + sys.argv[1] + "?mode=ro", uri=True, timeout=10)
for row in c.execute(sys.argv[2]):
    print("|".join(str(v) for v in row))
PY
}

work=$(mktemp -d "${TMPDIR:-/tmp}/shearjam-slurmx.XXXXXX")
cluster_dir=""; daemon_pid=""
stop_daemon() {
  if [[ -n "$daemon_pid" ]] && kill -0 "$daemon_pid" 2>/dev/null; then
    kill -TERM "$daemon_pid"
    for _ in $(seq 1 100); do kill -0 "$daemon_pid" 2>/dev/null || break; sleep 0.1; done
    kill -0 "$daemon_pid" 2>/dev/null && { echo "daemon $daemon_pid ignored SIGTERM" >&2; kill -KILL "$daemon_pid"; }
  fi
  daemon_pid=""
}
finish() {
  local rc=$?
  stop_daemon
  if [[ $rc -ne 0 ]]; then
    for f in "$work"/*.log "$work"/shearjam-worker-*.out; do
      [[ -f "$f" ]] && { echo "--- $f (tail) ---" >&2; tail -n 25 "$f" >&2; }
    done
  fi
  [[ -n "$cluster_dir" && -d "$cluster_dir" ]] && { "$src/deploy/slurm/stop-local-cluster.sh" "$cluster_dir" || true; }
  rm -rf -- "$work"
  exit $rc
}
trap finish EXIT
trap 'exit 143' TERM
trap 'exit 130' INT

t0=$(date +%s)
eval "$("$src/deploy/slurm/start-local-cluster.sh")"
cluster_dir="$SHEARJAM_SLURM_DIR"
echo "cluster up ($(( $(date +%s) - t0 )) s)"

# A token the daemon requires (when it supports --token-file) and the workers send.
head -c 24 /dev/urandom | od -An -tx1 | tr -d ' \n' >"$work/token"; chmod 0600 "$work/token"
auth=(); cli_auth=()
if "$shearjamd" --help 2>&1 | grep -q -- '--token-file'; then
  auth=(--token-file "$work/token"); cli_auth=(--token "$(cat "$work/token")")
fi

port=$(free_port) || fail "no free port"
addr="127.0.0.1:$port"
start_daemon() {  # NAME ARGS...
  local name=$1; shift
  "$shearjamd" --listen "$addr" "${auth[@]}" --log-level info "$@" >"$work/$name.log" 2>&1 &
  daemon_pid=$!
  wait_until 20 grep -q "serving on" "$work/$name.log" || fail "$name daemon did not start: $(tail -n 5 "$work/$name.log")"
}
sj() { timeout 150 "$cli" --server "$addr" "${cli_auth[@]}" --no-embedded -q "$@"; }

# shellcheck disable=SC2054  # the commas are the CLI's list syntax
small=(--n 64 --phi 0.84,0.86 --gamma0 0.01,0.1 --theta 0 --omega 0.1 --dphi 1e-2 --cycles-initial 2 --cycles-probe 2 --samples-per-cycle 32)
# a few seconds of stepping: long enough to kill its worker after a checkpoint and before the end.
# progress_of DB SWEEP: what each finished job of a sweep shows as its progress (cycle, cycles,
# step; not the rate), one line per job: a job finished by a worker must read like a local one.
progress_of() {
  sql "$1" "SELECT job_id FROM sweep_members WHERE sweep_id = $2 ORDER BY job_id" | while read -r j; do
    echo "job $j $(sj show "$j" --json | tr -d ' \n' | grep -oE '"(fraction|cycle|cycles_total|step)":"?[0-9.]+' | tr '\n' ' ')"
  done
}
# osc_of DB SWEEP: the oscillation job of a one-point sweep
osc_of() { sql "$1" "SELECT j.id FROM jobs j JOIN sweep_members m ON m.job_id = j.id WHERE m.sweep_id = $2 AND j.kind = 2"; }
long=(--n 64 --phi 0.86 --gamma0 0.1 --theta 0 --omega 0.01 --dphi 1e-2 --cycles-initial 60 --cycles-probe 10 --samples-per-cycle 32)
# The same preparation (deduplicated), other points: one for the SIGKILL, one (long) to cancel.
long3=(--n 64 --phi 0.86 --gamma0 0.05 --theta 0 --omega 0.01 --dphi 1e-2 --cycles-initial 60 --cycles-probe 10 --samples-per-cycle 32)
long4=(--n 64 --phi 0.86 --gamma0 0.02 --theta 0 --omega 0.01 --dphi 1e-2 --cycles-initial 200 --cycles-probe 10 --samples-per-cycle 32)

# ---- reference: the local executor
start_daemon local --db "$work/local.db" --workers 2
a=$(sj submit sweep "${small[@]}"); sj watch "$a" >/dev/null || fail "local sweep $a failed"
sj results --sweep "$a" --cycles --csv >"$work/local_small.csv"
progress_of "$work/local.db" "$a" >"$work/local_progress.txt"
b=$(sj submit sweep "${long[@]}"); sj watch "$b" >/dev/null || fail "local sweep $b failed"
sj results --sweep "$b" --cycles --csv >"$work/local_long.csv"
long_osc=$(sql "$work/local.db" "SELECT job_id FROM sweep_members WHERE sweep_id = $b" | while read -r j; do
  sql "$work/local.db" "SELECT id FROM jobs WHERE id = $j AND kind = 2"; done | head -n 1)
[[ -n "$long_osc" ]] || fail "no oscillation job in local sweep $b"
sj loop "$long_osc" >"$work/local_loop.csv" || fail "loop of local job $long_osc"
c=$(sj submit sweep "${long3[@]}"); sj watch "$c" >/dev/null || fail "local sweep $c failed"
sj results --sweep "$c" --cycles --csv >"$work/local_long3.csv"
stop_daemon
[[ $(wc -l <"$work/local_small.csv") -eq 17 ]] || fail "expected 4 points x 4 cycles + header: $(cat "$work/local_small.csv")"
echo "local executor: sweeps $a, $b done ($(( $(date +%s) - t0 )) s)"

# ---- the Slurm executor, on a fresh database: the same submissions get the same ids
start_daemon slurm --db "$work/slurm.db" --executor slurm \
  --slurm-batch-script "$src/deploy/slurm/shearjam-worker.sbatch" --slurm-worker "$worker" \
  --slurm-token-file "$work/token" --slurm-max-parallel 2 --slurm-poll-s 2 --slurm-time 10 \
  --slurm-log-dir "$work" --slurm-lease-ttl-s 6
a2=$(sj submit sweep "${small[@]}")
[[ "$a2" == "$a" ]] || fail "sweep id $a2 on the slurm daemon, $a locally"
sj watch "$a2" >/dev/null || fail "slurm sweep $a2 failed: $(sj show "$a2")"
sj results --sweep "$a2" --cycles --csv >"$work/slurm_small.csv"
diff "$work/local_small.csv" "$work/slurm_small.csv" >&2 || fail "slurm results differ from local ones (diff above)"
progress_of "$work/slurm.db" "$a2" >"$work/slurm_progress.txt"
grep -q '"step":"[1-9]' "$work/local_progress.txt" || fail "no step count in the local progress: $(cat "$work/local_progress.txt")"
diff "$work/local_progress.txt" "$work/slurm_progress.txt" >&2 ||
  fail "jobs finished by workers show another final progress than local ones (diff above)"
grep -q "submitted" "$work/slurm.log" || fail "the daemon never ran sbatch"
owners=$(sql "$work/slurm.db" "SELECT count(*) FROM jobs WHERE kind != 3 AND attempts = 1 AND state = 3")
[[ "$owners" -eq 5 ]] || fail "expected 5 jobs (1 preparation, 4 oscillations) succeeded in one attempt, got $owners"
ls "$work"/shearjam-worker-*.out >/dev/null 2>&1 || fail "no worker output files"
echo "slurm executor: sweep $a2 identical to local (every result and per-cycle G', G'') ($(( $(date +%s) - t0 )) s)"

# ---- kill the worker of a running oscillation mid-job
b2=$(sj submit sweep "${long[@]}")
[[ "$b2" == "$b" ]] || fail "sweep id $b2 on the slurm daemon, $b locally"
has_checkpoint() {  # JOB: running, with a checkpoint of >= 3 cycles (32 samples each)
  [[ -n "$(sql "$work/slurm.db" "SELECT j.lease_owner FROM jobs j JOIN checkpoints c ON c.job_id = j.id WHERE j.id = $1 AND j.state = 2 AND c.next_seq >= 96")" ]]
}
wait_until 90 has_checkpoint "$long_osc" || fail "job $long_osc not running with a checkpoint of >= 3 cycles within 90 s: $(sj show "$long_osc")"
owner=$(sql "$work/slurm.db" "SELECT lease_owner FROM jobs WHERE id = $long_osc")
slurm_id=${owner#slurm/}
[[ "$owner" == slurm/* && -n "$slurm_id" ]] || fail "unexpected lease owner '$owner'"
scancel "$slurm_id"
echo "scancel $slurm_id (worker of job $long_osc)"
sj watch "$b2" >/dev/null || fail "slurm sweep $b2 failed after the kill: $(sj show "$long_osc")"
attempts=$(sql "$work/slurm.db" "SELECT attempts FROM jobs WHERE id = $long_osc")
[[ "$attempts" -eq 2 ]] || fail "job $long_osc: $attempts attempt(s), expected 2"
grep -q "job $long_osc: released by $owner" "$work/slurm.log" || fail "the killed worker did not release job $long_osc"
grep -hq "job $long_osc: resuming oscillation" "$work"/shearjam-worker-*.out || fail "no worker resumed job $long_osc from its checkpoint"
sj results --sweep "$b2" --cycles --csv >"$work/slurm_long.csv"
diff "$work/local_long.csv" "$work/slurm_long.csv" >&2 || fail "resumed results differ from the local run's (diff above)"
sj loop "$long_osc" >"$work/slurm_loop.csv" || fail "loop of slurm job $long_osc"
cmp "$work/local_loop.csv" "$work/slurm_loop.csv" || fail "resumed loop samples differ from the local run's"
echo "killed worker: job $long_osc requeued, resumed from its checkpoint (attempt 2), results and $(wc -l <"$work/slurm_loop.csv") loop lines identical ($(( $(date +%s) - t0 )) s)"

# ---- SIGKILL a worker: nothing is released; the lease expires and the reaper requeues the job
c2=$(sj submit sweep "${long3[@]}")
[[ "$c2" == "$c" ]] || fail "sweep id $c2 on the slurm daemon, $c locally"
osc3=$(osc_of "$work/slurm.db" "$c2")
wait_until 90 has_checkpoint "$osc3" || fail "job $osc3 not running with a checkpoint within 90 s: $(sj show "$osc3")"
owner3=$(sql "$work/slurm.db" "SELECT lease_owner FROM jobs WHERE id = $osc3")
# Slurm turns `scancel --signal=KILL` into its usual SIGTERM-then-KILL termination, which the
# worker handles gracefully; a node crash is a SIGKILL to the worker's own PIDs (this node).
sid=$(squeue -h -j "${owner3#slurm/}" -o '%A')
pids=$(scontrol listpids "$sid" | awk 'NR > 1 && $1 ~ /^[0-9]+$/ {print $1}')
[[ -n "$pids" ]] || fail "no PIDs of Slurm job $sid (worker ${owner3#slurm/})"
t_kill=$(date +%s)
# shellcheck disable=SC2086
kill -KILL $pids
echo "kill -KILL ${pids//$'\n'/ } (Slurm job $sid, worker of job $osc3)"
sj watch "$c2" >/dev/null || fail "slurm sweep $c2 failed after the SIGKILL: $(sj show "$osc3")"
attempts=$(sql "$work/slurm.db" "SELECT attempts FROM jobs WHERE id = $osc3")
[[ "$attempts" -eq 2 ]] || fail "job $osc3: $attempts attempt(s), expected 2"
! grep -q "job $osc3: released" "$work/slurm.log" || fail "a SIGKILLed worker cannot have released job $osc3"
grep -hq "job $osc3: resuming oscillation" "$work"/shearjam-worker-*.out || fail "no worker resumed job $osc3 from its checkpoint"
sj results --sweep "$c2" --cycles --csv >"$work/slurm_long3.csv"
diff "$work/local_long3.csv" "$work/slurm_long3.csv" >&2 || fail "results after lease expiry differ from the local run's"
echo "SIGKILLed worker: job $osc3 requeued by lease expiry, resumed (attempt 2), identical, $(( $(date +%s) - t_kill )) s after the kill"

# ---- cancel a running remote job
d=$(sj submit sweep "${long4[@]}")
osc4=$(osc_of "$work/slurm.db" "$d")
is_running_job() { [[ "$(sql "$work/slurm.db" "SELECT state FROM jobs WHERE id = $1")" == 2 ]]; }
wait_until 60 is_running_job "$osc4" || fail "job $osc4 not running within 60 s: $(sj show "$osc4")"
sj cancel "$osc4" >/dev/null || true
is_cancelled() { [[ "$(sql "$work/slurm.db" "SELECT state FROM jobs WHERE id = $1")" == 5 ]]; }
wait_until 20 is_cancelled "$osc4" || fail "job $osc4 not CANCELLED 20 s after the request: $(sj show "$osc4")"
grep -hq "job $osc4: cancelled" "$work"/shearjam-worker-*.out || fail "the worker did not stop job $osc4 itself"
echo "cancel: remote job $osc4 CANCELLED, stopped by its worker"

stop_daemon
echo PASS
