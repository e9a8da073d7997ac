"""shearjamd --http over plain HTTP: the token rules, error pages with proper statuses, the JSON
that pages read (the API's own data), the live loop as server-sent events, cancel, one daemon per
port, and the refusals before the database is opened."""

import json
import os
import subprocess
import urllib.error
import urllib.parse
import urllib.request

import pytest

from conftest import TOKEN


class NoRedirect(urllib.request.HTTPRedirectHandler):
    def redirect_request(self, *args, **kwargs):
        return None


OPENER = urllib.request.build_opener(NoRedirect)


def get(url, headers=None, data=None, method=None):
    """(status, headers, body) without raising on 4xx/5xx or following redirects."""
    req = urllib.request.Request(url, headers=headers or {}, data=data, method=method)
    try:
        with OPENER.open(req, timeout=60) as r:
            return r.status, r.headers, r.read().decode()
    except urllib.error.HTTPError as e:
        return e.code, e.headers, e.read().decode()


def bearer(token):
    return {"Authorization": f"Bearer {token}"}


def test_missing_and_wrong_token_get_a_login_page_and_401(token_daemon):
    status, headers, body = get(token_daemon.base + "/")
    assert status == 401 and "Bearer" in headers["WWW-Authenticate"]
    assert "needs the daemon&#39;s token" in body and 'name="token"' in body
    status, _, body = get(token_daemon.base + "/", bearer("not-the-token"))
    assert status == 401 and "wrong token" in body
    status, _, body = get(token_daemon.base + "/api/jobs", bearer("not-the-token"))
    assert status == 401 and "wrong token" in json.loads(body)["error"]
    status, _, _ = get(token_daemon.base + f"/events/loop/{token_daemon.sweep['children'][1]}")
    assert status == 401
    status, _, body = get(token_daemon.base + "/", bearer(TOKEN))
    assert status == 200 and 'id="jobs"' in body


def test_login_form_keeps_the_token_in_a_session_cookie(token_daemon):
    form = urllib.parse.urlencode({"token": "wrong", "next": "/"}).encode()
    status, _, body = get(token_daemon.base + "/login", data=form)
    assert status == 401 and "wrong token" in body
    form = urllib.parse.urlencode({"token": TOKEN, "next": "//evil.example/"}).encode()
    status, headers, _ = get(token_daemon.base + "/login", data=form)
    assert status == 303 and headers["Location"] == "/"  # never a redirect off this site
    cookie = headers["Set-Cookie"]
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and "Expires" not in cookie and "Max-Age" not in cookie
    status, _, body = get(token_daemon.base + "/api/jobs", {"Cookie": cookie.split(";")[0]})
    assert status == 200 and json.loads(body)["jobs"]


def test_bad_job_ids_get_a_clear_page_and_status(open_daemon):
    status, _, body = get(open_daemon.base + "/job/99999")
    assert status == 404 and 'data-status="404"' in body and "99999" in body
    status, _, body = get(open_daemon.base + "/job/abc")
    assert status == 400 and "not a job id" in body and "abc" in body
    prep = open_daemon.sweep["children"][0]
    status, _, body = get(open_daemon.base + f"/sweep/{prep}")
    assert status == 404 and "is not a sweep" in body
    status, _, body = get(open_daemon.base + "/no/such/page")
    assert status == 404 and "no page at /no/such/page" in body
    status, _, body = get(open_daemon.base + "/api/jobs/99999")
    assert status == 404 and "99999" in json.loads(body)["error"]


def test_json_is_the_apis_data(open_daemon):
    c = open_daemon.client
    sid = open_daemon.sweep["id"]
    _, _, body = get(open_daemon.base + "/api/jobs")
    ids = [int(j["id"]) for j in json.loads(body)["jobs"]]
    assert ids == [j["id"] for j in c.list_jobs()]
    _, _, body = get(open_daemon.base + f"/api/results?sweep={sid}&cycles=1")
    rows = json.loads(body)["rows"]
    api_rows = c.results(sweep_id=sid, include_cycles=True)
    assert len(rows) == len(api_rows) == 8
    by_job = {r["job_id"]: r for r in api_rows}
    for r in rows:
        assert r["storage_modulus"] == by_job[int(r["job_id"])]["storage_modulus"]
        assert len(r["cycles"]) == 3
    _, _, body = get(open_daemon.base + f"/api/phase/{sid}")
    d = json.loads(body)
    assert d["points_finished"] == d["points_total"] == 8
    assert sorted(l["name"] for l in d["labels"]) == sorted(l["phase"] for l in c.phase_diagram(sid)["labels"])


def sse_events(url):
    """The events of a finished stream: [(event name, data dict)]."""
    out, name, data = [], "message", []
    with urllib.request.urlopen(url, timeout=60) as r:
        assert r.headers["Content-Type"].startswith("text/event-stream")
        for raw in r:
            line = raw.decode().rstrip("\n")
            if line.startswith("event: "):
                name = line[7:]
            elif line.startswith("data: "):
                data.append(line[6:])
            elif line == "" and data:
                out.append((name, json.loads("\n".join(data))))
                name, data = "message", []
    return out


def test_loop_events_replay_every_sample_gap_free_then_end(open_daemon):
    osc = next(j for j in open_daemon.client.list_jobs(parent_id=open_daemon.sweep["id"], kinds=["OSCILLATION"]))
    events = sse_events(open_daemon.base + f"/events/loop/{osc['id']}")
    samples = [d for n, d in events if n == "message"]
    assert events[-1] == ("end", {"code": 0, "error": ""})
    assert [int(s["seq"]) for s in samples] == list(range(len(samples)))
    assert len(samples) == osc["samples_stored"] == 3 * 32
    api = open_daemon.client.loop_array(osc["id"])
    assert [s["shear_stress"] for s in samples] == list(api["shear_stress"])
    resumed = [d for n, d in sse_events(open_daemon.base + f"/events/loop/{osc['id']}?from=90") if n == "message"]
    assert [int(s["seq"]) for s in resumed] == list(range(90, 96))
    events = sse_events(open_daemon.base + "/events/loop/99999")
    assert events[-1][0] == "end" and events[-1][1]["code"] == 5  # NOT_FOUND, said in the stream


def test_cancel_through_the_dashboard(open_daemon):
    c = open_daemon.client
    prep = c.submit_preparation(64, [0.80], seed=31, dphi=1e-2)
    osc = c.submit_oscillation(preparation=(prep["id"], 0.80), gamma0_initial=0.1, omega=0.01,
                               cycles_initial=1000, cycles_probe=1)
    status, _, body = get(open_daemon.base + f"/api/jobs/{osc['id']}/cancel", data=b"", method="POST")
    assert status == 200, body
    import shearjam
    with pytest.raises(shearjam.JobFailed):
        c.wait(osc["id"], timeout=60)
    assert c.get_job(osc["id"])["state"] == "CANCELLED"


def test_one_daemon_per_http_port_and_refusals(open_daemon, tmp_path):
    shearjamd = os.environ["SHEARJAMD"]
    from shearjam.daemon import free_port
    r = subprocess.run([shearjamd, "--listen", f"127.0.0.1:{free_port()}", "--db", str(tmp_path / "a.db"),
                        "--http", f"127.0.0.1:{open_daemon.http_port}"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "address in use" in r.stdout + r.stderr and str(open_daemon.http_port) in r.stdout + r.stderr
    for bad, words in (("127.0.0.1:99999", "out of range"), ("0.0.0.0:8080", "--http: refusing"), ("nonsense", "HOST:PORT")):
        r = subprocess.run([shearjamd, "--listen", "127.0.0.1:0", "--db", str(tmp_path / "b.db"), "--http", bad],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and words in r.stderr, (bad, r.stderr)
        assert not (tmp_path / "b.db").exists()  # refused before the database is opened


def test_loop_events_follow_a_running_job_live(open_daemon):
    """Replay, then live: the first sample arrives while the job still runs, and the stream ends
    (event `end`) when the job does; no sample is lost or repeated on the way."""
    c = open_daemon.client
    prep = c.submit_preparation(64, [0.80], seed=41, dphi=1e-2)
    osc = c.submit_oscillation(preparation=(prep["id"], 0.80), gamma0_initial=0.1, omega=0.01,
                               cycles_initial=1000, cycles_probe=1, samples_per_cycle=32)
    seqs, ended, state_at_first = [], None, None
    with urllib.request.urlopen(open_daemon.base + f"/events/loop/{osc['id']}", timeout=120) as r:
        name = "message"
        for raw in r:
            line = raw.decode().rstrip("\n")
            if line.startswith("event: "):
                name = line[7:]
            elif line.startswith("data: "):
                data = json.loads(line[6:])
                if name == "end":
                    ended = data
                    break
                seqs.append(int(data["seq"]))
                if state_at_first is None:
                    state_at_first = c.get_job(osc["id"])["state"]
                    c.cancel(osc["id"])  # the stream must end when the job does
                name = "message"
    assert state_at_first == "RUNNING"
    assert ended is not None and ended["code"] == 0, ended
    assert seqs == list(range(len(seqs))) and seqs


def test_state_page_and_downloads(open_daemon):
    c = open_daemon.client
    prep = c.get_job(open_daemon.sweep["children"][0])
    sid = prep["prepared"][-1]["state_id"]
    status, _, body = get(open_daemon.base + f"/state/{sid}")
    assert status == 200 and f'href="/api/states/{sid}/lammps"' in body
    status, headers, body = get(open_daemon.base + f"/api/states/{sid}/lammps")
    assert status == 200 and headers["Content-Disposition"] == f'attachment; filename="state_{sid}.data"'
    assert body == c.get_state({"state_id": sid}, lammps=True)["lammps_data"]
    status, headers, body = get(open_daemon.base + f"/api/states/{sid}/dump")
    assert status == 200 and "ITEM: ATOMS" in body and headers["Content-Disposition"].endswith('.dump"')
    _, _, body = get(open_daemon.base + f"/api/forces/{sid}")
    fc = json.loads(body)
    assert len(fc["x"]) == 64 and fc["info"]["state_id"] == str(sid)
    status, _, body = get(open_daemon.base + "/state/99999")
    assert status == 404 and 'data-status="404"' in body
    status, _, body = get(open_daemon.base + "/state/x")
    assert status == 400 and "not a state id" in body


def test_live_streams_are_limited_and_leave_room_for_pages(open_daemon):
    """Each open event stream holds one of the dashboard's 16 HTTP threads; past 8 a stream is
    refused with 429 naming the limit, and pages still load."""
    import http.client
    c = open_daemon.client
    prep = c.submit_preparation(64, [0.80], seed=51, dphi=1e-2)
    osc = c.submit_oscillation(preparation=(prep["id"], 0.80), gamma0_initial=0.1, omega=0.01,
                               cycles_initial=1000, cycles_probe=1, samples_per_cycle=32)
    conns = []
    try:
        for _ in range(8):
            h = http.client.HTTPConnection("127.0.0.1", open_daemon.http_port, timeout=60)
            h.request("GET", f"/events/job/{osc['id']}")
            r = h.getresponse()
            assert r.status == 200
            assert r.readline().startswith(b"data: ")  # the stream is open and has sent its snapshot
            conns.append(h)
        status, _, body = get(open_daemon.base + f"/events/job/{osc['id']}")
        assert status == 429 and "too many live streams" in json.loads(body)["error"] and "(8)" in body
        status, _, _ = get(open_daemon.base + "/")
        assert status == 200
    finally:
        c.cancel(osc["id"])  # ends the watches
        for h in conns:
            h.close()


def test_priority_through_the_dashboard(token_daemon):
    """POST /api/jobs/ID/priority is SetPriority with the cancel button's token rule: a queued job
    takes the new priority; a bad value, a running job and a wrong token are refused, and nothing
    changes."""
    c = token_daemon.client
    running, waiting = token_daemon.running_and_waiting(seed=71)
    url = token_daemon.base + f"/api/jobs/{waiting['id']}/priority"
    try:
        status, _, body = get(url + "?priority=12", bearer("not-the-token"), data=b"", method="POST")
        assert status == 401 and "wrong token" in json.loads(body)["error"]
        status, _, body = get(url + "?priority=abc", bearer(TOKEN), data=b"", method="POST")
        assert status == 400 and "priority = 'abc' is not a whole number: allowed [-1000, 1000]" in json.loads(body)["error"]
        status, _, body = get(url + "?priority=1001", bearer(TOKEN), data=b"", method="POST")
        assert status == 400 and "priority = 1001 is out of range" in json.loads(body)["error"]
        assert c.get_job(waiting["id"])["priority"] == 0
        status, _, body = get(url + "?priority=-12", bearer(TOKEN), data=b"", method="POST")
        assert status == 200, body
        assert json.loads(body)["priority"] == -12 and c.get_job(waiting["id"])["priority"] == -12
        # Behind its preparation at first: wait for it to start (the first event that is not QUEUED).
        job = next(e["job"] for e in c.watch(running["id"]) if e["job"]["state"] != "QUEUED")
        assert job["state"] == "RUNNING", job
        status, _, body = get(token_daemon.base + f"/api/jobs/{running['id']}/priority",
                              bearer(TOKEN), data=urllib.parse.urlencode({"priority": "3"}).encode(), method="POST")
        assert status == 409 and "is RUNNING" in json.loads(body)["error"], body
        assert c.get_job(running["id"])["priority"] == 0
    finally:
        c.cancel(running["id"])


def test_idle_live_streams_send_keepalive_comments(tmp_path):
    """An idle stream (a queued job's events after its snapshot) sends an SSE comment line every
    --http-keepalive seconds, which EventSource ignores and which keeps proxies from cutting it. The
    interval is 0.05 s here, and the test reads lines as they come (no sleep): three comments must
    arrive before anything else does, and the stream then still ends with its `end` event."""
    from conftest import HttpDaemon
    d = HttpDaemon(tmp_path, token=None, extra_args=("--http-keepalive", "0.05"))
    try:
        c = d.client
        running, waiting = d.running_and_waiting(seed=91)
        lines = []
        with urllib.request.urlopen(d.base + f"/events/job/{waiting['id']}", timeout=60) as r:
            for raw in r:
                line = raw.decode().rstrip("\n")
                lines.append(line)
                if lines.count(": keepalive") == 3:
                    break
            assert lines[0].startswith("data: ") and '"TYPE_SNAPSHOT"' in lines[0], lines[:3]
            # Between the snapshot and the third comment: comments and blank separators only.
            assert set(lines[1:]) == {": keepalive", ""}, lines
            c.cancel(running["id"])  # fails `waiting` (its dependency): the stream ends
            rest = [raw.decode().rstrip("\n") for raw in r]
        assert "event: end" in rest and rest[rest.index("event: end") + 1] == 'data: {"code": 0, "error": ""}', rest
    finally:
        assert d.stop() == 0, open(d.log_path).read()[-3000:]
