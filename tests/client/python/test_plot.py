"""shearjam.plot on synthetic data: every figure is written, is a real PNG of the expected size,
and actually contains drawn content (not a blank canvas)."""

import math
import os

import numpy as np
import pytest
from matplotlib.image import imread

from shearjam import plot


def _assert_png(path, min_bytes=8000):
    assert os.path.exists(path), path
    with open(path, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert os.path.getsize(path) > min_bytes
    img = imread(path)
    assert img.shape[0] >= 300 and img.shape[1] >= 300
    # A blank figure is one colour; a drawn one has many distinct pixel values.
    rgb = (img[..., :3] * 255).astype(np.uint8).reshape(-1, 3)
    distinct = np.unique(rgb, axis=0)
    assert len(distinct) > 50, f"{path}: only {len(distinct)} colours, figure looks empty"
    return img


def _loop_samples(cycles=3, per_cycle=64, gamma0=0.2):
    seq = 0
    for c in range(cycles):
        for k in range(per_cycle):
            ph = 2 * math.pi * k / per_cycle
            g = gamma0 * (1 - math.cos(ph))
            yield {"seq": seq, "cycle": c, "gamma": g, "shear_stress": 0.01 * math.sin(ph + 0.3) * (1 + c)}
            seq += 1


def test_live_loop_redraws_while_consuming_and_saves(tmp_path):
    path = tmp_path / "loop.png"
    seen = []
    view = plot.live_loop(_loop_samples(), path, redraw_every=32, n=64,
                          on_redraw=lambda fig: seen.append(os.path.exists(path)))
    assert view.count == 3 * 64
    # A redraw every 32 samples plus the final one: the figure was live, not drawn once at the end.
    assert view.redraws >= 3 * 64 // 32
    assert all(seen)  # the PNG already existed during streaming (live file)
    _assert_png(str(path))


def test_live_loop_rejects_empty_stream(tmp_path):
    with pytest.raises(ValueError, match="empty"):
        plot.live_loop(iter(()), tmp_path / "x.png")


def test_moduli_vs_amplitude(tmp_path):
    recs = []
    for phi in (0.80, 0.82, 0.84):
        for g0 in (0.01, 0.03, 0.1, 0.3, 1.0):
            gp = 0.0 if (phi < 0.82 and g0 < 0.1) else 1e-3 * (phi - 0.79) * 100 * g0 ** 0.3
            recs.append({"phi": phi, "gamma0_initial": g0, "theta": 0.0, "storage_modulus": gp,
                         "viscosity": 1e-4 if gp == 0 else 0.05})
            recs.append({"phi": phi, "gamma0_initial": g0, "theta": math.pi / 2, "storage_modulus": 7.0,
                         "viscosity": 7.0})
    p = plot.plot_moduli_vs_amplitude(recs, tmp_path / "moduli.png", theta=0.0, n=128)
    _assert_png(p)
    with pytest.raises(ValueError, match="theta"):
        plot.plot_moduli_vs_amplitude(recs, tmp_path / "none.png", theta=1.0)


def test_moduli_vs_amplitude_marks_what_a_log_axis_cannot_show(tmp_path):
    """issue 11.6: a negative G' or eta is drawn at its magnitude as an open square, and counted in
    the legend; an exact zero is counted in a note. Nothing is dropped without a word."""
    from matplotlib.figure import Figure
    ax = Figure().add_subplot()
    x, y = np.array([0.01, 0.1, 1.0]), np.array([-2e-4, 0.0, 3e-3])
    assert plot._mark_nonpositive(ax, x, y, "k") == (1, 1)
    (line,) = ax.get_lines()
    assert list(line.get_xdata()) == [0.01] and list(line.get_ydata()) == [2e-4] and line.get_markerfacecolor() == "none"
    plot._note_nonpositive(ax, "G′", 1, 1)
    assert any("< 0" in (l.get_label() or "") for l in ax.get_lines())
    assert any("= 0 not drawn" in t.get_text() for t in ax.texts)
    recs = [{"phi": 0.8, "gamma0_initial": g, "theta": 0.0, "storage_modulus": v, "viscosity": -v}
            for g, v in ((0.01, -1e-4), (0.1, 2e-3), (1.0, 0.0))]
    _assert_png(plot.plot_moduli_vs_amplitude(recs, tmp_path / "neg.png", theta=0.0, n=64))


def test_modulus_vs_theta(tmp_path):
    th = np.linspace(0, 2 * math.pi, 9)
    recs = [{"phi": 0.82, "gamma0_initial": 0.12, "theta": t, "storage_modulus": 1e-3 * math.cos(t) ** 2}
            for t in th]
    _assert_png(plot.plot_modulus_vs_theta(recs, tmp_path / "theta.png", phi=0.82))


def test_phase_diagram_markers_and_dst_lines(tmp_path):
    labels, dst = [], []
    for phi in (0.79, 0.80, 0.81, 0.82, 0.83):
        for g0 in (0.01, 0.1, 1.0):
            ph = "J" if phi > 0.821 else ("UJ" if g0 < 0.1 else ("F" if g0 < 1 else "SJ"))
            labels.append({"phi": phi, "gamma0_initial": g0, "phase": ph})
        for th in (0.0, math.pi / 4, math.pi / 2):
            dst.append({"phi": phi, "theta": th, "gamma_dst": 0.1 + th / 10 if phi < 0.821 else None})
    p = plot.plot_phase_diagram(labels, tmp_path / "phase.png", dst=dst, n=128)
    _assert_png(p)
    with pytest.raises(ValueError, match="unknown phase"):
        plot.plot_phase_diagram([{"phi": 0.8, "gamma0_initial": 0.1, "phase": "XX"}], tmp_path / "bad.png")


def test_phase_fractions_count_the_seeds_of_each_cell(tmp_path):
    # Three seeds that agree except at (0.82, 0.1), where one seed is fragile and two are jammed,
    # and one seed that lacks the densest cell.
    labels = {}
    for s in (1, 2, 3):
        labels[s] = [{"phi": phi, "gamma0_initial": g0,
                      "phase": "J" if phi > 0.821 or (phi == 0.82 and g0 == 0.1 and s != 3)
                      else ("F" if phi == 0.82 and g0 == 0.1 else "UJ")}
                     for phi in (0.80, 0.82, 0.84) for g0 in (0.01, 0.1) if not (s == 3 and phi == 0.84)]
    cells = plot.phase_cells(labels)
    by_key = {(c["phi"], c["gamma0_initial"]): c for c in cells}
    assert len(cells) == 6
    assert (by_key[(0.82, 0.1)]["jammed"], by_key[(0.82, 0.1)]["fragile"], by_key[(0.82, 0.1)]["seeds"]) == (2, 1, 3)
    assert by_key[(0.84, 0.01)]["seeds"] == 2 and by_key[(0.80, 0.01)]["unjammed"] == 3
    dst = [{"phi": phi, "theta": 0.0, "gamma_dst": 0.05 * s} for phi in (0.80, 0.82) for s in (1, 2, 3)]
    img = _assert_png(plot.plot_phase_fractions(cells, tmp_path / "fractions.png", dst=dst, n=1000), min_bytes=4000)
    rgb = (img[..., :3] * 255).astype(int).reshape(-1, 3)
    for name in ("tab:blue", "tab:orange", "tab:gray"):  # J, F and UJ cells are all drawn
        want = (np.array(plot.colors.to_rgb(name)) * 255).astype(int)
        assert (np.abs(rgb - want).max(axis=1) <= 2).sum() > 100, name
    with pytest.raises(ValueError, match="unknown phase"):
        plot.phase_cells({1: [{"phi": 0.8, "gamma0_initial": 0.1, "phase": "XX"}]})


def test_force_chains_contacts_follow_overlaps(tmp_path):
    rng = np.random.default_rng(3)
    n, box = 200, 14.0
    pos = rng.uniform(0, box, size=(n, 2))
    d = np.where(np.arange(n) % 2 == 0, 1.0, 1 / 1.4)
    c = plot.contacts_from_positions(pos, d, box, gamma=0.3)
    # Brute-force check of the Lees–Edwards minimum image against explicit images.
    for a, b, f in zip(c["i"][:20], c["j"][:20], c["force"][:20]):
        best = min(math.hypot(pos[a, 0] - pos[b, 0] - kx * box - ky * 0.3 * box, pos[a, 1] - pos[b, 1] - ky * box)
                   for kx in (-2, -1, 0, 1, 2) for ky in (-1, 0, 1))
        assert f == pytest.approx(0.5 * (d[a] + d[b]) - best)
    assert len(c["i"]) > 10 and np.all(c["force"] > 0)
    _assert_png(plot.plot_force_chains(pos, d, box, tmp_path / "chains.png", contacts=c, gamma=0.3))


def test_min_image_across_sheared_boundary():
    # A particle just above the top and one just below the bottom, offset by the strain.
    dx, dy = plot.min_image(np.array([0.3 + 0.5 * 10]), np.array([9.9]), 10.0, gamma=0.5)
    assert dy[0] == pytest.approx(-0.1)
    assert dx[0] == pytest.approx(0.3)
