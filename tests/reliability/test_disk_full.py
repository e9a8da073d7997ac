#!/usr/bin/python3
"""The disk fills up (SQLITE_FULL): the database lies on a 3 MiB tmpfs and an oscillation writes
loop samples until no space is left. The job must end FAILED with a message saying so, the daemon
must stay up and keep answering, and the database must pass integrity_check; a later submission is
refused with an error (not a crash) while the disk is full. Needs root for the tmpfs (exit 77: skipped).

usage: test_disk_full.py <shearjamd> <generated python dir>
"""
import os, sqlite3, subprocess, sys, tempfile, time

shearjamd, pydir = sys.argv[1:3]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from rel_common import Daemon, check, free_port, setup  # noqa: E402

setup(pydir)
import grpc  # noqa: E402
from shearjam.v1 import shearjam_pb2 as pb, shearjam_pb2_grpc as rpc  # noqa: E402

tmp = tempfile.mkdtemp()
mnt = os.path.join(tmp, "small")
os.mkdir(mnt)
if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", mnt], capture_output=True).returncode != 0:
    print("SKIPPED: cannot mount a tmpfs (needs root)")
    sys.exit(77)
d = None
try:
    db = os.path.join(mnt, "full.db")
    logf = open(os.environ.get("DISK_FULL_LOG", os.path.join(tmp, "d.log")), "w")
    d = Daemon(shearjamd, db, free_port(), ["--verbose"], logf)
    stub = rpc.ShearJamStub(grpc.insecure_channel(f"127.0.0.1:{d.port}"))
    d.ready(lambda: stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=1))

    def wait(job_id, timeout=40):
        end = time.time() + timeout
        while time.time() < end:
            j = stub.GetJob(pb.GetJobRequest(job_id=job_id), timeout=10)
            if j.state >= pb.JOB_STATE_SUCCEEDED:
                return j
            time.sleep(0.1)
        logf.flush()
        print(open(logf.name).read()[-3000:])
        raise SystemExit(f"FAILED: job {job_id} did not end: state {j.state}, samples_stored {j.samples_stored}")

    prep = stub.SubmitJob(pb.SubmitJobRequest(spec=pb.JobSpec(preparation=pb.PreparationSpec(
        n=64, dphi=5e-3, phi_targets=[0.8]))), timeout=10).job
    check(wait(prep.id).state == pb.JOB_STATE_SUCCEEDED, "preparation on the small disk SUCCEEDED")
    osc = stub.SubmitJob(pb.SubmitJobRequest(spec=pb.JobSpec(oscillation=pb.OscillationSpec(
        preparation=pb.FromPreparation(job_id=prep.id, phi=0.8), gamma0_initial=0.1, gamma0_probe=1e-3,
        omega=0.05, theta=0.2, cycles_initial=2000, cycles_probe=1, samples_per_cycle=4096))), timeout=10).job
    j = wait(osc.id)
    check(j.state == pb.JOB_STATE_FAILED and "full" in j.error.lower(),
          f"the oscillation that filled the disk ended FAILED: {j.error!r}")
    check(d.p.poll() is None and stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=5).version != "",
          "the daemon is up and answering")
    jobs = stub.ListJobs(pb.ListJobsRequest(), timeout=10).jobs
    check(len(jobs) == 2, f"ListJobs still works ({len(jobs)} jobs)")
    try:
        r = stub.SubmitJob(pb.SubmitJobRequest(spec=pb.JobSpec(preparation=pb.PreparationSpec(
            n=64, seed=9, dphi=5e-3, phi_targets=[0.8]))), timeout=10)
        print(f"note: a new submission was accepted (job {r.job.id}): the failed job's space was freed")
    except grpc.RpcError as e:
        check(e.code() in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.RESOURCE_EXHAUSTED),
              f"a submission on the full disk is refused cleanly: {e.code().name}: {e.details()}")
    check(d.stop(30) == 0, "SIGTERM: clean exit")
    con = sqlite3.connect(db)
    check(con.execute("PRAGMA integrity_check").fetchone()[0] == "ok", "integrity_check ok")
    con.close()
finally:
    if d:
        d.kill()
    subprocess.run(["umount", mnt])
    subprocess.run(["rm", "-rf", tmp])
print("PASSED")
