#!/usr/bin/python3
"""SIGKILL of a real shearjamd at random moments during a sweep, restarting it each time.

After every kill and restart: every acknowledged job is present, every finished result is unchanged,
PRAGMA integrity_check is ok, and every job that was RUNNING with a checkpoint resumes from it (its
stored samples before the checkpoint's next_seq are kept; they are not recomputed from seq 0). At the
end the sweep's results and loop samples equal an uninterrupted run's (a fresh daemon, a fresh
database) bit for bit.

usage: crash_kill.py <shearjamd> <generated python dir> [--kills K] [--n N] [--cycles C] [--seed S]
  CI:   --kills 3  --n 64 --cycles 12   (ctest reliability.crash_kill)
  long: --kills 25 --n 128 --cycles 60 --max-interval 4  (docs/RELIABILITY.md)
"""
import os, random, sqlite3, sys, tempfile, time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from rel_common import Daemon, check, free_port, parse_script_args, script_parser  # noqa: E402

ap = script_parser(__doc__)
ap.add_argument("--kills", type=int, default=3)
ap.add_argument("--n", type=int, default=64)
ap.add_argument("--cycles", type=int, default=12)
ap.add_argument("--seed", type=int, default=1)
ap.add_argument("--workers", type=int, default=2)
ap.add_argument("--max-interval", type=float, default=1.2, help="kills come 0.05..this many seconds apart")
a = parse_script_args(ap)
import grpc  # noqa: E402
from shearjam.v1 import shearjam_pb2 as pb, shearjam_pb2_grpc as rpc  # noqa: E402

rng = random.Random(a.seed)
SWEEP = pb.SubmitJobRequest(spec=pb.JobSpec(sweep=pb.SweepSpec(
    preparation=pb.PreparationSpec(n=a.n, dphi=5e-3, seed=3),
    phis=[0.80, 0.84], gamma0_initials=[0.05, 0.2], thetas=[0.0],
    oscillation=pb.OscillationParams(gamma0_probe=1e-3, omega=0.05, cycles_initial=a.cycles,
                                     cycles_probe=max(2, a.cycles // 3), samples_per_cycle=16))))
SPC = 16


def start(db, log):
    d = Daemon(a.shearjamd, db, free_port(), ["--checkpoint-every-cycles", "1"], log, workers=a.workers)
    stub = rpc.ShearJamStub(grpc.insecure_channel(f"127.0.0.1:{d.port}"))
    d.ready(lambda: stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=1), timeout=60)
    return d, stub


def results(stub, sweep_id):
    rows = stub.QueryResults(pb.QueryResultsRequest(sweep_id=sweep_id, include_cycles=True, page_size=10000),
                             timeout=30).rows
    out = {}
    for r in rows:
        job = r.job_id
        r.job_id = r.sweep_id = 0
        # The provenance names the job and, through the spec, the preparation job it read: ids that
        # differ between this database and the reference's by construction. What the binary and the
        # seed say must still be the same bits.
        assert r.provenance.recorded and r.provenance.engine_version and r.provenance.seed, r.provenance
        r.provenance.job_id = 0
        r.provenance.spec_hash = r.provenance.canonical_spec = ""
        out[job] = ((r.phi, r.gamma0_initial, r.theta), r.SerializeToString())
    return out


def loops(stub, job_ids):
    return {j: b"".join(s.SerializeToString() for s in stub.StreamLoop(
        pb.StreamLoopRequest(job_id=j, replay_only=True), timeout=60)) for j in job_ids}


def db_snapshot(db):
    con = sqlite3.connect(db, timeout=30)
    try:
        ic = con.execute("PRAGMA integrity_check").fetchone()[0]
        jobs = {r[0]: r[1] for r in con.execute("SELECT id, state FROM jobs")}
        ck = {r[0]: r[1] for r in con.execute("SELECT job_id, next_seq FROM checkpoints")}
        counts = {r[0]: (r[1], r[2]) for r in con.execute(
            "SELECT job_id, COUNT(*), MAX(seq) FROM loop_samples GROUP BY job_id")}
        return ic, jobs, ck, counts
    finally:
        con.close()


def all_results(stub, sweeps):
    out = {}
    for sid in sweeps:
        out.update(results(stub, sid))
    return out


def finished(stub, sweep_id):
    return stub.GetJob(pb.GetJobRequest(job_id=sweep_id), timeout=10).state >= pb.JOB_STATE_SUCCEEDED


t_start = time.time()
with tempfile.TemporaryDirectory() as tmp:
    log = open(os.path.join(tmp, "d.log"), "w")
    db = os.path.join(tmp, "crash.db")
    d, stub = start(db, log)
    sweep = stub.SubmitJob(SWEEP, timeout=30).job
    acked = {sweep.id, *sweep.children}
    sweeps = [sweep.id]
    done_results = {}
    kills = resumed_checks = 0
    extra_seed = 1000
    while kills < a.kills:
        time.sleep(rng.uniform(0.05, a.max_interval))
        # Acknowledged right before the kill: a small extra job, must survive it.
        extra_seed += 1
        j = stub.SubmitJob(pb.SubmitJobRequest(spec=pb.JobSpec(preparation=pb.PreparationSpec(
            n=16, seed=extra_seed, dphi=5e-3, phi_targets=[0.8])), priority=-5), timeout=30).job
        acked.add(j.id)
        done_results.update(all_results(stub, sweeps))
        d.kill()
        kills += 1
        ic, jobs, ck, counts = db_snapshot(db)
        check(ic == "ok", f"kill {kills}: integrity_check ok")
        missing = acked - set(jobs)
        check(not missing, f"kill {kills}: all {len(acked)} acknowledged jobs present {missing or ''}")
        running = [j for j, s in jobs.items() if s == pb.JOB_STATE_RUNNING and ck.get(j, 0) > 0]
        d, stub = start(db, log)
        now = all_results(stub, sweeps)
        changed = [j for j, v in done_results.items() if now.get(j) != v]
        check(not changed, f"kill {kills}: {len(done_results)} finished results unchanged")
        # Resumed, not restarted: the samples before the checkpoint stay; the job is attempted again.
        for j in running:
            c = ck[j]
            con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=30)
            kept = con.execute("SELECT COUNT(*) FROM loop_samples WHERE job_id = ? AND seq < ?", (j, c)).fetchone()[0]
            con.close()
            check(kept == c, f"kill {kills}: job {j} was RUNNING with a checkpoint at seq {c}: its {c} samples before it are kept")
            resumed_checks += 1
        if finished(stub, sweep.id) and kills < a.kills:
            # The sweep ended before enough kills: rerun it (force_rerun: new jobs) and go on killing.
            done_results.update(now)
            sweep2 = stub.SubmitJob(pb.SubmitJobRequest(spec=SWEEP.spec, force_rerun=True), timeout=30).job
            acked |= {sweep2.id, *sweep2.children}
            print(f"  (sweep {sweep.id} finished after {kills} kills; continuing on a rerun, sweep {sweep2.id})")
            sweep = sweep2
            sweeps.append(sweep.id)
    end = time.time() + 600
    while not finished(stub, sweep.id):
        if time.time() > end:
            raise SystemExit("FAILED: the sweep did not finish")
        time.sleep(0.2)
    s = stub.GetJob(pb.GetJobRequest(job_id=sweep.id), timeout=10)
    check(s.state == pb.JOB_STATE_SUCCEEDED, f"sweep {sweep.id} SUCCEEDED after {kills} kills")
    got_all = {sid: results(stub, sid) for sid in sweeps}  # every rerun computed the same sweep
    got_all_loops = {sid: loops(stub, list(got_all[sid])) for sid in sweeps}
    attempts = {j: stub.GetJob(pb.GetJobRequest(job_id=j), timeout=10).attempts
                for sid in sweeps for j in stub.GetJob(pb.GetJobRequest(job_id=sid), timeout=10).children}
    ic, *_ = db_snapshot(db)
    d.stop(30)
    check(ic == "ok", "final integrity_check ok")
    t_killed = time.time() - t_start

    t0 = time.time()
    d, stub = start(os.path.join(tmp, "reference.db"), log)
    ref = stub.SubmitJob(SWEEP, timeout=30).job
    while not finished(stub, ref.id):
        time.sleep(0.2)
    want = results(stub, ref.id)
    want_loops = loops(stub, list(want))
    d.stop(30)
    by_point = lambda res, lp: {v[0]: (v[1], lp[j]) for j, v in res.items()}  # noqa: E731
    w = by_point(want, want_loops)
    for sid in sweeps:
        g = by_point(got_all[sid], got_all_loops[sid])
        check(len(g) == 4 and g == w,
              f"sweep {sid} (killed): its {len(g)} results and {sum(len(x[1]) for x in g.values())} bytes of loop "
              f"samples equal an uninterrupted run's bit for bit")
    print(f"summary: kills={kills} sweeps={len(sweeps)} resumed_from_checkpoint={resumed_checks} "
          f"max_attempts={max(attempts.values())} jobs_with_attempts>1={sum(v > 1 for v in attempts.values())}/{len(attempts)} "
          f"wall_killed={t_killed:.1f}s wall_reference={time.time() - t0:.1f}s N={a.n} cycles={a.cycles}")
print("PASSED")
