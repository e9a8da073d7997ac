#!/usr/bin/env bash
# End-to-end tests of the `shearjam` CLI against a real shearjamd, and of its embedded default.
# usage: cli_e2e.sh SHEARJAM SHEARJAMD PYTHON_STUBS_DIR
# Every check prints one line; the script exits 1 at the end if any failed.
set -u
CLI=$(realpath "$1")
DAEMON=$(realpath "$2")
STUBS=$(realpath "$3")
HERE=$(cd "$(dirname "$0")" && pwd)
PY=/usr/bin/python3
WORK=$(mktemp -d /tmp/shearjam-cli-e2e.XXXXXX)
FAILS=0
DPID=""
RPIDS=()

cleanup() {
    [ -n "$DPID" ] && kill "$DPID" 2>/dev/null && wait "$DPID" 2>/dev/null
    for p in "${RPIDS[@]}"; do kill "$p" 2>/dev/null && wait "$p" 2>/dev/null; done
    rm -rf "$WORK"
}
trap cleanup EXIT

free_port() { $PY -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }

# expect RC PATTERN CMD...: runs CMD (stdout -> $WORK/out, stderr -> $WORK/err, at most 40 s); the exit code must
# be RC and PATTERN (an extended regex; "" for none) must occur in stdout or stderr.
expect() {
    local want=$1 pattern=$2
    shift 2
    # A hung call fails this check (rc 124) instead of the whole test at ctest's timeout.
    timeout 40 "$@" >"$WORK/out" 2>"$WORK/err"
    local rc=$?
    local ok=1
    [ "$rc" = "$want" ] || ok=0
    if [ -n "$pattern" ] && ! cat "$WORK/out" "$WORK/err" | grep -Eq -- "$pattern"; then ok=0; fi
    if [ $ok = 1 ]; then
        echo "ok    rc=$rc  $*"
    else
        echo "FAIL  rc=$rc (wanted $want, pattern '$pattern')  $*"
        echo "----- stdout"; head -c 3000 "$WORK/out"; echo "----- stderr"; head -c 3000 "$WORK/err"; echo "-----"
        FAILS=$((FAILS + 1))
    fi
}
check() {  # check DESCRIPTION CONDITION...
    local what=$1
    shift
    if "$@"; then echo "ok    $what"; else echo "FAIL  $what"; FAILS=$((FAILS + 1)); fi
}

PORT=$(free_port)
SERVER=127.0.0.1:$PORT
"$DAEMON" --listen "$SERVER" --db "$WORK/daemon.db" --workers 2 >"$WORK/daemon.log" 2>&1 &
DPID=$!
for _ in $(seq 100); do
    "$CLI" --server "$SERVER" --deadline 1 info >/dev/null 2>&1 && break
    sleep 0.1
done
S=(--server "$SERVER")
SMALL=(--n 64 --dphi 1e-3 --omega 0.1 --cycles-initial 2 --cycles-probe 1 --samples-per-cycle 32)

echo "== against shearjamd at $SERVER"
expect 0 "engine version" "$CLI" "${S[@]}" info
expect 0 "Subcommands" "$CLI" --help
expect 0 "--gamma0" "$CLI" submit sweep --help
expect 0 "--view" "$CLI" loop --help

# A sweep with --wait: progress bar, then the G' table and the phase grid.
expect 0 "phase diagram" "$CLI" "${S[@]}" submit sweep "${SMALL[@]}" --phi 0.80,0.84 --gamma0 0.02,0.2 --theta 0,pi/2 --seed 7 --wait
SWEEP=$(grep -Eo 'submitted job [0-9]+' "$WORK/out" | grep -Eo '[0-9]+')
check "sweep submitted (id '$SWEEP')" test -n "$SWEEP"
check "results table printed" grep -q "G'" "$WORK/out"
check "progress bar reached SUCCEEDED" grep -Eq '100.0% SUCCEEDED' "$WORK/err"
check "phase grid has only J/SJ/F/UJ cells" bash -c "sed -n '/^g0_I/,/^G.0/p' '$WORK/out' | sed '1,2d;\$d' | awk '{for(i=2;i<=NF;i++) if (\$i!~/^(J|SJ|F|UJ)\$/) exit 1}'"

# Deduplication: the same sweep again is the same job, printed alone with -q.
expect 0 "^${SWEEP}\$" "$CLI" "${S[@]}" -q submit sweep "${SMALL[@]}" --phi 0.80,0.84 --gamma0 0.02,0.2 --theta 0,pi/2 --seed 7

expect 0 "SUCCEEDED" "$CLI" "${S[@]}" list
expect 0 "osc" "$CLI" "${S[@]}" list --kind osc --state succeeded --parent "$SWEEP"
check "8 oscillation children listed" test "$(grep -cE '^ *[0-9]+ +osc +SUCCEEDED' "$WORK/out")" = 8
expect 0 "SUCCEEDED" "$CLI" "${S[@]}" show "$SWEEP"
expect 0 "" "$CLI" "${S[@]}" show "$SWEEP" --json
check "show --json is JSON with the sweep's id" $PY -c "import json,sys; j=json.load(open('$WORK/out')); sys.exit(j['id']!='$SWEEP')"

expect 0 "^job_id,sweep_id" "$CLI" "${S[@]}" results --sweep "$SWEEP" --csv
check "results --csv has 8 rows" test "$(($(wc -l <"$WORK/out") - 1))" = 8
OSC=$(sed -n 2p "$WORK/out" | cut -d, -f1)
# Provenance (docs/CLIENTS.md, "Provenance"): every CSV row names its spec hash, engine, build, seed, canonical spec.
check "results --csv: provenance columns, canonical spec is JSON, seed 7" $PY -c "
import csv, json, sys
rows = list(csv.DictReader(open('$WORK/out')))
ok = all(r['provenance_seed'] == '7' and len(r['provenance_spec_hash']) == 16 and r['provenance_engine_version']
         and r['provenance_git_revision'] and json.loads(r['provenance_canonical_spec'])['oscillation'] for r in rows)
sys.exit(not (ok and len(rows) == 8))"
expect 0 "provenance: spec hash [0-9a-f]{16}, engine [0-9.]+, git [0-9a-z-]+, seed 7 \(recorded when it finished\)" "$CLI" "${S[@]}" show "$OSC"
check "show prints the canonical spec (one line of JSON)" $PY -c "
import json, sys
line = [l for l in open('$WORK/out') if l.startswith('  canonical spec: ')][0]
sys.exit('oscillation' not in json.loads(line.split(': ', 1)[1]))"
expect 0 "" "$CLI" "${S[@]}" results --sweep "$SWEEP" --json
check "results --json has 8 rows" $PY -c "import json,sys; sys.exit(len(json.load(open('$WORK/out'))['rows'])!=8)"
expect 0 "G''" "$CLI" "${S[@]}" results --sweep "$SWEEP" --phi 0.83: --theta 0
check "results filters: 2 rows with phi >= 0.83, theta = 0" test "$(grep -cE '^ *[0-9]+ +64 ' "$WORK/out")" = 2
expect 0 "cycles" "$CLI" "${S[@]}" results --sweep "$SWEEP" --cycles
expect 0 "UJ|SJ|J|F" "$CLI" "${S[@]}" phase "$SWEEP"
expect 0 "labels" "$CLI" "${S[@]}" phase "$SWEEP" --json
expect 0 "phase diagram over 1 seed \(7\) for theta = 0, pi/2" "$CLI" "${S[@]}" phase "$SWEEP" --ensemble

# Seeds as an axis (docs/MODEL.md §10): two compressions, the same grid; ± columns and seed shares.
expect 0 "J 2/2|UJ 2/2|SJ 2/2|F 2/2|J 1/2|UJ 1/2|SJ 1/2|F 1/2" "$CLI" "${S[@]}" submit sweep "${SMALL[@]}" --phi 0.80,0.84 --gamma0 0.02 --seeds 7,8 --wait
ENS=$("$CLI" "${S[@]}" -q submit sweep "${SMALL[@]}" --phi 0.80,0.84 --gamma0 0.02 --seeds 7,8)
expect 0 " ± " "$CLI" "${S[@]}" results --sweep "$ENS" --ensemble
expect 0 "^sweep_id,n,mu,phi,.*,seeds,job_ids,storage_modulus_mean,storage_modulus_standard_error" "$CLI" "${S[@]}" results --sweep "$ENS" --ensemble --csv
expect 0 "phi_iso = " "$CLI" "${S[@]}" phase "$ENS"
# --follow on a finished sweep: the final diagram once, then it returns.
expect 0 "phi_iso = " "$CLI" "${S[@]}" phase "$ENS" --follow
expect 2 "--ensemble needs --sweep" "$CLI" "${S[@]}" results --ensemble
expect 2 "seeds.values\[1\].*duplicate" "$CLI" "${S[@]}" submit sweep "${SMALL[@]}" --phi 0.80 --gamma0 0.02 --seeds 3,3
expect 2 "preparation.seed.*unset when seeds" "$CLI" "${S[@]}" submit sweep "${SMALL[@]}" --phi 0.80 --gamma0 0.02 --seeds 3,4 --seed 2
expect 2 "--seeds = '1,x' is not" "$CLI" "${S[@]}" submit sweep "${SMALL[@]}" --phi 0.80 --gamma0 0.02 --seeds 1,x

# Loops: replay, resume, a compact view.
expect 0 "^seq,cycle,t,gamma,shear_stress,pressure" "$CLI" "${S[@]}" loop "$OSC"
check "loop: 3 cycles x 32 samples, seq gap-free" $PY -c "
import csv,sys; r=list(csv.DictReader(open('$WORK/out')))
sys.exit(not (len(r)==96 and [int(x['seq']) for x in r]==list(range(96))))"
expect 0 "" "$CLI" "${S[@]}" loop "$OSC" --from-seq 90 --replay-only --no-header
check "loop --from-seq 90: samples 90..95" test "$(cut -d, -f1 "$WORK/out" | tr '\n' ' ')" = "90 91 92 93 94 95 "
expect 0 "sigma vs gamma" "$CLI" "${S[@]}" loop "$OSC" --view

# A live loop: opened while the run is queued behind its preparation, it delivers every sample.
PREP=$("$CLI" "${S[@]}" -q submit prepare --n 128 --phi 0.82 --dphi 1e-3 --seed 3)
LIVE=$("$CLI" "${S[@]}" -q submit oscillate --from-prep "$PREP" --phi 0.82 --gamma0 0.1 --omega 0.05 \
    --cycles-initial 10 --cycles-probe 2 --samples-per-cycle 16)
check "live job queued or running when the stream opens" bash -c "'$CLI' --server $SERVER show $LIVE | grep -Eq 'QUEUED|RUNNING'"
expect 0 "" "$CLI" "${S[@]}" loop "$LIVE"
check "live loop: 12 cycles x 16 samples" test "$(($(wc -l <"$WORK/out") - 1))" = 192
expect 0 "SUCCEEDED" "$CLI" "${S[@]}" watch "$LIVE"

# States: LAMMPS data out, imported back; native bytes to a file.
expect 0 "LAMMPS data" "$CLI" "${S[@]}" state --final "$OSC" --lammps -o "$WORK/final.data"
check "LAMMPS data file written" grep -q "atoms" "$WORK/final.data"
expect 0 "^[0-9]+\$" "$CLI" "${S[@]}" -q import "$WORK/final.data" --name e2e
IMPORTED=$(cat "$WORK/out")
expect 0 "imported" "$CLI" "${S[@]}" state --list
expect 0 "native" "$CLI" "${S[@]}" state "$IMPORTED" -o "$WORK/state.bin"
check "native state written" test -s "$WORK/state.bin"
expect 0 "" "$CLI" "${S[@]}" state --prep "$PREP" --phi 0.82 --lammps
# The OVITO-readable LAMMPS dump frame.
expect 0 "^ITEM: TIMESTEP" "$CLI" "${S[@]}" state --final "$OSC" --dump
check "state --dump: one frame with 64 atoms" bash -c "grep -A1 'ITEM: NUMBER OF ATOMS' '$WORK/out' | tail -1 | grep -qx 64"
check "state --dump: its header line names the job and its build" grep -Eq "^ITEM: NUMBER OF ATOMS # shearjam job $OSC: spec_hash [0-9a-f]{16}, engine" "$WORK/out"
expect 2 "excludes" "$CLI" "${S[@]}" state --final "$OSC" --dump --lammps

# --spec: a JobSpec in protobuf's JSON mapping; flags override its fields.
cat >"$WORK/prep.json" <<'EOF'
{"preparation": {"n": 64, "phiTargets": [0.8], "dphi": 0.001, "seed": 21}}
EOF
expect 0 "SUCCEEDED" "$CLI" "${S[@]}" submit --spec "$WORK/prep.json" --wait
expect 0 "N=64" "$CLI" "${S[@]}" submit prepare --spec "$WORK/prep.json" --seed 22
check "--seed overrode the file's seed" bash -c "'$CLI' --server $SERVER show \$(grep -Eo 'job [0-9]+' '$WORK/out' | head -1 | grep -Eo '[0-9]+') --json | grep -q '\"seed\": \"22\"'"
# An oscillation's shared parameters nested (params, as a sweep's) or flat are one job; a flag
# overrides the file's field in the form the file used.
cat >"$WORK/osc_nested.json" <<EOF
{"oscillation": {"preparation": {"jobId": "$PREP", "phi": 0.82}, "gamma0Initial": 0.1,
                 "params": {"omega": 0.02, "cyclesInitial": 0, "cyclesProbe": 1, "samplesPerCycle": 8}}}
EOF
NESTED=$("$CLI" "${S[@]}" -q submit oscillate --spec "$WORK/osc_nested.json" --omega 0.05)
FLAT=$("$CLI" "${S[@]}" -q submit oscillate --from-prep "$PREP" --phi 0.82 --gamma0 0.1 --omega 0.05 \
    --cycles-initial 0 --cycles-probe 1 --samples-per-cycle 8)
check "nested params and the same flat flags name one job ($NESTED, $FLAT)" test -n "$NESTED" -a "$NESTED" = "$FLAT"

# Cancel: a long run, cancelled; watching it then exits 4.
LONG=$("$CLI" "${S[@]}" -q submit oscillate --from-prep "$PREP" --phi 0.82 --gamma0 0.1 --omega 0.01 --cycles-initial 1000)
# Priority: a job waiting behind LONG takes a new one; a finished job, an unknown one and a value
# out of range are refused with the exit codes of docs/CLIENTS.md, and nothing changes.
WAITING=$("$CLI" "${S[@]}" -q submit prepare --n 64 --phi 0.8 --dphi 1e-3 --seed 29 --depends-on "$LONG")
expect 0 "job $WAITING: priority -3 \(QUEUED\)" "$CLI" "${S[@]}" priority "$WAITING" -3
expect 0 "priority: -3" "$CLI" "${S[@]}" show "$WAITING"
expect 2 "priority = 1001 is out of range: allowed \[-1000, 1000\]" "$CLI" "${S[@]}" priority "$WAITING" 1001
expect 9 "job $PREP is SUCCEEDED: a priority orders only queued jobs" "$CLI" "${S[@]}" priority "$PREP" 5
expect 5 "job_id = 999999 does not exist" "$CLI" "${S[@]}" priority 999999 5
expect 0 "priority: -3" "$CLI" "${S[@]}" show "$WAITING"
# CancelJob waits up to 3 s for the run to stop; a loaded machine may need longer (then RUNNING, stopping).
expect 0 "CANCELLED|RUNNING" "$CLI" "${S[@]}" cancel "$LONG"
expect 4 "CANCELLED" "$CLI" "${S[@]}" watch "$LONG"

echo "== bad input: non-zero exit codes and messages that say what to do"
NJOBS=$("$CLI" "${S[@]}" list | wc -l)
expect 2 "n = 1 .*allowed" "$CLI" "${S[@]}" submit sweep --n 1 --phi 0.8 --gamma0 0.1
expect 2 "dphi = -1" "$CLI" "${S[@]}" submit prepare --n 64 --phi 0.8 --dphi -1
expect 2 "--phi = 'abc' is not" "$CLI" "${S[@]}" submit sweep --n 64 --phi abc --gamma0 0.1
expect 2 "--gamma0 = '1:0.1:x10' is not" "$CLI" "${S[@]}" submit sweep --n 64 --phi 0.8 --gamma0 1:0.1:x10
expect 2 "needs --n" "$CLI" "${S[@]}" submit prepare --phi 0.8
expect 2 "needs a starting state" "$CLI" "${S[@]}" submit oscillate --gamma0 0.1
expect 2 "subcommand" "$CLI" "${S[@]}" submit
echo '{"sweep": {"nonsense": 1}}' >"$WORK/bad.json"
expect 2 "not a JobSpec" "$CLI" "${S[@]}" submit --spec "$WORK/bad.json"
expect 2 "different kind" "$CLI" "${S[@]}" submit sweep --spec "$WORK/prep.json"
check "refused submissions stored nothing" test "$("$CLI" "${S[@]}" list | wc -l)" = "$NJOBS"
expect 5 "does not exist|not found|NOT_FOUND" "$CLI" "${S[@]}" show 999999
expect 5 "what to do" "$CLI" "${S[@]}" loop 999999
expect 5 "" "$CLI" "${S[@]}" state 999999 --lammps
expect 2 "state needs exactly one" "$CLI" "${S[@]}" state
expect 2 "--state = bogus" "$CLI" "${S[@]}" list --state bogus
expect 2 "" "$CLI" "${S[@]}" list --no-such-flag
expect 2 "" "$CLI" "${S[@]}" show notanumber
expect 2 "" "$CLI" --tls-ca "$WORK/missing.pem" "${S[@]}" info
# issue 11.7: exit codes as documented; integers parsed strictly; contradictory sources refused;
# lost output is an error; an unknown job's loop prints no CSV header.
expect 5 "sweep_id = 99999 does not exist" "$CLI" "${S[@]}" results --sweep 99999
expect 2 "the id of a sweep job" "$CLI" "${S[@]}" results --sweep "$OSC"
expect 5 "sweep_id = 99999 does not exist" "$CLI" "${S[@]}" phase 99999
expect 2 "--n: '99999999999999999999' is not a whole number" "$CLI" "${S[@]}" submit prepare --n 99999999999999999999 --phi 0.8
expect 2 "--depends-on: '-3' is not a whole number" "$CLI" "${S[@]}" submit prepare --n 16 --phi 0.8 --depends-on 1,-3
expect 2 "'-1' is not a whole number" "$CLI" "${S[@]}" show -- -1
expect 2 "--priority: '3000000000' is not a whole number" "$CLI" "${S[@]}" submit prepare --n 16 --phi 0.8 --priority 3000000000
expect 2 "--state excludes --(from-prep|phi)" "$CLI" "${S[@]}" submit oscillate --state 1 --from-prep 1 --phi 0.8
expect 2 "--state excludes --phi" "$CLI" "${S[@]}" submit oscillate --state 1 --phi 0.8
expect 5 "job_id = 999999 does not exist" "$CLI" "${S[@]}" loop 999999
check "loop of an unknown job: no CSV header on stdout" test ! -s "$WORK/out"
head -c 4096 /dev/urandom >"$WORK/junk.bin"
expect 2 "junk.bin is not a LAMMPS data file" "$CLI" "${S[@]}" import "$WORK/junk.bin"
check "import of binary junk: no libprotobuf noise" bash -c "! grep -q libprotobuf '$WORK/err'"
expect 2 "cannot write the output to stdout: No space left on device" bash -c "'$CLI' --server $SERVER results --sweep $SWEEP --csv >/dev/full"
expect 2 "cannot write the output to stdout: No space left on device" bash -c "'$CLI' --server $SERVER loop $OSC >/dev/full"
expect 2 "cannot write the output to stdout" bash -c "'$CLI' --server $SERVER list >/dev/full"
expect 0 "shearjamd [0-9]" "$DAEMON" --version
expect 2 "bogus not in" "$DAEMON" --log-level bogus --db "$WORK/never.db"
check "--log-level bogus: no database created" test ! -e "$WORK/never.db"
check "nothing was stored by the refused commands" test "$("$CLI" "${S[@]}" list | wc -l)" = "$NJOBS"

# issue 11.6: a finished job's progress is its real end, not the last heartbeat.
expect 0 "100(\\.0)?%, cycle 12/12, step" "$CLI" "${S[@]}" show "$LIVE"
check "state --list: box side L and strain are filled in (no 0 in the L column)" bash -c \
    "'$CLI' --server $SERVER state --list | awk 'NR > 1 && \$6 == \"0\" {bad = 1} END {exit bad}'"

# issue 11.3: a dependency that was cancelled fails the dependent at once, naming it; the same
# spec with other dependencies is another job, not the stuck one.
expect 4 "dependency job $LONG was cancelled" "$CLI" "${S[@]}" submit prepare --n 64 --phi 0.8 --dphi 1e-3 --seed 31 \
    --depends-on "$LONG" --wait
expect 0 "SUCCEEDED" "$CLI" "${S[@]}" submit prepare --n 64 --phi 0.8 --dphi 1e-3 --seed 31 --depends-on "$PREP" --wait
check "resubmitted with another dependency: a new job" bash -c "! grep -q 'an identical job existed' '$WORK/out'"

CLOSED=$(free_port)
expect 3 "start one with .shearjamd --listen 127.0.0.1:$CLOSED" "$CLI" --server "127.0.0.1:$CLOSED" --deadline 2 list

# start_recorder NAME [CERT KEY [CLIENT_CA]]: a recording stand-in server; sets RPORT.
start_recorder() {
    local name=$1
    shift
    PYTHONPATH="$STUBS" $PY "$HERE/record_server.py" "$WORK/$name.port" "$WORK/$name.log" "$@" &
    RPIDS+=($!)
    for _ in $(seq 100); do [ -s "$WORK/$name.port" ] && break; sleep 0.1; done
    RPORT=$(cat "$WORK/$name.port")
}

echo "== the token reaches the daemon as 'authorization: Bearer <token>'"
start_recorder rec
expect 0 "recorder" "$CLI" --server "127.0.0.1:$RPORT" --token t0ken --deadline 5 info
expect 0 "recorder" env SHEARJAM_TOKEN=envtoken "$CLI" --server "127.0.0.1:$RPORT" info
check "bearer token sent from --token and from \$SHEARJAM_TOKEN, with the deadline" $PY -c "
import json,sys; calls=[json.loads(l) for l in open('$WORK/rec.log')]
sys.exit(not (calls[0]['metadata'].get('authorization')=='Bearer t0ken' and 0<calls[0]['time_remaining']<=5.1
              and calls[1]['metadata'].get('authorization')=='Bearer envtoken'))"

echo "== TLS (--tls-ca) and mutual TLS (--tls-cert/--tls-key)"
C=$WORK/certs
bash "$HERE/make_certs.sh" "$C"
start_recorder tls "$C/server.pem" "$C/server.key"
expect 0 "recorder" "$CLI" --server "127.0.0.1:$RPORT" --tls-ca "$C/ca.pem" --token tls-token info
check "token sent over TLS" grep -q '"Bearer tls-token"' "$WORK/tls.log"
expect 3 "no daemon answered" "$CLI" --server "127.0.0.1:$RPORT" --deadline 3 info
start_recorder mtls "$C/server.pem" "$C/server.key" "$C/ca.pem"
expect 0 "recorder" "$CLI" --server "127.0.0.1:$RPORT" --tls-ca "$C/ca.pem" --tls-cert "$C/client.pem" --tls-key "$C/client.key" info
expect 3 "" "$CLI" --server "127.0.0.1:$RPORT" --tls-ca "$C/ca.pem" --deadline 3 info
expect 2 "needs --tls-key" "$CLI" --server "127.0.0.1:$RPORT" --tls-ca "$C/ca.pem" --tls-cert "$C/client.pem" info

echo "== embedded default: no --server and nothing at the default address"
mkdir -p "$WORK/fresh"
cd "$WORK/fresh" || exit 1
export SHEARJAM_DEFAULT_SERVER=127.0.0.1:$(free_port)
expect 0 "phase diagram" "$CLI" submit sweep --n 64 --dphi 1e-3 --omega 0.1 --cycles-initial 2 --cycles-probe 1 \
    --samples-per-cycle 16 --phi 0.80,0.84 --gamma0 0.05 --theta 0
check "embedded daemon announced" grep -q "running an embedded one on shearjam.db" "$WORK/err"
check "./shearjam.db created" test -s "$WORK/fresh/shearjam.db"
expect 0 "G'" "$CLI" results
check "results persisted across embedded runs (2 rows)" test "$(grep -cE '^ *[0-9]+ +64 ' "$WORK/out")" = 2
expect 0 "UJ|SJ|J|F" "$CLI" -q phase 1
expect 3 "no daemon answered" "$CLI" --no-embedded list
expect 2 "cannot start the embedded daemon" "$CLI" --db "$WORK/daemon.db" list
unset SHEARJAM_DEFAULT_SERVER

"$CLI" "${S[@]}" info >/dev/null 2>&1 || { echo "FAIL  the daemon died during the tests; its log:"; tail -20 "$WORK/daemon.log"; FAILS=$((FAILS + 1)); }
echo "== $FAILS failure(s)"
[ "$FAILS" = 0 ]
