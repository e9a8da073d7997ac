#!/usr/bin/python3
"""Configured limits of a real shearjamd: N, samples per cycle, queue length, message size and
concurrent streams. A request beyond one is refused with INVALID_ARGUMENT or RESOURCE_EXHAUSTED and a
message naming the limit, and stores nothing.

usage: test_limits.py <shearjamd> <generated python dir>
"""
import os, sqlite3, sys, tempfile, threading, time

shearjamd, pydir = sys.argv[1:3]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from rel_common import Daemon, check, free_port, job_count, setup  # noqa: E402

setup(pydir)
import grpc  # noqa: E402
from shearjam.v1 import shearjam_pb2 as pb, shearjam_pb2_grpc as rpc  # noqa: E402


def refused(fn):
    try:
        fn()
    except grpc.RpcError as e:
        return e.code(), e.details()
    return grpc.StatusCode.OK, ""


def count(db, table):
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=10)
    try:
        return con.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0]
    finally:
        con.close()


with tempfile.TemporaryDirectory() as tmp:
    db = os.path.join(tmp, "l.db")
    d = Daemon(shearjamd, db, free_port(), ["--max-n", "100", "--max-queue", "2", "--max-samples-per-cycle", "64",
                                           "--max-message-bytes", "65536", "--max-streams", "2"],
               open(os.path.join(tmp, "d.log"), "w"))
    stub = rpc.ShearJamStub(grpc.insecure_channel(f"127.0.0.1:{d.port}"))
    d.ready(lambda: stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=1))

    c, msg = refused(lambda: stub.SubmitJob(pb.SubmitJobRequest(spec=pb.JobSpec(preparation=pb.PreparationSpec(
        n=101, phi_targets=[0.8]))), timeout=10))
    check(c == grpc.StatusCode.INVALID_ARGUMENT and "--max-n" in msg and "101" in msg and job_count(db) == 0,
          f"N = 101 > --max-n 100: {c.name}: {msg}; nothing stored")

    prep = stub.SubmitJob(pb.SubmitJobRequest(spec=pb.JobSpec(preparation=pb.PreparationSpec(
        n=64, dphi=5e-3, phi_targets=[0.8]))), timeout=10).job
    end = time.time() + 60
    while stub.GetJob(pb.GetJobRequest(job_id=prep.id)).state < pb.JOB_STATE_SUCCEEDED and time.time() < end:
        time.sleep(0.05)

    def osc(spc, cycles=5000):
        return pb.SubmitJobRequest(spec=pb.JobSpec(oscillation=pb.OscillationSpec(
            preparation=pb.FromPreparation(job_id=prep.id, phi=0.8), gamma0_initial=0.1, gamma0_probe=1e-3,
            omega=0.05, theta=0.2, cycles_initial=cycles, cycles_probe=1, samples_per_cycle=spc)), force_rerun=True)

    c, msg = refused(lambda: stub.SubmitJob(osc(65), timeout=10))
    check(c == grpc.StatusCode.INVALID_ARGUMENT and "--max-samples-per-cycle" in msg and job_count(db) == 1,
          f"samples_per_cycle = 65 > 64: {c.name}: {msg}; nothing stored")

    # Two long oscillations fill --max-queue 2 (one running, one queued); a third is refused.
    o1 = stub.SubmitJob(osc(16), timeout=10).job
    o2 = stub.SubmitJob(osc(16), timeout=10).job
    c, msg = refused(lambda: stub.SubmitJob(osc(16), timeout=10))
    check(c == grpc.StatusCode.RESOURCE_EXHAUSTED and "--max-queue" in msg and job_count(db) == 3,
          f"third active job with --max-queue 2: {c.name}: {msg}; nothing stored")

    # Message size: an ImportState larger than --max-message-bytes is refused by gRPC before any handler.
    big = "# LAMMPS data\n" + "x" * 100_000
    c, msg = refused(lambda: stub.ImportState(pb.ImportStateRequest(lammps_data=big), timeout=10))
    check(c == grpc.StatusCode.RESOURCE_EXHAUSTED and "65536" in msg and count(db, "states") == 1,
          f"100 kB ImportState > --max-message-bytes 65536: {c.name}: {msg}; nothing stored")

    # Streams: two WatchJob calls hold both --max-streams slots; a third is refused; closing one frees it.
    held = [stub.WatchJob(pb.WatchJobRequest(job_id=o1.id)) for _ in range(2)]
    for h in held:
        next(h)  # the snapshot: the handler is running and holds its slot
    c, msg = refused(lambda: next(stub.StreamLoop(pb.StreamLoopRequest(job_id=o1.id), timeout=10)))
    check(c == grpc.StatusCode.RESOURCE_EXHAUSTED and "--max-streams" in msg,
          f"third stream with --max-streams 2: {c.name}: {msg}")
    held[0].cancel()
    ok = False
    end = time.time() + 120  # the handler notices the cancellation within ~200 ms on an idle machine
    while not ok and time.time() < end:
        s = stub.StreamLoop(pb.StreamLoopRequest(job_id=o1.id), timeout=10)
        c, _ = refused(lambda: next(s))
        s.cancel()
        ok = c == grpc.StatusCode.OK
    check(ok, "after one stream closes, a new one is accepted")
    held[1].cancel()
    for j in (o1, o2):
        stub.CancelJob(pb.CancelJobRequest(job_id=j.id), timeout=10)
    check(stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=5).max_n == 100, "daemon still serving")
    check(d.stop() == 0, "stops on SIGTERM")
print("PASSED")
