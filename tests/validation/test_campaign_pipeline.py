"""The campaign's data pipeline, end to end at a size that says nothing about physics (--tiny):
reproduce_paper.py runs every sweep group through a real shearjamd and exports each finished
sweep; figures.py redraws everything from the exported files alone; a rerun on a fresh database
(another machine) runs only what the committed data do not hold for this engine version.

Needs SHEARJAMD and SHEARJAM_PROTO_PATH (set by ctest)."""

from __future__ import annotations

import glob
import json
import math
import os
import subprocess
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
REPRODUCE = os.path.join(HERE, "reproduce_paper.py")
FIGURES = os.path.join(HERE, "figures.py")
BISECT = os.path.join(HERE, "bisect_phi_th.py")
LOOP_RATE = os.path.join(HERE, "loop_rate.py")
HEADLINE_FIELDS = {"value", "stderr", "seeds", "n", "omega", "dphi", "cycles_initial", "paper"}


def run(*args, cwd):
    p = subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, f"{args[0]} exited {p.returncode}\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p


def tiny(tmp, db, out):
    run(REPRODUCE, "--tiny", "--db", str(tmp / db), "--data", str(tmp / "data"), "--out", str(tmp / out), cwd=tmp)
    with open(tmp / out / "numbers_tiny.json") as f:
        return json.load(f)


def records(folder):
    out = {}
    for path in sorted(glob.glob(os.path.join(folder, "*.json"))):
        with open(path) as f:
            out[os.path.basename(path)] = json.load(f)
    return out


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("campaign")
    return tmp, tiny(tmp, "a.db", "live")


def test_every_sweep_is_exported_complete_with_its_provenance(first):
    tmp, numbers = first
    recs = records(tmp / "data")
    # --tiny plans 2 seeds x (main, large, theta, 2 mu sweeps, nc) = 12 sweeps
    assert len(recs) == 12
    for name, r in recs.items():
        assert r["complete"], name
        assert r["rows"], name
        prov = r["provenance"]
        assert prov["engine_version"] and prov["sweep_spec"], name
        seeds = {row["seed"] for row in r["rows"]}
        assert seeds == {r["sweep"]["seed"]}, name
    assert numbers["particle_steps_this_run"] > 0


def test_headline_numbers_carry_what_a_referee_needs(first):
    tmp, _ = first
    with open(tmp / "live" / "paper_numbers.json") as f:
        headline = json.load(f)
    for name in ("phi_iso", "phi_sj"):
        assert HEADLINE_FIELDS <= set(headline[name]), name
        assert headline[name]["n"] == 64 and headline[name]["dphi"] == 1e-3
        assert 0.7 < headline[name]["value"] < 0.9
        assert headline[name]["seeds"] == [1, 2]
    assert headline["phi_iso"]["paper"] == 0.821 and headline["phi_sj"]["paper"] == 0.795


def test_figures_from_the_data_alone_match_the_run(first):
    tmp, numbers = first
    run(FIGURES, "--data", str(tmp / "data"), "--out", str(tmp / "replot"), cwd=tmp)
    with open(tmp / "live" / "paper_numbers.json") as a, open(tmp / "replot" / "paper_numbers.json") as b:
        assert json.load(a) == json.load(b)
    drawn = sorted(os.path.basename(p) for p in numbers["figures"])
    assert len(drawn) >= 12  # Figs. 3-14: force chains, loops, moduli, phase diagrams, thresholds
    assert sorted(os.path.basename(p) for p in glob.glob(str(tmp / "replot" / "*.png"))) == drawn


def test_bisection_narrows_the_grid_crossing_and_reaches_the_numbers(first):
    tmp, _ = first
    args = (BISECT, "--data", str(tmp / "data"), "--group", "main", "--gamma0", "1e-3", "--resolution", "2e-3",
            "--db", str(tmp / "a.db"))
    run(*args, cwd=tmp)
    for seed in (1, 2):
        with open(tmp / "data" / "bisections" / f"main_g0.001_s{seed}.json") as f:
            rec = json.load(f)
        assert rec["engine_version"] and rec["preparation_job_id"] and rec["oscillation"]["omega"] == 0.1
        assert len(rec["thetas"]) == 2
        for t in rec["thetas"]:
            lo, hi = t["start_bracket"]  # the grid's bracket, widened where it did not straddle
            assert lo <= t["lo"] <= t["value"] <= t["hi"] <= hi
            assert t["hi"] - t["lo"] <= 2e-3 + 1e-12
            # The bisection's invariant: every probe below the final bracket is liquid, every one
            # from its top up is solid; and it needed fewer points than a grid of the same step.
            assert t["probes"] and all(pr["above"] == (pr["x"] >= t["hi"] - 1e-12) for pr in t["probes"])
            assert len(t["probes"]) < t["grid_points"]
            assert t["preparations"]  # probes between the stored targets continued the preparation
    # A second run finds every seed done for this engine version and runs nothing.
    again = run(*args, cwd=tmp)
    assert "not run again" in again.stderr and "wrote" not in again.stderr
    # A rate check: the same crossing probed at half the sweep's omega, kept apart by name.
    run(*args, "--omega", "0.05", cwd=tmp)
    bis = tmp / "data" / "bisections"
    with open(bis / "main_g0.001_w0.05_s1.json") as f, open(bis / "main_g0.001_s1.json") as g:
        half, full = json.load(f), json.load(g)
    assert half["oscillation"]["omega"] == 0.05 and half["omega_override"] == 0.05
    full_jobs = {p["job_id"] for t in full["thetas"] for p in t["probes"]}
    assert not full_jobs & {p["job_id"] for t in half["thetas"] for p in t["probes"]}  # new probes, none reused
    run(FIGURES, "--data", str(tmp / "data"), "--out", str(tmp / "bisected"), cwd=tmp)
    with open(tmp / "bisected" / "paper_numbers.json") as f:
        headline = json.load(f)
    b = headline["phi_iso_bisected"]
    assert HEADLINE_FIELDS <= set(b) and b["seeds"] == [1, 2] and b["paper"] == 0.821
    assert b["resolution"] <= 2e-3 + 1e-12 and b["uncertainty"] >= b["resolution"] / 12 ** 0.5
    # The grid's interpolation and the bisection read the same crossing: within the grid's step.
    assert abs(b["value"] - headline["phi_iso"]["value"]) < 0.04
    assert headline["phi_iso_bisected_w0.05"]["omega"] == 0.05


def test_bisection_widens_a_bracket_that_does_not_straddle(first):
    tmp, _ = first
    # A sweep file whose phase diagram puts the crossing one grid interval too high (phi_th in
    # (0.82, 0.86)): the daemon's probes at 0.82 and 0.86 are both solid, so the bracket widens to
    # (0.78, 0.86).
    folder = tmp / "widen"
    folder.mkdir()
    rec = json.loads((tmp / "data" / "main_s1_k0_w0.1_nc1_mu1.json").read_text())
    for t in rec["phase_diagram"]["thresholds"]:
        if abs(t["gamma0_initial"] - 1e-3) < 1e-12:
            t["phi_th"] = 0.83
    (folder / "main_s1_k0_w0.1_nc1_mu1.json").write_text(json.dumps(rec))
    p = run(BISECT, "--data", str(folder), "--group", "main", "--gamma0", "1e-3", "--resolution", "2e-3",
            "--db", str(tmp / "a.db"), cwd=tmp)
    assert "does not straddle" in p.stderr
    with open(folder / "bisections" / "main_g0.001_s1.json") as f:
        out = json.load(f)
    with open(tmp / "data" / "bisections" / "main_g0.001_s1.json") as f:
        right = json.load(f)
    for t, u in zip(out["thetas"], right["thetas"]):
        assert t["grid_bracket"] == [0.82, 0.86] and t["start_bracket"] == [0.78, 0.86] and "failure" not in t
        assert t["lo"] <= u["value"] <= t["hi"]  # the same crossing as from the right bracket


def test_loop_rate_reruns_the_committed_fragile_point_to_the_bit(first):
    """loop_rate.py (Fig. 5 against omega) on another daemon: the rerun at the campaign's own omega
    is the committed point, bit for bit, and every omega gets its loop's plateau statistics."""
    tmp, _ = first
    out = tmp / "data" / "loop_rate" / "loop_rate_s1.json"
    run(LOOP_RATE, "--db", str(tmp / "l.db"), "--data", str(tmp / "data"), "--seed", "1", "--omegas", "0.1,0.05",
        "--plateau", "0.02", "0.08", "--out", str(out), "--figure", str(tmp / "loop_rate.png"), cwd=tmp)
    data = json.loads(out.read_text())
    assert data["committed_point"] is not None and [r["omega"] for r in data["runs"]] == [0.1, 0.05]
    same, slower = data["runs"]
    assert same["same_bits_as_committed"] is True and "same_bits_as_committed" not in slower
    assert slower["steps"] == 2 * same["steps"]  # half the rate: twice the steps per cycle
    for r in data["runs"]:
        assert r["plateau_samples"] > 0 and 0 < r["plateau_median_abs_sigma"] <= r["peak_abs_sigma"]
        assert math.isclose(r["plateau_over_rate"], r["plateau_median_abs_sigma"] / (data["gamma0_initial"] * r["omega"]))
    assert (tmp / "loop_rate.png").stat().st_size > 0
    table = run(LOOP_RATE, "summary", str(out), "--figure", str(tmp / "loop_rate_summary.png"), cwd=tmp).stdout
    assert len(table.splitlines()) == 3 and (tmp / "loop_rate_summary.png").stat().st_size > 0  # header + 2 omegas
    # figures.py finds the runs in the campaign folder: the figure and one headline number per omega.
    run(FIGURES, "--data", str(tmp / "data"), "--out", str(tmp / "with_rate"), cwd=tmp)
    got = json.loads((tmp / "with_rate" / "paper_numbers.json").read_text())
    assert (tmp / "with_rate" / "fig05_rate.png").exists()
    for w, r in zip(("0.1", "0.05"), data["runs"]):
        entry = got[f"fig05_plateau_over_peak_w{w}"]
        assert HEADLINE_FIELDS <= set(entry) and entry["seeds"] == [1] and entry["value"] == r["plateau_over_peak"]


def test_a_rerun_elsewhere_runs_only_what_the_data_lack(first):
    tmp, _ = first
    # One seed's files as a run of that seed alone writes them (--seeds 2): its mode lists only that
    # seed. The folder still has one mode, and nothing of it runs again.
    for path in glob.glob(str(tmp / "data" / "*_s2_*.json")):
        rec = json.loads(open(path).read())
        rec["mode"].update(seeds=[2], extra_theta_seeds=[2])
        open(path, "w").write(json.dumps(rec))
    # Another machine: a fresh database, the same committed data. Nothing runs.
    again = tiny(tmp, "b.db", "again")
    assert again["particle_steps_this_run"] == 0
    # A sweep exported by another engine version, or incomplete, or by another mode runs again (only those).
    path = tmp / "data" / "theta_s1_k0_w0.1_nc1_mu1.json"
    rec = json.loads(path.read_text())
    rec["provenance"]["engine_version"] = "0.0.0-old"
    path.write_text(json.dumps(rec))
    path2 = tmp / "data" / "nc_s2_k2_w0.1_nc2_mu1.json"
    rec2 = json.loads(path2.read_text())
    rec2["complete"] = False
    path2.write_text(json.dumps(rec2))
    path3 = tmp / "data" / "mu_s1_k0.1_w0.1_nc1_mu0.1.json"
    rec3 = json.loads(path3.read_text())
    rec3["mode"]["max_cycles_probe"] = 0  # exported by a plan with other probe settings
    path3.write_text(json.dumps(rec3))
    before = records(tmp / "data")
    third = tiny(tmp, "c.db", "third")
    after = records(tmp / "data")
    rerun = {k for k in after if after[k]["provenance"]["exported"] != before[k]["provenance"]["exported"]
             or after[k]["provenance"]["sweep_job_id"] != before[k]["provenance"]["sweep_job_id"]}
    assert rerun == {path.name, path2.name, path3.name}
    assert after[path.name]["provenance"]["engine_version"] != "0.0.0-old" and after[path2.name]["complete"]
    assert third["particle_steps_this_run"] > 0


COMMITTED = os.path.join(HERE, "..", "..", "docs", "data", "campaign")


@pytest.mark.parametrize("folder", sorted(glob.glob(os.path.join(COMMITTED, "*", ""))) or
                         [pytest.param(None, marks=pytest.mark.skip(reason="no committed campaign data yet"))])
def test_committed_campaign_data_redraw(folder, tmp_path):
    """Every committed campaign folder redraws without a daemon; the campaign's own folder gives
    back the committed docs/data/paper_numbers.json."""
    run(FIGURES, "--data", folder, "--out", str(tmp_path), cwd=tmp_path)
    with open(tmp_path / "paper_numbers.json") as f:
        got = json.load(f)
    assert got and all(HEADLINE_FIELDS <= set(v) for v in got.values())
    committed = os.path.join(COMMITTED, "..", "paper_numbers.json")
    if os.path.basename(os.path.normpath(folder)) == "campaign" and os.path.exists(committed):
        with open(committed) as f:
            assert got == json.load(f)


def test_bisected_crossings_keep_theta_apart_except_for_phi_iso(tmp_path):
    """phi_iso is theta-free (each seed's thetas averaged); at a larger amplitude each theta is its
    own crossing, and phi_SJ is the largest amplitude at theta = 0 only (the paper's App. B), from
    the sj or the large group alike (the same deduplicated probes)."""
    sys.path.insert(0, HERE)
    import campaign_data as cd
    mode = {"gammas": [1e-3, 0.1, 1.0], "large_gammas": [2.0, 4.0]}
    (tmp_path / "bisections").mkdir()

    def record(group, gamma0, seed, values):
        rec = {"format": cd.BISECTION_FORMAT, "group": group, "gamma0_initial": gamma0, "seed": seed, "n": 64,
               "engine_version": "test", "oscillation": {"omega": 0.1, "cycles_initial": 1},
               "preparation": {"dphi": 1e-3},
               "thetas": [{"theta": th, "value": v, "midpoint": v, "lo": v - 1e-3, "hi": v + 1e-3, "probes": []}
                          for th, v in values.items()]}
        with open(cd.bisection_path(str(tmp_path), group, gamma0, seed), "w") as f:
            json.dump(rec, f)

    for s in (1, 2):
        record("main", 1e-3, s, {0.0: 0.82 + s * 1e-3, math.pi / 2: 0.84 + s * 1e-3})
        record("large", 4.0, s, {0.0: 0.79, math.pi / 2: 0.80})
        record("main", 1.0, s, {0.0: 0.785, math.pi / 2: 0.795})
    record("sj", 4.0, 1, {0.0: 0.79})  # one seed only: the large group's two seeds win
    got = cd.bisection_numbers(str(tmp_path), mode)
    assert set(got) == {"phi_iso_bisected", "phi_sj_bisected", "phi_th_g4_thetapi2_bisected",
                        "phi_th_g1_theta0_bisected", "phi_th_g1_thetapi2_bisected"}
    assert got["phi_iso_bisected"]["value"] == pytest.approx(0.8315) and got["phi_iso_bisected"]["seeds"] == [1, 2]
    assert got["phi_sj_bisected"]["value"] == pytest.approx(0.79) and got["phi_sj_bisected"]["seeds"] == [1, 2]
    assert got["phi_sj_bisected"]["paper"] == 0.795 and got["phi_th_g4_thetapi2_bisected"]["value"] == pytest.approx(0.80)
    assert got["phi_th_g1_thetapi2_bisected"]["thetas"] == [math.pi / 2]


def test_a_driver_outlives_a_daemon_that_stops_answering_for_a_while():
    """A long campaign's driver polls its jobs for hours; a daemon restarted meanwhile, or too busy
    to answer one call in time, must not end it (the jobs go on in the daemon's database). Any
    other error still ends it at once."""
    sys.path.insert(0, HERE)
    import sj_common  # puts the client on the path

    import shearjam

    class Flaky:
        calls = 0

        def get_job(self, i):
            Flaky.calls += 1
            if Flaky.calls <= 3:
                raise shearjam.ShearjamError("no answer", code="DEADLINE_EXCEEDED" if Flaky.calls % 2 else "UNAVAILABLE")
            return {"id": i, "state": "SUCCEEDED", "progress": {"fraction": 1.0}}

    jobs = sj_common.wait_jobs(Flaky(), [7, 8], "test", poll=0, retry_pause=0)
    assert sorted(jobs) == [7, 8] and all(j["state"] == "SUCCEEDED" for j in jobs.values())

    class Gone:
        def get_job(self, i):
            raise shearjam.NotFound(f"no job {i}")

    with pytest.raises(shearjam.NotFound):
        sj_common.poll_jobs(Gone(), [7], "test", pause=0)

    class Down:
        def get_job(self, i):
            raise shearjam.ServerUnavailable("connection refused")

    with pytest.raises(shearjam.ServerUnavailable):  # past its patience it gives up
        sj_common.poll_jobs(Down(), [7], "test", patience=0.0, pause=0)
