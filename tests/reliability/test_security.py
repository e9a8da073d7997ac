#!/usr/bin/python3
"""Authentication and TLS of a real shearjamd: a public bind without authentication is refused at
start-up; with --token-file every shearjam.v1 call without the token, or with a wrong one, ends with
UNAUTHENTICATED and stores nothing; the health service stays open; TLS and mutual TLS work end to end
with certificates made now by openssl, through the raw stub, the Python client and the CLI.

usage: test_security.py <shearjamd> <shearjam CLI> <generated python dir> <client/python> <make_certs.sh>
"""
import os, subprocess, sys, tempfile

shearjamd, cli, pydir, client_dir, make_certs = sys.argv[1:6]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from rel_common import Daemon, check, free_port, job_count, setup  # noqa: E402

setup(pydir, client_dir)
import grpc  # noqa: E402
from shearjam.v1 import shearjam_pb2 as pb, shearjam_pb2_grpc as rpc  # noqa: E402
import shearjam  # noqa: E402

TOKEN = "s3cret-test-token-0123456789"
PREP = pb.SubmitJobRequest(spec=pb.JobSpec(preparation=pb.PreparationSpec(n=16, dphi=5e-3, phi_targets=[0.8])))


def code_of(fn):
    try:
        fn()
        return grpc.StatusCode.OK, ""
    except grpc.RpcError as e:
        return e.code(), e.details()


def bearer(t):
    return (("authorization", f"Bearer {t}"),)


with tempfile.TemporaryDirectory() as tmp:
    log = open(os.path.join(tmp, "d.log"), "w+")
    token_file = os.path.join(tmp, "token")
    with open(token_file, "w") as f:
        f.write(TOKEN + "\n")
    os.chmod(token_file, 0o600)

    # 1. A public bind without authentication is refused before the database is touched.
    db0 = os.path.join(tmp, "refused.db")
    for host in ("0.0.0.0", "[::]"):
        r = subprocess.run([shearjamd, "--listen", f"{host}:{free_port()}", "--db", db0], capture_output=True,
                           text=True, timeout=20)
        out = r.stdout + r.stderr
        check(r.returncode != 0 and "refusing to listen" in out and "--token-file" in out and "--insecure" in out,
              f"--listen {host}: without a token or --insecure refused at start-up: {out.strip().splitlines()[-1]}")
    check(not os.path.exists(db0), "the refused daemon created no database")
    d = Daemon(shearjamd, os.path.join(tmp, "insecure.db"), free_port(), ["--insecure"], log, "0.0.0.0")
    stub = rpc.ShearJamStub(grpc.insecure_channel(f"127.0.0.1:{d.port}"))
    d.ready(lambda: stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=1))
    check(stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=5).version != "", "0.0.0.0 with --insecure serves")
    check(d.stop() == 0, "and stops on SIGTERM")

    # 2. Plaintext with a token (on 0.0.0.0: a token is enough to bind publicly).
    db = os.path.join(tmp, "token.db")
    d = Daemon(shearjamd, db, free_port(), ["--token-file", token_file], log, "0.0.0.0")
    ch = grpc.insecure_channel(f"127.0.0.1:{d.port}")
    stub = rpc.ShearJamStub(ch)
    d.ready(lambda: stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=1))
    calls = {
        "GetServerInfo": lambda md: stub.GetServerInfo(pb.GetServerInfoRequest(), metadata=md, timeout=5),
        "SubmitJob": lambda md: stub.SubmitJob(PREP, metadata=md, timeout=5),
        "ListJobs": lambda md: stub.ListJobs(pb.ListJobsRequest(), metadata=md, timeout=5),
        "GetJob": lambda md: stub.GetJob(pb.GetJobRequest(job_id=1), metadata=md, timeout=5),
        "CancelJob": lambda md: stub.CancelJob(pb.CancelJobRequest(job_id=1), metadata=md, timeout=5),
        "SetPriority": lambda md: stub.SetPriority(pb.SetPriorityRequest(job_id=1, priority=5), metadata=md, timeout=5),
        "QueryResults": lambda md: stub.QueryResults(pb.QueryResultsRequest(), metadata=md, timeout=5),
        "ImportState": lambda md: stub.ImportState(pb.ImportStateRequest(lammps_data="x"), metadata=md, timeout=5),
        "WatchJob": lambda md: list(stub.WatchJob(pb.WatchJobRequest(job_id=1), metadata=md, timeout=5)),
        "StreamLoop": lambda md: list(stub.StreamLoop(pb.StreamLoopRequest(job_id=1), metadata=md, timeout=5)),
    }
    for what, md in (("no token", ()), ("a wrong token", bearer("s3cret-test-token-0123456780")),
                     ("a prefix of the token", bearer(TOKEN[:-1])), ("no 'Bearer '", (("authorization", TOKEN),))):
        codes = {name: code_of(lambda: call(md)) for name, call in calls.items()}
        bad = {n: c for n, (c, _) in codes.items() if c != grpc.StatusCode.UNAUTHENTICATED}
        check(not bad, f"{what}: all {len(calls)} RPCs UNAUTHENTICATED ({codes['SubmitJob'][1]!r}) {bad or ''}")
    check(job_count(db) == 0, "rejected SubmitJobs stored nothing (0 jobs in the database)")
    # grpc.health.v1.Health/Check by hand (no grpc_health package here): request {1: service},
    # response {1: status}, SERVING = 1.
    svc = b"shearjam.v1.ShearJam"
    health = ch.unary_unary("/grpc.health.v1.Health/Check", request_serializer=None, response_deserializer=None)
    check(health(b"\x0a" + bytes([len(svc)]) + svc, timeout=5) == b"\x08\x01", "grpc.health.v1 answers SERVING without a token")
    job = stub.SubmitJob(PREP, metadata=bearer(TOKEN), timeout=10).job
    check(job.id > 0 and job_count(db) == 1, "with the token SubmitJob works and stores the job")
    with shearjam.Client(f"127.0.0.1:{d.port}", token=TOKEN) as c:
        check(c.wait(job.id, timeout=60)["state"] == "SUCCEEDED", "Python client with token: job waited to SUCCEEDED")
    try:
        with shearjam.Client(f"127.0.0.1:{d.port}") as c:
            c.list_jobs()
        check(False, "Python client without token refused")
    except shearjam.errors.Unauthenticated as e:
        check(True, f"Python client without token: Unauthenticated ({e})")
    r = subprocess.run([cli, "--server", f"127.0.0.1:{d.port}", "--token", TOKEN, "list"], capture_output=True, text=True, timeout=30)
    check(r.returncode == 0 and str(job.id) in r.stdout, "CLI --token: list shows the job")
    r = subprocess.run([cli, "--server", f"127.0.0.1:{d.port}", "list"], capture_output=True, text=True, timeout=30)
    check(r.returncode != 0 and "bearer token" in (r.stdout + r.stderr),
          f"CLI without --token refused (exit {r.returncode}): {(r.stdout + r.stderr).strip()[:120]}")
    check(d.stop() == 0, "token daemon stops on SIGTERM")

    # 3. TLS (+ token), then mutual TLS.
    certs = os.path.join(tmp, "certs")
    subprocess.run(["bash", make_certs, certs], check=True)
    P = lambda n: os.path.join(certs, n)  # noqa: E731
    ca = open(P("ca.pem"), "rb").read()
    db = os.path.join(tmp, "tls.db")
    d = Daemon(shearjamd, db, free_port(),
               ["--token-file", token_file, "--tls-cert", P("server.pem"), "--tls-key", P("server.key")], log)
    tls = rpc.ShearJamStub(grpc.secure_channel(f"127.0.0.1:{d.port}", grpc.ssl_channel_credentials(ca)))
    d.ready(lambda: tls.GetServerInfo(pb.GetServerInfoRequest(), timeout=1))
    plain = rpc.ShearJamStub(grpc.insecure_channel(f"127.0.0.1:{d.port}"))
    c, _ = code_of(lambda: plain.GetServerInfo(pb.GetServerInfoRequest(), metadata=bearer(TOKEN), timeout=3))
    check(c == grpc.StatusCode.UNAVAILABLE, f"TLS daemon: a plaintext client cannot talk to it ({c})")
    c, _ = code_of(lambda: tls.SubmitJob(PREP, timeout=5))
    check(c == grpc.StatusCode.UNAUTHENTICATED and job_count(db) == 0, "TLS without token: UNAUTHENTICATED, nothing stored")
    j = tls.SubmitJob(PREP, metadata=bearer(TOKEN), timeout=10).job
    check(j.id > 0, "TLS + token: SubmitJob works")
    with shearjam.Client(f"127.0.0.1:{d.port}", token=TOKEN, tls_ca=P("ca.pem")) as cl:
        check(cl.wait(j.id, timeout=60)["state"] == "SUCCEEDED", "Python client over TLS: job SUCCEEDED")
    r = subprocess.run([cli, "--server", f"127.0.0.1:{d.port}", "--token", TOKEN, "--tls-ca", P("ca.pem"), "list"],
                       capture_output=True, text=True, timeout=30)
    check(r.returncode == 0 and str(j.id) in r.stdout, "CLI over TLS (--tls-ca, --token): list shows the job")
    check(d.stop() == 0, "TLS daemon stops")

    db = os.path.join(tmp, "mtls.db")
    d = Daemon(shearjamd, db, free_port(), ["--tls-cert", P("server.pem"), "--tls-key", P("server.key"),
                                           "--tls-client-ca", P("ca.pem")], log, "0.0.0.0")
    mtls = rpc.ShearJamStub(grpc.secure_channel(f"127.0.0.1:{d.port}", grpc.ssl_channel_credentials(
        ca, open(P("client.key"), "rb").read(), open(P("client.pem"), "rb").read())))
    d.ready(lambda: mtls.GetServerInfo(pb.GetServerInfoRequest(), timeout=1))
    nocert = rpc.ShearJamStub(grpc.secure_channel(f"127.0.0.1:{d.port}", grpc.ssl_channel_credentials(ca)))
    c, _ = code_of(lambda: nocert.SubmitJob(PREP, timeout=5))
    check(c == grpc.StatusCode.UNAVAILABLE and job_count(db) == 0,
          f"mTLS on 0.0.0.0 (no token needed): a client without a certificate is refused ({c}), nothing stored")
    j = mtls.SubmitJob(PREP, timeout=10).job
    check(j.id > 0, "mTLS with the client certificate: SubmitJob works")
    with shearjam.Client(f"127.0.0.1:{d.port}", tls_ca=P("ca.pem"), tls_cert=P("client.pem"), tls_key=P("client.key")) as cl:
        check(cl.wait(j.id, timeout=60)["state"] == "SUCCEEDED", "Python client over mTLS: job SUCCEEDED")
    r = subprocess.run([cli, "--server", f"127.0.0.1:{d.port}", "--tls-ca", P("ca.pem"), "--tls-cert", P("client.pem"),
                        "--tls-key", P("client.key"), "list"], capture_output=True, text=True, timeout=30)
    check(r.returncode == 0 and str(j.id) in r.stdout, "CLI over mTLS: list shows the job")
    check(d.stop() == 0, "mTLS daemon stops")
print("PASSED")
