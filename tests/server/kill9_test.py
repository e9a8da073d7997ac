#!/usr/bin/python3
"""kill -9 of a real shearjamd process: acknowledged submissions survive, a job that was RUNNING
resumes from its last checkpoint on restart and ends with results identical (bit for bit) to an
uninterrupted run, and the database passes PRAGMA integrity_check.

usage: kill9_test.py <shearjamd> <dir with the generated shearjam/v1 Python package>
"""
import os, signal, socket, sqlite3, subprocess, sys, tempfile, time

shearjamd, pydir = sys.argv[1], sys.argv[2]
sys.path.insert(0, pydir)
import grpc  # noqa: E402
from shearjam.v1 import shearjam_pb2 as pb, shearjam_pb2_grpc as rpc  # noqa: E402


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(db, port, log):
    p = subprocess.Popen([shearjamd, "--listen", f"127.0.0.1:{port}", "--db", db, "--workers", "1",
                          "--log-level", "warn"], stdout=log, stderr=subprocess.STDOUT)
    stub = rpc.ShearJamStub(grpc.insecure_channel(f"127.0.0.1:{port}"))
    for _ in range(200):
        try:
            stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=1)
            return p, stub
        except grpc.RpcError:
            time.sleep(0.05)
    raise SystemExit("shearjamd did not start")


def wait(stub, job_id, pred, timeout=90):
    end = time.time() + timeout
    while time.time() < end:
        j = stub.GetJob(pb.GetJobRequest(job_id=job_id), timeout=5)
        if pred(j):
            return j
        time.sleep(0.02)
    raise SystemExit(f"timeout on job {job_id}: {j}")


def done(j):
    return j.state >= pb.JOB_STATE_SUCCEEDED


def result(stub, job_id):
    rows = stub.QueryResults(pb.QueryResultsRequest(include_cycles=True, page_size=10000), timeout=10).rows
    return next(r for r in rows if r.job_id == job_id)


CYCLES_INITIAL = 200


def check(cond, what):
    if not cond:
        raise SystemExit("FAILED: " + what)
    print("ok:", what)


with tempfile.TemporaryDirectory() as tmp:
    db, port = os.path.join(tmp, "k.db"), free_port()
    log = open(os.path.join(tmp, "d.log"), "w")
    p, stub = start(db, port, log)
    prep = stub.SubmitJob(pb.SubmitJobRequest(spec=pb.JobSpec(preparation=pb.PreparationSpec(
        n=64, dphi=5e-3, phi_targets=[0.8])))).job
    wait(stub, prep.id, done)
    osc = pb.JobSpec(oscillation=pb.OscillationSpec(
        preparation=pb.FromPreparation(job_id=prep.id, phi=0.8), gamma0_initial=0.1, gamma0_probe=1e-3,
        omega=0.05, theta=0.2, cycles_initial=CYCLES_INITIAL, cycles_probe=20, samples_per_cycle=16))
    running = stub.SubmitJob(pb.SubmitJobRequest(spec=osc)).job
    # Killed after 6 of its cycles: the other 214 must outlast the five submissions below on a
    # loaded machine (with 40 cycles the job sometimes finished before the kill under ctest -j2
    # beside a busy core, and the test then found it SUCCEEDED instead of RUNNING).
    wait(stub, running.id, lambda j: j.samples_stored >= 16 * 6 or done(j))
    # Acknowledged just before the kill: must be there afterwards.
    acked = [stub.SubmitJob(pb.SubmitJobRequest(spec=pb.JobSpec(preparation=pb.PreparationSpec(
        n=64, seed=100 + k, dphi=5e-3, phi_targets=[0.8])), priority=-1)).job.id for k in range(5)]
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    state = stub_state = None
    con = sqlite3.connect(db)
    check(con.execute("PRAGMA integrity_check").fetchone()[0] == "ok", "integrity_check after kill -9")
    row = con.execute("SELECT state FROM jobs WHERE id = ?", (running.id,)).fetchone()
    check(row[0] == pb.JOB_STATE_RUNNING, "the killed job is RUNNING in the record")
    ck = con.execute("SELECT next_seq FROM checkpoints WHERE job_id = ?", (running.id,)).fetchone()
    check(ck is not None and ck[0] > 0, f"it has a checkpoint (next_seq = {ck and ck[0]})")
    check(all(con.execute("SELECT 1 FROM jobs WHERE id = ?", (i,)).fetchone() for i in acked),
          "every acknowledged submission survived")
    con.close()

    p, stub = start(db, port, log)
    resumed = wait(stub, running.id, done)
    check(resumed.state == pb.JOB_STATE_SUCCEEDED and resumed.attempts == 2, "resumed to SUCCEEDED on attempt 2")
    fresh = stub.SubmitJob(pb.SubmitJobRequest(spec=osc, force_rerun=True)).job
    fresh = wait(stub, fresh.id, done)
    a, b = result(stub, running.id), result(stub, fresh.id)
    # The job ids differ by construction, also inside the provenance; everything else (spec hash,
    # engine, git revision, seed, canonical spec, every modulus) must be the same bits.
    a.job_id = b.job_id = 0
    a.provenance.job_id = b.provenance.job_id = 0
    check(a.provenance.spec_hash and a.provenance.recorded, "the resumed result carries its provenance")
    check(a.SerializeToString() == b.SerializeToString(), "results equal an uninterrupted run bit for bit")
    la = [s.SerializeToString() for s in stub.StreamLoop(pb.StreamLoopRequest(job_id=running.id, replay_only=True))]
    lb = [s.SerializeToString() for s in stub.StreamLoop(pb.StreamLoopRequest(job_id=fresh.id, replay_only=True))]
    check(len(la) == (CYCLES_INITIAL + 20) * 16 and la == lb, f"loop samples equal ({len(la)})")
    for i in acked:
        stub.CancelJob(pb.CancelJobRequest(job_id=i))
    p.send_signal(signal.SIGTERM)
    t0 = time.time()
    # The exit status is the test; the time is printed (a speed, not a pass criterion: a loaded
    # machine stretches it, and ctest's timeout catches a hang).
    rc = p.wait(120)
    check(rc == 0, f"SIGTERM: exit 0 in {time.time() - t0:.2f} s")
print("PASSED")
