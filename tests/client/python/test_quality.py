"""The quality of a modulus in the Python client (docs/MODEL.md §8, "Quality of a modulus"):
every result carries drift, noise floors and flags; results_array has them as columns; tau/P is
NaN where P is below its noise floor; the plots draw below-noise values as bounds."""

import math

import numpy as np

from shearjam import plot
from test_plot import _assert_png


def test_results_carry_quality_and_arrays_have_flag_columns(client, sweep):
    rows = client.results(sweep_id=sweep["id"], include_cycles=True)
    assert len(rows) == 8
    for r in rows:
        q = r["quality"]
        assert q is not None, r["job_id"]
        assert q["noise_floor"] >= 0 and q["pressure_noise_floor"] >= 0
        # One probe cycle in this sweep: no drift, nothing to call unconverged.
        assert q["drift_storage"] is None and q["drift_loss"] is None and not q["unconverged"]
        assert q["noise_floor"] == 3 * r["cycles"][-1]["noise"]
        assert q["storage_below_noise"] == (not r["storage_modulus"] > q["noise_floor"])
        assert (r["stress_anisotropy"] is None) == q["pressure_below_noise"]
    cols = client.results_array(sweep_id=sweep["id"])
    assert cols["quality_storage_below_noise"].dtype == bool
    assert cols["quality_noise_floor"].dtype == float
    assert np.all(np.isnan(cols["quality_drift_storage"]))
    assert np.array_equal(np.isnan(cols["stress_anisotropy"]), cols["quality_pressure_below_noise"])
    # This sweep has one probe cycle, right after the switch at omega = 0.1: it carries the
    # switch's transient, whose noise (and G', up to |G'| ~ 5 here) dwarfs that of the initial
    # cycles, so the floor flags those numbers instead of passing them on.
    for r in rows:
        assert r["cycles"][-1]["noise"] > r["cycles"][0]["noise"]
    d = client.phase_diagram(sweep["id"])
    for l in d["labels"]:
        assert isinstance(l["storage_modulus_zero_below_noise"], bool) and isinstance(l["unconverged"], bool)


def test_more_probe_cycles_on_request(client, sweep):
    prep = next(j for j in client.list_jobs(parent_id=sweep["id"]) if j["kind"] == "PREPARATION")
    job = client.submit_oscillation(preparation=(prep["id"], 0.84), gamma0_initial=0.02, omega=0.1,
                                    cycles_initial=1, cycles_probe=2, samples_per_cycle=0,
                                    drift_tolerance=1e-12, max_cycles_probe=3)
    done = client.wait(job["id"], timeout=90)
    assert done["state"] == "SUCCEEDED", done.get("error")
    r = client.results(phi=0.84, gamma0_initial=0.02, include_cycles=True)
    r = next(x for x in r if x["job_id"] == job["id"])
    assert len(r["cycles"]) == 1 + 3
    assert r["quality"]["unconverged"] and r["quality"]["drift_storage"] is not None


def test_plots_draw_below_noise_values_as_bounds(tmp_path):
    recs = []
    for phi in (0.80, 0.84):
        for g0 in (0.01, 0.1, 1.0):
            noisy = phi < 0.82
            recs.append({"phi": phi, "gamma0_initial": g0, "theta": 0.0, "omega": 0.01,
                         "storage_modulus": -2e-4 if noisy else 0.05, "viscosity": 0.02 if noisy else 0.5,
                         "quality": {"noise_floor": 6e-4, "storage_below_noise": noisy,
                                     "loss_below_noise": noisy}})
    _assert_png(plot.plot_moduli_vs_amplitude(recs, tmp_path / "moduli.png", theta=0.0, n=256))
    th = [k * math.pi / 4 for k in range(8)]
    recs = [{"phi": 0.82, "gamma0_initial": 0.12, "theta": t, "storage_modulus": 1e-3 * math.cos(t) ** 2,
             "quality": {"noise_floor": 3e-4, "storage_below_noise": math.cos(t) ** 2 < 0.3}} for t in th]
    _assert_png(plot.plot_modulus_vs_theta(recs, tmp_path / "theta.png", phi=0.82))
    labels = [{"phi": 0.80, "gamma0_initial": 0.1, "phase": "UJ", "unconverged": True},
              {"phi": 0.84, "gamma0_initial": 0.1, "phase": "J", "unconverged": False}]
    _assert_png(plot.plot_phase_diagram(labels, tmp_path / "phase.png", n=256), min_bytes=4000)
