#!/usr/bin/python3
"""Raw garbage on the gRPC port does not take shearjamd down: random bytes, half-open connections
(idle, or a partial HTTP/2 preface) held open while real calls go on, an HTTP/1.1 request, the HTTP/2
preface followed by random frames, and random bytes as the protobuf payload of every RPC.

usage: test_garbage.py <shearjamd> <generated python dir>
"""
import os, random, socket, sys, tempfile, time

shearjamd, pydir = sys.argv[1:3]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from rel_common import Daemon, check, free_port, setup  # noqa: E402

setup(pydir)
import grpc  # noqa: E402
from shearjam.v1 import shearjam_pb2 as pb, shearjam_pb2_grpc as rpc  # noqa: E402

rng = random.Random(7)
PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"


def send(port, data, read=True):
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        try:
            s.sendall(data)
            if read:
                s.settimeout(1)
                return s.recv(4096)
        except OSError:
            pass  # the daemon may drop us: that is fine
    return b""


with tempfile.TemporaryDirectory() as tmp:
    db = os.path.join(tmp, "g.db")
    d = Daemon(shearjamd, db, free_port(), [], open(os.path.join(tmp, "d.log"), "w"))
    ch = grpc.insecure_channel(f"127.0.0.1:{d.port}")
    stub = rpc.ShearJamStub(ch)
    d.ready(lambda: stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=1))
    rss0 = d.rss_kib()
    alive = lambda: stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=5).version != ""  # noqa: E731

    half_open = []
    for k in range(64):
        s = socket.create_connection(("127.0.0.1", d.port), timeout=5)
        if k % 2:
            s.sendall(PREFACE[: rng.randrange(1, len(PREFACE))])
        half_open.append(s)
    check(alive(), "64 half-open connections (idle or a partial HTTP/2 preface) held: calls still served")

    for k in range(200):
        send(d.port, os.urandom(rng.choice([1, 17, 512, 4096, 65536])), read=k % 10 == 0)
    check(alive(), "200 connections of random bytes: still serving")

    reply = send(d.port, b"GET / HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n")
    check(alive(), f"an HTTP/1.1 request (reply {reply[:40]!r}): still serving")

    for k in range(100):
        frames = b"".join(os.urandom(9) + os.urandom(rng.randrange(0, 64)) for _ in range(rng.randrange(1, 20)))
        send(d.port, PREFACE + frames, read=k % 10 == 0)
    check(alive(), "100 HTTP/2 prefaces followed by random frames: still serving")

    methods = [m.name for m in pb.DESCRIPTOR.services_by_name["ShearJam"].methods]
    errors = {}
    for name in methods:
        m = pb.DESCRIPTOR.services_by_name["ShearJam"].methods_by_name[name]
        call = (ch.unary_stream if m.server_streaming else ch.unary_unary)(
            f"/shearjam.v1.ShearJam/{name}", request_serializer=None, response_deserializer=None)
        for _ in range(20):
            try:
                r = call(os.urandom(rng.randrange(0, 200)), timeout=5)
                if m.server_streaming:
                    for _ in r:
                        break
                    r.cancel()
            except grpc.RpcError as e:
                errors[e.code().name] = errors.get(e.code().name, 0) + 1
    check(alive(),
          f"random protobuf payloads to all {len(methods)} RPCs: still serving; refusals {errors}")

    for s in half_open:
        s.close()
    time.sleep(0.5)
    check(alive() and d.p.poll() is None, "half-open connections closed: daemon up")
    rss1 = d.rss_kib()
    check(rss1 < rss0 + 64 * 1024, f"RSS {rss0} -> {rss1} KiB (bounded)")
    check(d.stop() == 0, "stops cleanly on SIGTERM")
print("PASSED")
