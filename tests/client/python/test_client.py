"""The Python client against a real shearjamd: submit, watch, stream a loop live, query, plot."""

import math
import os
import threading
import time

import numpy as np
import pytest

import shearjam
from shearjam import plot
from shearjam.client import to_dict

from conftest import OSC, SMALL
from test_plot import _assert_png


def test_server_info(client):
    info = client.server_info()
    assert info["version"] and info["engine_version"]
    assert info["max_n"] >= 128


def test_submit_preparation_and_watch(client):
    job = client.submit_preparation(64, [0.80, 0.82], seed=11, **SMALL)
    assert job["kind"] == "PREPARATION" and job["state"] in ("QUEUED", "RUNNING", "SUCCEEDED")
    events = list(client.watch(job["id"], timeout=60))
    assert events[0]["type"] == "SNAPSHOT"
    assert events[-1]["job"]["state"] == "SUCCEEDED"
    # Progress never goes back while the job runs.
    fractions = [e["job"]["progress"]["fraction"] for e in events if e["job"]["state"] == "RUNNING"]
    assert fractions == sorted(fractions)
    done = client.get_job(job["id"])
    # One prepared state per target, at that area fraction.
    assert sorted(round(p["phi"], 9) for p in done["prepared"]) == [0.80, 0.82]
    assert all(p["state_id"] > 0 and p["n"] == 64 for p in done["prepared"])


def test_stream_loop_live(client):
    """A stream opened before the run starts follows it live: every sample, in order, gap-free,
    the first one arriving before the job has finished."""
    prep = client.submit_preparation(128, [0.82], seed=5, **SMALL)
    gamma0, omega, nc_i, nc_f, per_cycle = 0.1, 0.05, 20, 2, 16
    osc = client.submit_oscillation(preparation=(prep["id"], 0.82), gamma0_initial=gamma0, omega=omega,
                                    cycles_initial=nc_i, cycles_probe=nc_f, samples_per_cycle=per_cycle)
    assert client.get_job(osc["id"])["state"] in ("QUEUED", "RUNNING")
    arrivals, samples = [], []
    for s in client.stream_loop(osc["id"], timeout=30):
        arrivals.append(time.time())
        samples.append(s)
    job = client.get_job(osc["id"])
    assert job["state"] == "SUCCEEDED"
    seqs = [s["seq"] for s in samples]
    assert seqs == list(range(len(samples)))
    assert len(samples) == job["samples_stored"] == (nc_i + nc_f) * per_cycle
    assert arrivals[0] < job["finished_unix_ms"] / 1000.0, "the first sample came only after the job ended"
    # The strain follows gamma(t) = gamma0 (1 - cos(omega t)) at theta = 0 (SPEC §3): within [0, 2 gamma0]
    # during the initial cycles, and it reaches close to 2 gamma0.
    g = np.array([s["gamma"] for s in samples if s["cycle"] < nc_i])
    assert g.min() >= -1e-12 and g.max() <= 2 * gamma0 + 1e-12 and g.max() > 1.9 * gamma0
    # Cycles are numbered 0.. over initial then probe cycles, per_cycle samples each.
    assert np.bincount([s["cycle"] for s in samples]).tolist() == [per_cycle] * (nc_i + nc_f)

    # Resume from the middle: the same samples, from that seq on; replay_only ends at once.
    tail = list(client.stream_loop(osc["id"], from_seq=100, replay_only=True))
    assert [s["seq"] for s in tail] == seqs[100:]
    assert tail == samples[100:]
    arr = client.loop_array(osc["id"])
    assert arr["gamma"].shape == (len(samples),) and np.array_equal(arr["seq"], np.arange(len(samples)))


def test_live_plot_while_streaming(client, tmp_path):
    """shearjam.plot.live_loop redraws from the live stream and leaves a non-trivial PNG."""
    prep = client.submit_preparation(64, [0.84], seed=2, **SMALL)
    osc = client.submit_oscillation(preparation=(prep["id"], 0.84), gamma0_initial=0.2, **OSC)
    path = tmp_path / "live_loop.png"
    view = plot.live_loop(client.stream_loop(osc["id"], timeout=20), path, redraw_every=16, n=64)
    assert view.count == (OSC["cycles_initial"] + OSC["cycles_probe"]) * OSC["samples_per_cycle"]
    assert view.redraws > 3
    _assert_png(str(path))


def test_sweep_results_and_phase_diagram(client, sweep):
    assert sweep["state"] == "SUCCEEDED" and sweep["kind"] == "SWEEP"
    rows = client.results(sweep_id=sweep["id"])
    assert len(rows) == 8
    assert sorted({(r["phi"], r["gamma0_initial"], round(r["theta"], 12)) for r in rows}) == sorted(
        {(p, g, round(t, 12)) for p in (0.80, 0.84) for g in (0.02, 0.2) for t in (0.0, math.pi / 2)})
    for r in rows:
        assert r["n"] == 64 and r["omega"] == 0.1 and r["sweep_id"] == sweep["id"]
        assert math.isfinite(r["storage_modulus"]) and math.isfinite(r["viscosity"])
        # eta = G''/omega (SPEC §5): the client passes the daemon's numbers through unchanged.
        assert r["viscosity"] == pytest.approx(r["loss_modulus"] / r["omega"], rel=1e-12)
    # Filters: a phi range and an exact theta select the matching rows only.
    sub = client.results(sweep_id=sweep["id"], phi=(0.83, None), theta=0.0)
    assert len(sub) == 2 and all(r["phi"] == 0.84 and r["theta"] == 0.0 for r in sub)
    with_cycles = client.results(sweep_id=sweep["id"], include_cycles=True)
    assert all(len(r["cycles"]) == OSC["cycles_initial"] + OSC["cycles_probe"] for r in with_cycles)
    cols = client.results_array(sweep_id=sweep["id"])
    assert cols["storage_modulus"].shape == (8,) and cols["phi"].dtype == float

    d = client.phase_diagram(sweep["id"])
    assert d["points_finished"] == d["points_total"] == 8
    assert {(l["phi"], l["gamma0_initial"]) for l in d["labels"]} == {(p, g) for p in (0.80, 0.84) for g in (0.02, 0.2)}
    assert all(l["phase"] in ("J", "SJ", "F", "UJ") for l in d["labels"])
    # The labels follow the thresholds applied to the rows (MODEL.md §9), recomputed here; a G'
    # below its noise floor counts as below G_th (MODEL.md §8).
    g_th = 1e-4
    for l in d["labels"]:
        rs = [r for r in rows if r["phi"] == l["phi"] and r["gamma0_initial"] == l["gamma0_initial"]]
        solid = [r["storage_modulus"] > g_th and not r["quality"]["storage_below_noise"] for r in rs]
        if all(solid):
            assert l["phase"] in ("J", "SJ")
        elif not any(solid):
            assert l["phase"] == "UJ"
        else:
            assert l["phase"] == "F"


def test_plots_from_daemon_results(client, sweep, tmp_path):
    rows = client.results(sweep_id=sweep["id"])
    _assert_png(plot.plot_moduli_vs_amplitude(rows, tmp_path / "moduli.png", theta=0.0, n=64))
    _assert_png(plot.plot_modulus_vs_theta(rows, tmp_path / "theta.png", n=64))
    d = client.phase_diagram(sweep["id"])
    _assert_png(plot.plot_phase_diagram(d["labels"], tmp_path / "phase.png", dst=d["dst"], n=64))
    fc = client.force_chains({"job_final": rows[-1]["job_id"]})
    assert fc["positions"].shape == (64, 2) and fc["diameters"].shape == (64,)
    assert np.all((fc["positions"] >= 0) & (fc["positions"] < fc["box"]))
    assert len(fc["contacts"]["i"]) > 0 and np.all(fc["contacts"]["force"] >= 0)
    _assert_png(plot.plot_force_chains(fc["positions"], fc["diameters"], fc["box"], tmp_path / "chains.png",
                                       contacts=fc["contacts"], gamma=fc["gamma"]))
    samples = list(client.stream_loop(rows[0]["job_id"], replay_only=True))
    _assert_png(plot.plot_loop(samples, tmp_path / "loop.png", n=64))


def test_deduplication(client, sweep):
    again = client.submit_sweep(64, phis=[0.80, 0.84], gamma0_initials=[0.02, 0.2], thetas=[0.0, math.pi / 2],
                                seed=7, **SMALL, **OSC)
    assert again["deduplicated"] and again["id"] == sweep["id"]


def test_bad_input_is_refused_and_stores_nothing(client):
    before = len(client.list_jobs())
    with pytest.raises(shearjam.InvalidArgument) as e:
        client.submit_preparation(64, [0.80], dphi=-1.0)
    assert "dphi" in e.value.details and "-1" in e.value.details
    with pytest.raises(shearjam.InvalidArgument) as e:
        client.submit_sweep(64, phis=[0.80], gamma0_initials=[0.1], thetas=[7.0], **SMALL)
    assert "theta" in e.value.details
    with pytest.raises(shearjam.ShearjamError) as e:
        client.submit({"sweep": {"no_such_field": 1}})
    assert e.value.code == "INVALID_ARGUMENT"
    assert len(client.list_jobs()) == before
    with pytest.raises(shearjam.NotFound):
        client.get_job(10 ** 9)
    with pytest.raises(shearjam.NotFound):
        list(client.stream_loop(10 ** 9))


def test_cancel(client):
    prep = client.submit_preparation(64, [0.80], seed=13, **SMALL)
    osc = client.submit_oscillation(preparation=(prep["id"], 0.80), gamma0_initial=0.1, omega=0.01,
                                    cycles_initial=1000, cycles_probe=1)
    client.cancel(osc["id"])
    with pytest.raises(shearjam.JobFailed) as e:
        client.wait(osc["id"], timeout=30)
    assert e.value.job["state"] == "CANCELLED"
    assert client.get_job(osc["id"])["state"] == "CANCELLED"


def test_set_priority(client):
    prep = client.submit_preparation(64, [0.80], seed=14, **SMALL)
    osc = client.submit_oscillation(preparation=(prep["id"], 0.80), gamma0_initial=0.1, omega=0.01,
                                    cycles_initial=1000, cycles_probe=1)
    with pytest.raises(shearjam.InvalidArgument) as e:
        client.set_priority(osc["id"], 1001)
    assert "priority = 1001 is out of range: allowed [-1000, 1000]" in str(e.value)
    with pytest.raises(shearjam.NotFound):
        client.set_priority(99999, 1)
    try:
        # The point waits for its preparation at first; once it runs, its priority is final.
        after = client.set_priority(osc["id"], -7)
        assert after["priority"] == -7 and client.get_job(osc["id"])["priority"] == -7
    except shearjam.ShearjamError as e:  # the preparation finished first and the point started
        assert e.code == "FAILED_PRECONDITION" and "is RUNNING" in str(e), e
    client.cancel(osc["id"])
    with pytest.raises(shearjam.ShearjamError) as e:
        client.set_priority(osc["id"], 3)
    assert e.value.code == "FAILED_PRECONDITION" and "CANCELLED" in str(e.value)
    assert "only queued jobs take a priority" in e.value.hint


def test_states_download_and_import(client, sweep):
    rows = client.results(sweep_id=sweep["id"])
    native = client.get_state({"job_final": rows[0]["job_id"]})
    assert native["info"]["n"] == 64 and len(native["native"]) > 64 * 8
    lmp = client.get_state({"job_final": rows[0]["job_id"]}, lammps=True)
    assert "atoms" in lmp["lammps_data"] and "xy xz yz" in lmp["lammps_data"]
    info = client.import_state(lmp["lammps_data"], name="roundtrip")
    assert info["origin"] == "IMPORTED" and info["n"] == 64 and info["name"] == "roundtrip"
    assert info["phi"] == pytest.approx(native["info"]["phi"], rel=1e-9)
    listed = {s["state_id"]: s for s in client.list_states()}
    assert info["state_id"] in listed
    # list_states gives every field GetState gives (issue 11.6: box_side was 0, contact/engine empty).
    first = listed[native["info"]["state_id"]]
    assert first["box_side"] == pytest.approx(native["info"]["box_side"]) and first["box_side"] > 0
    assert first["contact"] == native["info"]["contact"] and first["engine"] == native["info"]["engine"]
    dump = client.get_state({"job_final": rows[0]["job_id"]}, dump=True)["lammps_dump"]
    lines = dump.splitlines()
    # The count's header line carries the provenance after " # " (docs/STATE_FORMAT.md §3).
    natoms = next(i for i, x in enumerate(lines) if x.startswith("ITEM: NUMBER OF ATOMS"))
    assert lines[natoms].startswith(f"ITEM: NUMBER OF ATOMS # shearjam job {rows[0]['job_id']}: spec_hash ")
    assert lines[0] == "ITEM: TIMESTEP" and lines[natoms + 1] == "64"
    assert sum(1 for line in lines[lines.index(next(x for x in lines if x.startswith("ITEM: ATOMS"))) + 1:]) == 64


def test_token_and_deadline_are_sent():
    """The client sends `authorization: Bearer <token>` on every call (issue 7), checked against a
    minimal in-process gRPC server that records the metadata it receives."""
    from concurrent import futures

    import grpc
    from shearjam.v1 import shearjam_pb2 as pb
    from shearjam.v1 import shearjam_pb2_grpc as pb_grpc

    seen = []

    class Recorder(pb_grpc.ShearJamServicer):
        def GetServerInfo(self, request, context):
            seen.append((dict(context.invocation_metadata()), context.time_remaining()))
            return pb.GetServerInfoResponse(version="recorder")

    server = grpc.server(futures.ThreadPoolExecutor(max_workers=2))
    pb_grpc.add_ShearJamServicer_to_server(Recorder(), server)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    try:
        with shearjam.Client(f"127.0.0.1:{port}", token="s3cret", timeout=5) as c:
            assert c.server_info()["version"] == "recorder"
        with shearjam.Client(f"127.0.0.1:{port}") as c:
            c.server_info()
    finally:
        server.stop(None)
    assert seen[0][0].get("authorization") == "Bearer s3cret"
    assert 0 < seen[0][1] <= 5.1  # the deadline travels as a timeout (rounded up by gRPC)
    assert "authorization" not in seen[1][0]


def test_tls_and_mutual_tls(tmp_path):
    """Client(tls_ca=...) verifies the daemon's certificate and still sends the token; with
    tls_cert/tls_key it passes a server that requires a client certificate."""
    import subprocess
    from concurrent import futures

    import grpc
    from shearjam.v1 import shearjam_pb2 as pb
    from shearjam.v1 import shearjam_pb2_grpc as pb_grpc

    certs = tmp_path / "certs"
    subprocess.run(["bash", os.path.join(os.path.dirname(__file__), "..", "make_certs.sh"), str(certs)], check=True)
    read = lambda name: (certs / name).read_bytes()  # noqa: E731
    seen = []

    class Recorder(pb_grpc.ShearJamServicer):
        def GetServerInfo(self, request, context):
            seen.append(dict(context.invocation_metadata()).get("authorization"))
            return pb.GetServerInfoResponse(version="tls")

    for mutual in (False, True):
        server = grpc.server(futures.ThreadPoolExecutor(max_workers=2))
        pb_grpc.add_ShearJamServicer_to_server(Recorder(), server)
        creds = grpc.ssl_server_credentials([(read("server.key"), read("server.pem"))],
                                            root_certificates=read("ca.pem") if mutual else None,
                                            require_client_auth=mutual)
        port = server.add_secure_port("127.0.0.1:0", creds)
        server.start()
        try:
            kw = {"tls_cert": str(certs / "client.pem"), "tls_key": str(certs / "client.key")} if mutual else {}
            with shearjam.Client(f"127.0.0.1:{port}", tls_ca=str(certs / "ca.pem"), token="tt", timeout=5, **kw) as c:
                assert c.server_info()["version"] == "tls"
            # Without the CA (plaintext), or without the client certificate (mutual), the call fails.
            bad = {"tls_ca": str(certs / "ca.pem")} if mutual else {}
            with shearjam.Client(f"127.0.0.1:{port}", timeout=3, **bad) as c:
                with pytest.raises(shearjam.ServerUnavailable):
                    c.server_info()
        finally:
            server.stop(None)
    assert seen == ["Bearer tt", "Bearer tt"]


def test_unreachable_server_is_reported():
    from shearjam.daemon import free_port
    with shearjam.Client(f"127.0.0.1:{free_port()}", timeout=2) as c:
        assert not c.ping(timeout=0.5)
        with pytest.raises(shearjam.ServerUnavailable) as e:
            c.server_info()
        assert "shearjamd" in e.value.hint


def test_to_dict_conventions():
    from shearjam.v1 import shearjam_pb2 as pb
    d = to_dict(pb.Job(id=3, state=pb.JOB_STATE_RUNNING,
                       spec=pb.JobSpec(oscillation=pb.OscillationSpec(state_id=4, omega=0.1))))
    assert d["id"] == 3 and d["state"] == "RUNNING"
    osc = d["spec"]["oscillation"]
    assert osc["state_id"] == 4 and "preparation" not in osc  # only the set member of a oneof
    assert osc["omega"] == 0.1 and osc["theta"] is None        # unset optional -> None


def test_quick_sweep_example_writes_the_plots(daemon, tmp_path):
    """client/python/examples/quick_sweep.py, on a tiny sweep: exit 0, the G' table, five PNGs."""
    import subprocess
    import sys
    script = os.path.join(os.path.dirname(__file__), "..", "..", "..", "client", "python", "examples", "quick_sweep.py")
    out = tmp_path / "plots"
    r = subprocess.run([sys.executable, script, "--server", daemon.address, "--out", str(out), "--n", "64",
                        "--phi", "0.80,0.84", "--gamma0", "0.02,0.2", "--theta", "0,pi/2", "--omega", "0.1",
                        "--cycles-initial", "2", "--cycles-probe", "1", "--samples-per-cycle", "32", "--seed", "7"],
                       capture_output=True, text=True, timeout=90)
    assert r.returncode == 0, r.stderr
    assert "G' of sweep" in r.stdout
    for name in ("loop", "moduli", "theta", "phase", "force_chains"):
        _assert_png(str(out / f"{name}.png"))


def test_quick_sweep_stops_on_a_failed_sweep(client, daemon, tmp_path):
    """A sweep that did not succeed stops the example script (issue 11.4): exit 4, a message naming the sweep
    and its state, and no summary plots that would read like the whole sweep."""
    import subprocess
    import sys
    job = client.submit_sweep(64, phis=[0.80], gamma0_initials=[0.1], thetas=[0.0], seed=17, **SMALL,
                              omega=0.01, cycles_initial=1000, cycles_probe=1, samples_per_cycle=32)
    client.cancel(job["id"])
    with pytest.raises(shearjam.JobFailed):
        client.wait(job["id"], timeout=60)
    script = os.path.join(os.path.dirname(__file__), "..", "..", "..", "client", "python", "examples", "quick_sweep.py")
    out = tmp_path / "plots"
    r = subprocess.run([sys.executable, script, "--server", daemon.address, "--out", str(out), "--sweep", str(job["id"])],
                       capture_output=True, text=True, timeout=90)
    assert r.returncode == 4, (r.returncode, r.stderr)
    assert f"sweep {job['id']} CANCELLED" in r.stderr and "no summary plots drawn" in r.stderr, r.stderr
    assert not (out / "moduli.png").exists() and not (out / "phase.png").exists()
