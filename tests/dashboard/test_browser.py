"""The dashboard's pages in a real browser (Debian's chromium, headless): each page is loaded
against a daemon with a small finished sweep, its scripts run (--virtual-time-budget lets the
fetches and the event streams finish), and the DOM they leave is checked for what a person would
see: the job list, a loop with points, the phase grid's cells; also the login page a missing
token gets and the page of a bad job id. One screenshot per page goes to
<build>/dashboard-screenshots/."""

import os
import re
import shutil
import json
import subprocess
import urllib.request

import pytest

CHROMIUM = shutil.which("chromium")
SHOTS = os.path.join(os.environ.get("SHEARJAM_BUILD_DIR", "."), "dashboard-screenshots")


def browse(url, tmp_path, shot=None):
    """The DOM after the page's scripts ran; a screenshot to SHOTS/<shot>.png if named."""
    assert CHROMIUM, "chromium not found: .ci/deps.sh --test installs it"
    base = [CHROMIUM, "--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
            f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=10000", "--window-size=1000,1100"]
    r = subprocess.run(base + ["--dump-dom", url], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr[-2000:]
    if shot:
        os.makedirs(SHOTS, exist_ok=True)
        png = os.path.join(SHOTS, shot + ".png")
        s = subprocess.run(base + [f"--screenshot={png}", url], capture_output=True, text=True, timeout=180)
        assert s.returncode == 0 and os.path.getsize(png) > 5000, s.stderr[-2000:]
    return r.stdout


def error_text(dom):
    m = re.search(r'<div id="error">(.*?)</div>', dom, re.S)
    return m.group(1) if m else None


def test_queue_page_lists_the_jobs(open_daemon, tmp_path):
    dom = browse(open_daemon.base + "/", tmp_path, "queue")
    rows = re.findall(r'<tr class="job" data-id="(\d+)" data-state="(\w+)"', dom)
    jobs = open_daemon.client.list_jobs()
    assert sorted(int(i) for i, _ in rows) == sorted(j["id"] for j in jobs)
    assert dict((int(i), s) for i, s in rows)[open_daemon.sweep["id"]] == "SUCCEEDED"
    assert error_text(dom) == ""


def test_job_page_draws_the_loop_with_its_points(open_daemon, tmp_path):
    osc = open_daemon.client.list_jobs(parent_id=open_daemon.sweep["id"], kinds=["OSCILLATION"])[0]
    dom = browse(open_daemon.base + f"/job/{osc['id']}", tmp_path, "job")
    assert error_text(dom) == "", error_text(dom)
    svg = re.search(r'<svg id="loop"[^>]*data-points="(\d+)" data-samples="(\d+)"', dom)
    assert int(svg.group(2)) == osc["samples_stored"] == 96  # every sample arrived through the stream
    # Drawn: the last cycle, the probe (gamma0_F), alone at its amplitude: 32 points, one line.
    assert int(svg.group(1)) == 32 and len(re.findall(r'<polyline class="series"', dom)) == 1
    assert "96 samples (stream ended); drawn: the 1 cycle(s) at the current amplitude" in dom
    assert "σxy [kn]" in dom and "γ (shear strain)" in dom  # axes carry their units
    assert re.search(r'id="result-row">G′ = ', dom) and len(re.findall(r"<tr><td>\d+</td>", dom)) == 3
    assert osc["spec_hash"] in dom  # provenance


def test_sweep_page_fills_the_phase_grid(open_daemon, tmp_path):
    sid = open_daemon.sweep["id"]
    dom = browse(open_daemon.base + f"/sweep/{sid}", tmp_path, "sweep")
    assert error_text(dom) == "", error_text(dom)
    cells = re.findall(r'<td class="cell phase-(\w+)" data-phase="(\w+)">', dom)
    labels = open_daemon.client.phase_diagram(sid)["labels"]
    assert len(cells) == len(labels) == 4  # 2 phi x 2 gamma0_I
    assert sorted(c[1] for c in cells) == sorted(l["phase"] for l in labels)
    assert "8/8 points finished" in dom
    plotted = int(re.search(r'<svg id="moduli"[^>]*data-points="(\d+)"', dom).group(1))
    assert plotted > 0 and "G′ [kn]" in dom


def test_state_page_draws_the_force_chains(open_daemon, tmp_path):
    prep = open_daemon.client.get_job(open_daemon.sweep["children"][0])
    sid = prep["prepared"][-1]["state_id"]  # phi = 0.84: jammed, so it has contacts
    dom = browse(open_daemon.base + f"/state/{sid}", tmp_path, "state")
    assert error_text(dom) == "", error_text(dom)
    svg = re.search(r'<svg id="chains"[^>]*data-disks="(\d+)" data-contacts="(\d+)"', dom)
    fc = open_daemon.client.force_chains({"state_id": sid})
    assert int(svg.group(1)) == 64 and int(svg.group(2)) == len(fc["contacts"]["fn"]) > 0
    assert len(re.findall(r'<line class="contact"', dom)) == len(fc["contacts"]["fn"])
    assert "LAMMPS data</a>" in dom and "LAMMPS dump frame</a>" in dom


def test_login_page_for_a_missing_token_and_a_page_for_a_bad_job(token_daemon, open_daemon, tmp_path):
    dom = browse(token_daemon.base + "/", tmp_path, "login")
    assert 'id="auth-error"' in dom and "needs the daemon's token" in dom and 'name="token"' in dom
    dom = browse(open_daemon.base + "/job/99999", tmp_path, "bad_job")
    assert re.search(r'id="http-error" data-status="404">404: ', dom) and "99999" in dom


def test_queue_page_has_a_priority_control_and_a_post_changes_the_priority(open_daemon, tmp_path):
    c = open_daemon.client
    running, waiting = open_daemon.running_and_waiting(seed=81)
    try:
        dom = browse(open_daemon.base + "/", tmp_path, "queue_priority")
        assert error_text(dom) == "", error_text(dom)
        wid = waiting["id"]
        row = re.search(rf'<tr class="job" data-id="{wid}" data-state="QUEUED">(.*?)</tr>', dom, re.S).group(1)
        # The control sits next to cancel, showing the job's priority now.
        assert re.search(rf'<input type="number"[^>]*value="0" data-priority-input="{wid}">', row), row
        assert f'<button data-priority="{wid}">set</button>' in row and f'<button data-cancel="{wid}">cancel</button>' in row
        finished = re.search(rf'<tr class="job" data-id="{open_daemon.sweep["id"]}"[^>]*>(.*?)</tr>', dom, re.S).group(1)
        assert "data-priority" not in finished  # a finished job has nothing to reorder
        # What the button sends.
        req = urllib.request.Request(open_daemon.base + f"/api/jobs/{wid}/priority?priority=9", data=b"", method="POST")
        with urllib.request.urlopen(req, timeout=60) as r:
            assert r.status == 200 and json.loads(r.read())["priority"] == 9
        assert c.get_job(wid)["priority"] == 9
        dom = browse(open_daemon.base + "/", tmp_path)
        assert re.search(rf'<input type="number"[^>]*value="9" data-priority-input="{wid}">', dom)
    finally:
        c.cancel(running["id"])


def test_sweep_page_shows_phase_fractions_over_seeds_with_error_bars(open_daemon, tmp_path):
    """A 2-seed sweep: each cell reads like `J 2/2`, and the G'(gamma0_I) and G'0(phi) points carry
    error bars (mean ± SE over the seeds). Seed 5's points are those of the fixture's sweep
    (deduplicated); seed 6 runs its own."""
    c = open_daemon.client
    job = c.submit_sweep(64, phis=[0.80, 0.84], gamma0_initials=[0.01, 0.1], thetas=[0.0], dphi=1e-2, omega=0.1,
                         cycles_initial=2, cycles_probe=1, samples_per_cycle=32, seeds=[5, 6])
    sweep = c.wait(job["id"], timeout=300)
    dom = browse(open_daemon.base + f"/sweep/{sweep['id']}", tmp_path, "sweep_seeds")
    assert error_text(dom) == "", error_text(dom)
    cells = re.findall(r'<td class="cell phase-(\w+)" data-phase="(\w+)" data-seeds="(\d+)"[^>]*>((?:J|SJ|F|UJ) [12]/2)\*?</td>', dom)
    api_cells = c.phase_diagram(sweep["id"])["cells"]
    assert len(cells) == len(api_cells) == 4  # 2 phi x 2 gamma0_I
    assert sorted(text for _, _, _, text in cells) == sorted(cell["text"] for cell in api_cells)
    assert all(seeds == "2" and text.startswith(name + " ") for name, _, seeds, text in cells)
    assert "2 seeds (5, 6)" in dom
    for svg_id, points in (("moduli", 4), ("g0", 2)):
        svg = re.search(rf'<svg id="{svg_id}"[^>]*data-errorbars="(\d+)"[^>]*>(.*?)</svg>', dom, re.S)
        markers = re.findall(r'class="point[ "]', svg.group(2))  # one marker per point, whatever its mark
        assert len(markers) == points, (svg_id, len(markers))
        bars = len(re.findall(r'class="errorbar"', svg.group(2)))
        assert bars == int(svg.group(1)) > 0, (svg_id, bars)  # mean ± SE: at least one point has its bar
    assert "mean G′ [kn]" in dom and "G′0 [kn]" in dom
