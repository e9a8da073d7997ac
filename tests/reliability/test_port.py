#!/usr/bin/python3
"""One daemon per port, and only its own workers (issue 11.2, 11.8).

- A second shearjamd on a port a first one holds exits non-zero with "address in use" naming the
  port; the first keeps answering every call, and the second stores nothing. (gRPC sets
  SO_REUSEPORT by default: before the fix both served and split the connections.)
- --listen with a port outside 0..65535 (99999) or not a number is refused before any database is
  created (gRPC used to serve on a random port).
- A local daemon's Workers service refuses LeaseJob as `slurm/anything`, even on loopback with no
  token: PERMISSION_DENIED, and the job is never leased to it.

usage: test_port.py <shearjamd> <generated python dir>
"""
import os, subprocess, sys, tempfile

shearjamd, pydir = sys.argv[1:3]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from rel_common import Daemon, check, free_port, job_count, setup  # noqa: E402

setup(pydir)
import grpc  # noqa: E402
from shearjam.v1 import shearjam_pb2 as pb, shearjam_pb2_grpc as rpc  # noqa: E402
from shearjam.v1 import worker_pb2 as wpb, worker_pb2_grpc as wrpc  # noqa: E402

tmp = tempfile.mkdtemp()
a = None
try:
    port = free_port()
    a = Daemon(shearjamd, os.path.join(tmp, "a.db"), port)
    ch = grpc.insecure_channel(f"127.0.0.1:{port}")
    stub = rpc.ShearJamStub(ch)
    a.ready(lambda: stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=1))

    b_db = os.path.join(tmp, "b.db")
    r = subprocess.run([shearjamd, "--listen", f"127.0.0.1:{port}", "--db", b_db, "--workers", "1"],
                       capture_output=True, text=True, timeout=30)
    said = [line for line in (r.stdout + r.stderr).splitlines() if "cannot start" in line]
    check(r.returncode != 0 and said and "address in use" in said[0] and str(port) in said[0],
          f"a second shearjamd on port {port} exits {r.returncode}: {said[0] if said else ''!r}")
    for k in range(10):
        stub.SubmitJob(pb.SubmitJobRequest(spec=pb.JobSpec(preparation=pb.PreparationSpec(
            n=16, seed=k + 1, dphi=5e-3, phi_targets=[0.8]))), timeout=10)
    check(len(stub.ListJobs(pb.ListJobsRequest(), timeout=10).jobs) == 10 and job_count(os.path.join(tmp, "a.db")) == 10,
          "the first daemon answered all 10 submissions and holds all 10 jobs")
    check(not os.path.exists(b_db) or job_count(b_db) == 0, "the second daemon's database holds nothing")

    for bad in ("127.0.0.1:99999", "127.0.0.1:65536", "127.0.0.1:http", "127.0.0.1"):
        db = os.path.join(tmp, "bad.db")
        r = subprocess.run([shearjamd, "--listen", bad, "--db", db], capture_output=True, text=True, timeout=30)
        out = (r.stdout + r.stderr).strip()
        check(r.returncode != 0 and bad in out and "0..65535" in out and not os.path.exists(db),
              f"--listen {bad} refused (exit {r.returncode}), no database created: {out.splitlines()[-1] if out else ''!r}")

    workers = wrpc.WorkersStub(ch)
    try:
        reply = workers.LeaseJob(wpb.WorkerLeaseRequest(owner="slurm/anything", wait_ms=0), timeout=10)
        check(False, f"LeaseJob on a local daemon was accepted: {reply}")
    except grpc.RpcError as e:
        check(e.code() == grpc.StatusCode.PERMISSION_DENIED and "--executor local" in e.details(),
              f"Workers/LeaseJob as slurm/anything on a local loopback daemon: {e.code().name}: {e.details()!r}")
    owners = {j.lease.owner for j in stub.ListJobs(pb.ListJobsRequest(), timeout=10).jobs}
    check(not any(o.startswith("slurm/") for o in owners), f"no job was ever leased to a foreign worker ({owners})")
    check(a.stop(30) == 0, "the first daemon stops cleanly")
finally:
    if a:
        a.kill()
    subprocess.run(["rm", "-rf", tmp])
print("PASSED")
