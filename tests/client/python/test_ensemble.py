"""Seeds as an axis in the Python client (docs/MODEL.md §10): submit_sweep(seeds=...), ensemble(),
results_array(..., ensemble=True), the phase diagram over the seeds, plots with error bars, and
bad seed lists refused naming the field."""

import math

import numpy as np
import pytest

import shearjam
from shearjam import plot
from test_plot import _assert_png

OSC = dict(omega=0.1, gamma0_probe=1e-3, cycles_initial=1, cycles_probe=2, samples_per_cycle=0)


@pytest.fixture(scope="module")
def ensemble_sweep(client):
    job = client.submit_sweep(64, phis=[0.76, 0.88], gamma0_initials=[0.01], thetas=[0.0], seeds=[3, 1, 2],
                              dphi=5e-3, **OSC)
    return client.wait(job["id"], timeout=120)


def test_ensemble_rows_are_means_over_the_seeds(client, ensemble_sweep):
    sid = ensemble_sweep["id"]
    assert ensemble_sweep["spec"]["sweep"]["seeds"]["values"] == [1, 2, 3]
    per_seed = client.results(sweep_id=sid)
    assert sorted({r["seed"] for r in per_seed}) == [1, 2, 3]
    e = client.ensemble(sid)
    assert e["seeds"] == [1, 2, 3] and e["points_finished"] == e["points_total"] == 6
    for row in e["rows"]:
        g = [r["storage_modulus"] for r in per_seed if r["phi"] == row["phi"]]
        assert row["seeds"] == [1, 2, 3] and row["storage_modulus"]["count"] == 3
        assert row["storage_modulus"]["mean"] == pytest.approx(np.mean(g), rel=1e-12, abs=1e-300)
        assert row["storage_modulus"]["standard_error"] == pytest.approx(np.std(g, ddof=1) / math.sqrt(3), rel=1e-9)

    cols = client.results_array(sweep_id=sid, ensemble=True)
    assert list(cols["phi"]) == [0.76, 0.88]
    assert cols["storage_modulus_mean"].dtype == float and cols["storage_modulus_count"].tolist() == [3, 3]
    assert cols["seeds"][0] == (1, 2, 3)
    # The dilute density is at noise level for every seed, the dense one for none.
    assert cols["storage_below_noise"].tolist() == [3, 0]
    with pytest.raises(ValueError, match="sweep_id"):
        client.results_array(ensemble=True, phi=0.76)

    d = client.phase_diagram(sid)
    assert d["seeds"] == [1, 2, 3] and d["thetas"] == [0.0]
    assert [c["text"] for c in d["cells"]] == ["UJ 3/3", "J 3/3"]
    assert d["phi_iso"]["count"] == 3 and 0.76 < d["phi_iso"]["value"] <= 0.88
    assert d["phi_iso"]["error"] >= d["phi_iso"]["grid_error"] > 0


def test_ensemble_plots_have_error_bars(client, ensemble_sweep, tmp_path):
    rows = client.ensemble(ensemble_sweep["id"])["rows"]
    out = plot.plot_moduli_vs_amplitude(rows, tmp_path / "ens.png")
    _assert_png(out)
    d = client.phase_diagram(ensemble_sweep["id"])
    _assert_png(plot.plot_phase_diagram(d["cells"], tmp_path / "phase.png"))
    # The daemon's cells carry the counts that plot_phase_fractions splits each cell by.
    assert all(c["jammed"] + c["shear_jammed"] + c["fragile"] + c["unjammed"] == c["seeds"] == 3 for c in d["cells"])
    _assert_png(plot.plot_phase_fractions(d["cells"], tmp_path / "fractions.png"), min_bytes=4000)


def test_error_bars_are_drawn_from_standard_errors(tmp_path):
    # Synthetic rows: the plot draws one error bar collection per curve with errors.
    rows = [{"phi": 0.84, "gamma0_initial": g, "theta": 0.0, "omega": 0.1, "noise_floor": 1e-5,
             "storage_below_noise": 0, "loss_below_noise": 0,
             "storage_modulus": {"mean": 0.1 * g, "standard_error": 0.01 * g, "count": 3},
             "viscosity": {"mean": 1.0, "standard_error": 0.1, "count": 3}} for g in (0.01, 0.1, 1.0)]
    _assert_png(plot.plot_moduli_vs_amplitude(rows, tmp_path / "synthetic.png"))
    _assert_png(plot.plot_modulus_vs_theta(rows, tmp_path / "theta.png"))


@pytest.mark.parametrize("seeds, field", [([], "seeds.values"), ([1, 2, 1], "seeds.values[2]")])
def test_bad_seed_lists_are_refused(client, seeds, field):
    before = len(client.list_jobs())
    with pytest.raises(shearjam.InvalidArgument) as e:
        client.submit_sweep(64, phis=[0.8], gamma0_initials=[0.01], seeds=seeds, **OSC)
    assert field in e.value.details
    assert len(client.list_jobs()) == before


def test_bisection_from_python(client):
    prep = client.submit_preparation(64, [0.76, 0.88], dphi=5e-3)
    client.wait(prep["id"], timeout=120)
    r = client.bisect(prep["id"], "PHI_TH", 0.76, 0.88, resolution=0.02, gamma0_initial=0.01, timeout=120, **OSC)
    assert r["done"] and r["hi"] - r["lo"] <= 0.02 + 1e-12
    assert r["lo"] <= r["value"] <= r["hi"]
    assert r["probes_needed"] == 5 and r["grid_points"] == 7
    assert not r["probes"][0]["above"] and r["probes"][1]["above"]
    with pytest.raises(shearjam.InvalidArgument) as e:
        client.bisect(prep["id"], "PHI_TH", 0.76, 0.88, resolution=1e-4, gamma0_initial=0.01, **OSC)
    assert "resolution" in e.value.details and "dphi" in e.value.details


def test_follow_phase_diagram_yields_growing_diagrams_until_the_sweep_ends(client):
    job = client.submit_sweep(64, phis=[0.76, 0.88], gamma0_initials=[0.01, 0.02], thetas=[0.0], seeds=[5, 6],
                              dphi=5e-3, **OSC)
    seen = list(client.follow_phase_diagram(job["id"], timeout=180))
    assert seen, "at least the final diagram"
    finished = [d["points_finished"] for d in seen]
    assert finished == sorted(finished)
    last = seen[-1]
    assert last["points_finished"] == last["points_total"] == 8
    assert client.get_job(job["id"])["state"] == "SUCCEEDED"
    assert [c["seeds"] for c in last["cells"]] == [2, 2, 2, 2]
