#!/usr/bin/python3
"""The disk fills up (SQLITE_FULL): the database lies on a 3 MiB tmpfs and an oscillation writes
loop samples until no space is left. A job always ends: it is FAILED with the disk's message, seen
at once through GetJob and WatchJob; the health service reports shearjam.v1.ShearJam NOT_SERVING
and GetServerInfo names the full disk; a new submission gets RESOURCE_EXHAUSTED naming the
database; the daemon keeps answering. Then the tmpfs is grown (space returns): health goes back to
SERVING, a new job runs, and after a clean stop the database holds the FAILED record, everything
acknowledged and passes integrity_check.

It runs twice: with the default reserve (the store frees <db>.reserve at the first SQLITE_FULL, so
the FAILED record is written at once), and with --disk-reserve-kib 0 (the record may not fit: it is
then kept in memory and written when space returns). Needs root for the tmpfs (exit 77: skipped).
No sleeps: every wait is a stream (WatchJob, grpc.health.v1.Health/Watch) with a deadline.

usage: test_disk_full.py <shearjamd> <generated python dir>
"""
import os, sqlite3, subprocess, sys, tempfile

shearjamd, pydir = sys.argv[1:3]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from rel_common import Daemon, check, free_port, setup  # noqa: E402

setup(pydir)
import grpc  # noqa: E402
from shearjam.v1 import shearjam_pb2 as pb, shearjam_pb2_grpc as rpc  # noqa: E402

SERVICE = b"shearjam.v1.ShearJam"
SERVING, NOT_SERVING = b"\x08\x01", b"\x08\x02"  # grpc.health.v1 HealthCheckResponse {1: status}


def health_request():
    return b"\x0a" + bytes([len(SERVICE)]) + SERVICE


def wait_health(ch, want, timeout=30):
    """Health/Watch until the service reports `want` (the first message is the current status)."""
    watch = ch.unary_stream("/grpc.health.v1.Health/Watch", request_serializer=None, response_deserializer=None)
    stream = watch(health_request(), timeout=timeout)
    try:
        for status in stream:
            if status == want:
                return True
    except grpc.RpcError as e:
        if e.code() != grpc.StatusCode.DEADLINE_EXCEEDED:
            raise
    finally:
        stream.cancel()
    return False


def wait_end(stub, job_id, timeout=60):
    """The job's terminal state through WatchJob (the stream ends when the job does)."""
    last = None
    try:
        for ev in stub.WatchJob(pb.WatchJobRequest(job_id=job_id), timeout=timeout):
            last = ev.job
    except grpc.RpcError as e:
        if e.code() != grpc.StatusCode.DEADLINE_EXCEEDED:
            raise
    return last


def scenario(reserve_kib):
    tmp = tempfile.mkdtemp()
    mnt = os.path.join(tmp, "small")
    os.mkdir(mnt)
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", mnt], capture_output=True).returncode != 0:
        print("SKIPPED: cannot mount a tmpfs (needs root)")
        sys.exit(77)
    d = None
    tag = f"[reserve {reserve_kib} KiB]"
    try:
        db = os.path.join(mnt, "full.db")
        logf = open(os.path.join(tmp, "d.log"), "w")
        extra = ["--verbose"] + ([] if reserve_kib is None else ["--disk-reserve-kib", str(reserve_kib)])
        d = Daemon(shearjamd, db, free_port(), extra, logf)
        ch = grpc.insecure_channel(f"127.0.0.1:{d.port}")
        stub = rpc.ShearJamStub(ch)
        d.ready(lambda: stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=1))

        def fail(what):
            logf.flush()
            print(open(logf.name).read()[-4000:])
            raise SystemExit(f"FAILED: {tag} {what}")

        prep = stub.SubmitJob(pb.SubmitJobRequest(spec=pb.JobSpec(preparation=pb.PreparationSpec(
            n=64, dphi=5e-3, phi_targets=[0.8]))), timeout=10).job
        j = wait_end(stub, prep.id)
        if not j or j.state != pb.JOB_STATE_SUCCEEDED:
            fail(f"preparation did not succeed: {j}")
        check(True, f"{tag} preparation on the small disk SUCCEEDED")
        check(stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=5).disk_full == "", f"{tag} no disk_full yet")
        osc = stub.SubmitJob(pb.SubmitJobRequest(spec=pb.JobSpec(oscillation=pb.OscillationSpec(
            preparation=pb.FromPreparation(job_id=prep.id, phi=0.8), gamma0_initial=0.1, gamma0_probe=1e-3,
            omega=0.05, theta=0.2, cycles_initial=2000, cycles_probe=1, samples_per_cycle=4096))), timeout=10).job
        j = wait_end(stub, osc.id)
        if not j or j.state != pb.JOB_STATE_FAILED:
            fail(f"the oscillation that filled the disk did not end FAILED: {j.state if j else None}")
        check("full" in j.error.lower(), f"{tag} the oscillation that filled the disk ended FAILED: {j.error[:160]!r}")
        g = stub.GetJob(pb.GetJobRequest(job_id=osc.id), timeout=5)
        check(g.state == pb.JOB_STATE_FAILED and g.error == j.error, f"{tag} GetJob shows the same FAILED at once")
        check(d.p.poll() is None, f"{tag} the daemon is up")
        info = stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=5)
        check(db in info.disk_full and "full" in info.disk_full, f"{tag} GetServerInfo.disk_full: {info.disk_full[:120]!r}")
        health = ch.unary_unary("/grpc.health.v1.Health/Check", request_serializer=None, response_deserializer=None)
        check(health(health_request(), timeout=5) == NOT_SERVING, f"{tag} health: shearjam.v1.ShearJam NOT_SERVING")
        jobs = stub.ListJobs(pb.ListJobsRequest(), timeout=10).jobs
        check([x.state for x in jobs] == [pb.JOB_STATE_SUCCEEDED, pb.JOB_STATE_FAILED],
              f"{tag} ListJobs answers: the preparation SUCCEEDED, the oscillation FAILED")
        new_prep = pb.SubmitJobRequest(spec=pb.JobSpec(preparation=pb.PreparationSpec(n=64, seed=9, dphi=5e-3, phi_targets=[0.8])))
        try:
            stub.SubmitJob(new_prep, timeout=10)
            fail("a submission on the full disk was accepted")
        except grpc.RpcError as e:
            check(e.code() == grpc.StatusCode.RESOURCE_EXHAUSTED and db in e.details() and "full" in e.details(),
                  f"{tag} a submission on the full disk: RESOURCE_EXHAUSTED naming the disk: {e.details()[:120]!r}")

        # Space returns.
        r = subprocess.run(["mount", "-o", "remount,size=32m", mnt], capture_output=True, text=True)
        check(r.returncode == 0, f"{tag} tmpfs grown to 32 MiB {r.stderr.strip()}")
        if not wait_health(ch, SERVING):
            fail("health did not return to SERVING after space returned")
        check(True, f"{tag} health SERVING again once space returned")
        check(stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=5).disk_full == "", f"{tag} disk_full cleared")
        again = stub.SubmitJob(new_prep, timeout=10).job
        j2 = wait_end(stub, again.id)
        check(j2 is not None and j2.state == pb.JOB_STATE_SUCCEEDED, f"{tag} a new job runs and SUCCEEDS after space returned")
        check(d.stop(30) == 0, f"{tag} SIGTERM: clean exit")
        con = sqlite3.connect(db)
        check(con.execute("PRAGMA integrity_check").fetchone()[0] == "ok", f"{tag} integrity_check ok")
        rows = dict(con.execute("SELECT id, state FROM jobs").fetchall())
        check(rows.get(osc.id) == pb.JOB_STATE_FAILED, f"{tag} the FAILED record is in the database (state {rows.get(osc.id)})")
        check(rows.get(prep.id) == pb.JOB_STATE_SUCCEEDED and rows.get(again.id) == pb.JOB_STATE_SUCCEEDED and len(rows) == 3,
              f"{tag} every acknowledged job is in the database ({len(rows)} jobs)")
        check(con.execute("SELECT count(*) FROM states WHERE job_id = ?", (prep.id,)).fetchone()[0] == 1,
              f"{tag} the prepared state is still there")
        con.close()
        logf.flush()
        log = open(logf.name).read()
        print(f"note: {tag} the FAILED record was {'kept in memory, then written' if 'kept in memory' in log else 'written at once'}")
    finally:
        if d:
            d.kill()
        subprocess.run(["umount", mnt])
        subprocess.run(["rm", "-rf", tmp])


scenario(None)
scenario(0)
print("PASSED")
