#!/usr/bin/python3
"""Load on one shearjamd running jobs: C client threads, each in a bounded loop of SubmitJob (small
preparations, deduplicated after the first), GetJob, ListJobs, QueryResults and a short StreamLoop
read, for T seconds (loopback only). Reports errors, p50/p99 latency per RPC and the daemon's RSS over
time. Then measures the steps/s of one oscillation with and without S stalled stream readers
(open StreamLoop calls that never read), and the RSS growth they cause.

usage: load.py <shearjamd> <generated python dir> [--clients 64] [--seconds 60] [--stalled 32]
  CI: --clients 8 --seconds 10 --stalled 8 --min-ratio 0 (ctest reliability.load: the ratio is printed, the job
  must only keep running; 2 shared cores are too noisy for a speed criterion)
"""
import os, statistics, sys, tempfile, threading, time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from rel_common import Daemon, check, free_port, parse_script_args, script_parser  # noqa: E402

ap = script_parser(__doc__)
ap.add_argument("--clients", type=int, default=64)
ap.add_argument("--seconds", type=float, default=60)
ap.add_argument("--stalled", type=int, default=32)
ap.add_argument("--min-ratio", type=float, default=0.7, help="steps/s with stalled readers / alone must exceed this")
a = parse_script_args(ap)
import grpc  # noqa: E402
from shearjam.v1 import shearjam_pb2 as pb, shearjam_pb2_grpc as rpc  # noqa: E402


def pct(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else float("nan")


def osc_spec(prep_id, cycles):
    return pb.JobSpec(oscillation=pb.OscillationSpec(
        preparation=pb.FromPreparation(job_id=prep_id, phi=0.8), gamma0_initial=0.1, gamma0_probe=1e-3,
        omega=0.05, theta=0.2, cycles_initial=cycles, cycles_probe=1, samples_per_cycle=256))


with tempfile.TemporaryDirectory() as tmp:
    d = Daemon(a.shearjamd, os.path.join(tmp, "load.db"), free_port(), ["--max-streams", str(4 * a.clients + a.stalled + 16)],
               open(os.path.join(tmp, "d.log"), "w"), workers=1)
    addr = f"127.0.0.1:{d.port}"
    stub = rpc.ShearJamStub(grpc.insecure_channel(addr))
    d.ready(lambda: stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=1))
    prep = stub.SubmitJob(pb.SubmitJobRequest(spec=pb.JobSpec(preparation=pb.PreparationSpec(
        n=128, dphi=5e-3, phi_targets=[0.8]))), timeout=10).job
    while stub.GetJob(pb.GetJobRequest(job_id=prep.id)).state < pb.JOB_STATE_SUCCEEDED:
        time.sleep(0.05)
    # A long job runs throughout, so that streams have live samples.
    live = stub.SubmitJob(pb.SubmitJobRequest(spec=osc_spec(prep.id, 10000), force_rerun=True), timeout=10).job

    lat = {}
    errors = []
    lock = threading.Lock()
    stop_at = time.time() + a.seconds

    def client(k):
        ch = grpc.insecure_channel(addr)
        s = rpc.ShearJamStub(ch)
        mine = {}
        req = pb.SubmitJobRequest(spec=pb.JobSpec(preparation=pb.PreparationSpec(
            n=16, seed=1 + k % 8, dphi=5e-3, phi_targets=[0.8])), priority=-1)
        calls = [
            ("SubmitJob", lambda: s.SubmitJob(req, timeout=30)),
            ("GetJob", lambda: s.GetJob(pb.GetJobRequest(job_id=live.id), timeout=30)),
            ("ListJobs", lambda: s.ListJobs(pb.ListJobsRequest(page_size=50), timeout=30)),
            ("QueryResults", lambda: s.QueryResults(pb.QueryResultsRequest(page_size=100), timeout=30)),
            ("StreamLoop", lambda: [m for _, m in zip(range(64), s.StreamLoop(
                pb.StreamLoopRequest(job_id=live.id, from_seq=0), timeout=30))]),
        ]
        i = 0
        while time.time() < stop_at:
            name, fn = calls[i % len(calls)]
            i += 1
            t0 = time.perf_counter()
            try:
                fn()
                mine.setdefault(name, []).append(time.perf_counter() - t0)
            except grpc.RpcError as e:
                with lock:
                    errors.append(f"{name}: {e.code().name}: {e.details()}")
        ch.close()
        with lock:
            for n, xs in mine.items():
                lat.setdefault(n, []).extend(xs)

    rss = [(0.0, d.rss_kib())]
    threads = [threading.Thread(target=client, args=(k,)) for k in range(a.clients)]
    t_start = time.time()
    for t in threads:
        t.start()
    while any(t.is_alive() for t in threads):
        time.sleep(min(1.0, a.seconds / 10))
        rss.append((time.time() - t_start, d.rss_kib()))
    for t in threads:
        t.join()
    total = sum(len(v) for v in lat.values())
    print(f"load: {a.clients} clients x {a.seconds:.0f} s: {total} calls, {len(errors)} errors")
    for n in sorted(lat):
        xs = lat[n]
        print(f"  {n:13s} calls {len(xs):6d}  p50 {1e3 * pct(xs, 0.5):8.2f} ms  p99 {1e3 * pct(xs, 0.99):8.2f} ms")
    print("  RSS (s, MiB): " + ", ".join(f"({t:.0f}, {r / 1024:.1f})" for t, r in rss))
    check(not errors, f"zero errors ({errors[:3]})")
    peak = max(r for _, r in rss)
    check(peak < 1024 * 1024, f"daemon RSS bounded: peak {peak / 1024:.1f} MiB")
    stub.CancelJob(pb.CancelJobRequest(job_id=live.id), timeout=10)

    # Stalled readers: steps/s of one job with and without S open streams that never read.
    def submit_long():
        return stub.SubmitJob(pb.SubmitJobRequest(spec=osc_spec(prep.id, 10000), force_rerun=True), timeout=10).job

    def steps_per_s(j, window=4.0):
        while stub.GetJob(pb.GetJobRequest(job_id=j.id)).state != pb.JOB_STATE_RUNNING:
            time.sleep(0.02)
        time.sleep(0.5)
        g0, t0 = stub.GetJob(pb.GetJobRequest(job_id=j.id)).progress.step, time.time()
        time.sleep(window)
        g1 = stub.GetJob(pb.GetJobRequest(job_id=j.id)).progress.step
        return (g1 - g0) / (time.time() - t0)

    j0 = submit_long()
    base = steps_per_s(j0)
    stub.CancelJob(pb.CancelJobRequest(job_id=j0.id), timeout=10)
    rss_before = d.rss_kib()
    j2 = submit_long()
    stalled = []
    for _ in range(a.stalled):
        # Each on its own connection with a 1 KiB flow-control window and no BDP probing (which would
        # grow the window while the client library buffers what the application never reads): the
        # daemon's writes block once the window is full, as for a reader that has stopped reading.
        ch = grpc.insecure_channel(addr, options=[("grpc.http2.lookahead_bytes", 1024), ("grpc.http2.bdp_probe", 0)])
        it = rpc.ShearJamStub(ch).StreamLoop(pb.StreamLoopRequest(job_id=j2.id))
        stalled.append((ch, it))
        try:
            next(it)  # the call starts; nothing is read after this
        except grpc.RpcError:
            pass
    loaded = steps_per_s(j2)
    rss_mid = d.rss_kib()
    time.sleep(2)
    rss_late = d.rss_kib()
    stub.CancelJob(pb.CancelJobRequest(job_id=j2.id), timeout=10)
    for ch, it in stalled:
        it.cancel()
        ch.close()
    print(f"stalled readers: steps/s alone {base:.0f}, with {a.stalled} stalled readers {loaded:.0f} "
          f"({100 * loaded / base:.0f} %); RSS {rss_before / 1024:.1f} -> {rss_mid / 1024:.1f} -> {rss_late / 1024:.1f} MiB")
    check(loaded > a.min_ratio * base, f"stalled readers do not slow the simulation (> {a.min_ratio:.0%} of the rate alone)")
    check(d.p.poll() is None and d.stop(30) == 0, "daemon up, stops cleanly")
print("PASSED")
