"""Plots of shearjam results, each saved as a PNG.

Inputs are plain Python: dicts, lists of dicts and numpy arrays (what `shearjam.Client`
returns), so every function can be driven by synthetic data in tests. Figures are built on
matplotlib's object API with the Agg canvas (no pyplot, no display, no global state), so the
functions are safe in scripts, threads and headless machines.

Figures follow Otsuki & Hayakawa, PRE 101, 032905 (2020): Fig. 4/5 (G' vs gamma0_I, G' vs
theta), Fig. 7/8 (G' and eta vs gamma0_I for several phi), Fig. 9 (phase diagram with
circles/triangles/squares/crosses for J/SJ/F/UJ and gamma_DST lines per theta) and Fig. 3
(force chains: line colour and width follow |F|).
"""

from __future__ import annotations

import math
import os
from collections import defaultdict
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib import colormaps, colors

# The paper's thresholds (SPEC §1): solid/liquid on G', DST on eta.
G_TH = 1e-4
ETA_TH = 1e-3

# Fig. 9 of the paper: circles, triangles, squares and crosses for J, SJ, F and UJ.
PHASE_MARKERS = {"J": "o", "SJ": "^", "F": "s", "UJ": "x"}
PHASE_COLORS = {"J": "tab:blue", "SJ": "tab:green", "F": "tab:orange", "UJ": "tab:gray"}
PHASE_NAMES = {"J": "jammed (J)", "SJ": "shear jammed (SJ)", "F": "fragile (F)", "UJ": "unjammed (UJ)"}


def _field(obj: Any, name: str, default: Any = None) -> Any:
    """Reads `name` from a dict or an object with attributes (e.g. a protobuf message)."""
    if isinstance(obj, Mapping):
        return obj.get(name, default)
    return getattr(obj, name, default)


def _new_figure(width: float = 6.4, height: float = 4.8) -> Figure:
    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | os.PathLike) -> str:
    path = os.fspath(path)
    parent = os.path.dirname(path)
    if parent:
        os.makedirs(parent, exist_ok=True)
    # Write to a temporary file and rename, so a viewer watching a live PNG never sees half a file.
    tmp = path + ".tmp.png"
    fig.savefig(tmp, format="png")
    os.replace(tmp, path)
    return path


def theta_label(theta: float) -> str:
    """theta as a multiple of pi: 0, pi/4, pi/2, 3pi/4 ..."""
    q = theta / math.pi
    for den in (1, 2, 3, 4, 6, 8):
        num = round(q * den)
        if abs(q * den - num) < 1e-6:
            if num == 0:
                return "0"
            g = math.gcd(num, den)
            num, den = num // g, den // g
            head = "π" if num == 1 else ("-π" if num == -1 else f"{num}π")
            return head if den == 1 else f"{head}/{den}"
    return f"{theta:.3g}"


def _title(text: str, n: int | None) -> str:
    # SPEC §8: report the N used beside every figure (finite-size effects shift the points).
    return f"{text} (N = {n})" if n else text


# ---------------------------------------------------------------- stress-strain loop

class LiveLoop:
    """A σ(γ) loop that redraws as samples arrive.

    Feed it samples (dicts or messages with `gamma`, `shear_stress` and `cycle`) via `add()`;
    every `redraw_every` samples the figure is updated and, if `live_path` is set, rewritten
    so that an image viewer that reloads the file shows the loop growing. `on_redraw(fig)` is
    called after each redraw for callers that display the figure elsewhere (e.g. a notebook).
    Each cycle gets its own colour; the last `max_cycles` cycles are kept.
    """

    def __init__(self, title: str = "stress–strain loop", n: int | None = None,
                 redraw_every: int = 64, live_path: str | os.PathLike | None = None,
                 on_redraw: Callable[[Figure], None] | None = None, max_cycles: int = 40):
        self.fig = _new_figure()
        self.ax = self.fig.add_subplot(1, 1, 1)
        self.ax.set_xlabel("strain γ")
        self.ax.set_ylabel("shear stress σ  [k_n]")
        self.ax.set_title(_title(title, n))
        self.ax.axhline(0.0, color="0.8", lw=0.8, zorder=0)
        self.redraw_every = max(1, int(redraw_every))
        self.live_path = live_path
        self.on_redraw = on_redraw
        self.max_cycles = max_cycles
        self._lines: dict[int, Any] = {}
        self._data: dict[int, tuple[list[float], list[float]]] = defaultdict(lambda: ([], []))
        self._since_redraw = 0
        self.count = 0
        self.redraws = 0

    def add(self, sample: Any) -> None:
        cycle = int(_field(sample, "cycle", 0))
        gammas, sigmas = self._data[cycle]
        gammas.append(float(_field(sample, "gamma")))
        sigmas.append(float(_field(sample, "shear_stress")))
        self.count += 1
        self._since_redraw += 1
        if self._since_redraw >= self.redraw_every:
            self.redraw()

    def redraw(self) -> None:
        self._since_redraw = 0
        cycles = sorted(self._data)
        for old in cycles[:-self.max_cycles]:
            del self._data[old]
            line = self._lines.pop(old, None)
            if line is not None:
                line.remove()
        cycles = sorted(self._data)
        cmap = colormaps["viridis"]
        span = max(1, cycles[-1] - cycles[0]) if cycles else 1
        for c in cycles:
            g, s = self._data[c]
            color = cmap((c - cycles[0]) / span)
            if c not in self._lines:
                (self._lines[c],) = self.ax.plot(g, s, lw=1.0, color=color, label=f"cycle {c}")
            else:
                self._lines[c].set_data(g, s)
                self._lines[c].set_color(color)
        self.ax.relim()
        self.ax.autoscale_view()
        if len(cycles) <= 10 and cycles:
            self.ax.legend(loc="upper left", fontsize="small")
        self.fig.canvas.draw()
        self.redraws += 1
        if self.live_path is not None:
            _save(self.fig, self.live_path)
        if self.on_redraw is not None:
            self.on_redraw(self.fig)

    def save(self, path: str | os.PathLike) -> str:
        self.redraw()
        return _save(self.fig, path)


def live_loop(samples: Iterable[Any], path: str | os.PathLike, *, title: str = "stress–strain loop",
              n: int | None = None, redraw_every: int = 64, live: bool = True,
              on_redraw: Callable[[Figure], None] | None = None, max_cycles: int = 40) -> LiveLoop:
    """Consumes an iterator of loop samples (e.g. `Client.stream_loop(job)`), redrawing as they
    arrive (rewriting `path` on each redraw when `live`), and saves the final loop to `path`."""
    view = LiveLoop(title=title, n=n, redraw_every=redraw_every,
                    live_path=path if live else None, on_redraw=on_redraw, max_cycles=max_cycles)
    for s in samples:
        view.add(s)
    if view.count == 0:
        raise ValueError("live_loop: the sample stream was empty; nothing to plot")
    view.save(path)
    return view


# ---------------------------------------------------------------- moduli

def _group(records: Iterable[Any], key: Callable[[Any], Any]) -> dict[Any, list[Any]]:
    out: dict[Any, list[Any]] = defaultdict(list)
    for r in records:
        out[key(r)].append(r)
    return dict(sorted(out.items()))


def _positive(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Log axes cannot show G' <= 0 (an unjammed state): those points are left out of the curve;
    the threshold line tells the reader where "zero" lies."""
    keep = (y > 0) & (x > 0)
    return x[keep], y[keep]


def _value(r: Any, name: str) -> float:
    """A record's value: a number (one result) or the mean of an ensemble row's estimate
    ({"mean", "standard_error", "count"}, Client.ensemble()); NaN where there is none."""
    v = _field(r, name)
    if isinstance(v, Mapping):
        v = v.get("mean")
    return np.nan if v is None else float(v)


def _error(r: Any, name: str) -> float:
    """The standard error over seeds of an ensemble row's value (0 for one result or one seed)."""
    v = _field(r, name)
    if isinstance(v, Mapping) and v.get("standard_error") is not None:
        return float(v["standard_error"])
    return 0.0


def _noise(r: Any, flag: str, scale: float = 1.0) -> float | None:
    """The noise floor (times `scale`) of a record whose `flag` (storage_below_noise or
    loss_below_noise) is set, else None: such a value is drawn as an upper bound, not a number
    (docs/MODEL.md §8, "Quality of a modulus"). An ensemble row is below noise when every seed
    is (its flag counts the seeds, docs/MODEL.md §10)."""
    if isinstance(_field(r, "storage_modulus"), Mapping):
        count = (_field(r, "storage_modulus") or {}).get("count", 0)
        if count and int(_field(r, flag, 0)) == int(count):
            return float(_field(r, "noise_floor", 0.0)) * scale
        return None
    q = _field(r, "quality")
    if not q or not _field(q, flag, False):
        return None
    return float(_field(q, "noise_floor", 0.0)) * scale


def _split_noise(x: np.ndarray, y: np.ndarray, floors: list) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x, y) of the measured points and (x, floor) of the below-noise ones."""
    below = np.array([f is not None for f in floors], dtype=bool)
    fl = np.array([f if f is not None else np.nan for f in floors], dtype=float)
    return x[~below], y[~below], x[below], fl[below]


def _mark_nonpositive(ax, x: np.ndarray, y: np.ndarray, color) -> tuple[int, int]:
    """The points a log axis cannot show are marked, not dropped silently: a negative value as an
    open square at |value| (its magnitude, e.g. G' < 0 of a loose state), an exact zero is counted
    for the note. Returns (negatives marked, zeros not drawn)."""
    neg = (y < 0) & (x > 0)
    if neg.any():
        ax.plot(x[neg], -y[neg], ls="none", marker="s", mfc="none", mec=color, ms=7)
    return int(neg.sum()), int(((y == 0) & (x > 0)).sum())


def _note_nonpositive(ax, what: str, negatives: int, zeros: int) -> None:
    if negatives:
        ax.plot([], [], ls="none", marker="s", mfc="none", mec="k", ms=7, label=f"{what} < 0: |{what}| shown ({negatives})")
    if zeros:
        ax.text(0.02, 0.02, f"{zeros} point(s) with {what} = 0 not drawn", transform=ax.transAxes, fontsize="small")


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))


def plot_moduli_vs_amplitude(records: Iterable[Any], path: str | os.PathLike, *, theta: float | None = 0.0,
                             n: int | None = None, g_th: float = G_TH, eta_th: float = ETA_TH) -> str:
    """G' and eta against gamma0_I, one curve per phi, log axes (paper Figs. 7 and 8).

    `records`: dicts with phi, gamma0_initial, theta, storage_modulus, viscosity (one per
    oscillation result). Only records at `theta` are used (None: all, one curve per (phi, theta)).
    """
    recs = [r for r in records if theta is None or _close(float(_field(r, "theta", 0.0)), theta)]
    if not recs:
        raise ValueError(f"plot_moduli_vs_amplitude: no results at theta = {theta}")
    groups = _group(recs, lambda r: (float(_field(r, "phi")), float(_field(r, "theta", 0.0))))
    fig = _new_figure(11.0, 4.6)
    ax_g = fig.add_subplot(1, 2, 1)
    ax_e = fig.add_subplot(1, 2, 2)
    phis = sorted({k[0] for k in groups})
    thetas = sorted({k[1] for k in groups})
    styles = ["-", "--", ":", "-."]  # one line style per theta when several are drawn
    cmap = colormaps["plasma"]
    marked = {"g": [0, 0], "e": [0, 0]}
    for (phi, th), rs in groups.items():
        rs = sorted(rs, key=lambda r: float(_field(r, "gamma0_initial")))
        g0 = np.array([float(_field(r, "gamma0_initial")) for r in rs])
        gp = np.array([_value(r, "storage_modulus") for r in rs])
        eta = np.array([_value(r, "viscosity") for r in rs])
        color = cmap(0.85 * phis.index(phi) / max(1, len(phis) - 1))
        label = f"φ = {phi:.4g}" + ("" if theta is not None else f", θ = {theta_label(th)}")
        ls = styles[thetas.index(th) % len(styles)]
        # Below-noise values are drawn as open downward triangles at their noise floor.
        gx, gy, nx, ny = _split_noise(g0, gp, [_noise(r, "storage_below_noise") for r in rs])
        ax_g.plot(*_positive(gx, gy), marker="o", ls=ls, color=color, ms=4, label=label)
        ax_g.plot(*_positive(nx, ny), ls="none", marker="v", mfc="none", color=color, ms=5)
        omega = [float(_field(r, "omega", 1.0)) for r in rs]
        ex, ey, mx, my = _split_noise(g0, eta, [_noise(r, "loss_below_noise", 1.0 / w) for r, w in zip(rs, omega)])
        ax_e.plot(*_positive(ex, ey), marker="o", ls=ls, color=color, ms=4, label=label)
        ax_e.plot(*_positive(mx, my), ls="none", marker="v", mfc="none", color=color, ms=5)
        # Ensemble rows: error bars of one standard error over the seeds.
        for ax, name, y, floors in ((ax_g, "storage_modulus", gp, [_noise(r, "storage_below_noise") for r in rs]),
                                    (ax_e, "viscosity", eta, [_noise(r, "loss_below_noise") for r in rs])):
            err = np.array([_error(r, name) for r in rs])
            keep = (err > 0) & (y > 0) & np.array([f is None for f in floors], dtype=bool)
            if keep.any():
                ax.errorbar(g0[keep], y[keep], yerr=err[keep], fmt="none", ecolor=color, capsize=2, lw=0.8)
        # Measured values a log axis cannot show (G' or eta <= 0) are marked, not dropped.
        for key, ax, x, y in (("g", ax_g, gx, gy), ("e", ax_e, ex, ey)):
            neg, zero = _mark_nonpositive(ax, x, y, color)
            marked[key][0] += neg
            marked[key][1] += zero
    _note_nonpositive(ax_g, "G′", *marked["g"])
    _note_nonpositive(ax_e, "η", *marked["e"])
    ax_g.axhline(g_th, color="k", ls="--", lw=0.8, label=f"G_th = {g_th:g}")
    ax_e.axhline(eta_th, color="k", ls="--", lw=0.8, label=f"η_th = {eta_th:g}")
    if any(_noise(r, "storage_below_noise") is not None or _noise(r, "loss_below_noise") is not None for r in recs):
        for ax in (ax_g, ax_e):
            ax.plot([], [], ls="none", marker="v", mfc="none", color="gray", label="below noise (at its floor)")
    for ax, ylabel in ((ax_g, "storage modulus G′  [k_n]"), (ax_e, "viscosity η  [√(m0 kn)]")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("initial strain amplitude γ0_I")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize="small")
    suffix = "" if theta is None else f", θ = {theta_label(theta)}"
    fig.suptitle(_title(f"G′ and η against γ0_I{suffix}", n))
    fig.tight_layout()
    return _save(fig, path)


def plot_modulus_vs_theta(records: Iterable[Any], path: str | os.PathLike, *, phi: float | None = None,
                          gamma0_initial: float | None = None, n: int | None = None,
                          g_th: float = G_TH) -> str:
    """G' against theta (paper Fig. 5, inset), one curve per (phi, gamma0_I).

    `records`: dicts with phi, gamma0_initial, theta, storage_modulus. `phi` and
    `gamma0_initial` select one curve when given.
    """
    recs = [r for r in records
            if (phi is None or _close(float(_field(r, "phi")), phi))
            and (gamma0_initial is None or _close(float(_field(r, "gamma0_initial")), gamma0_initial))]
    if not recs:
        raise ValueError(f"plot_modulus_vs_theta: no results at phi = {phi}, gamma0_initial = {gamma0_initial}")
    groups = _group(recs, lambda r: (float(_field(r, "phi")), float(_field(r, "gamma0_initial"))))
    fig = _new_figure()
    ax = fig.add_subplot(1, 1, 1)
    for (ph, g0), rs in groups.items():
        rs = sorted(rs, key=lambda r: float(_field(r, "theta", 0.0)))
        th = np.array([float(_field(r, "theta", 0.0)) for r in rs])
        gp = np.array([_value(r, "storage_modulus") for r in rs])
        floors = [_noise(r, "storage_below_noise") for r in rs]
        tx, ty, nx, ny = _split_noise(th / math.pi, gp, floors)
        line, = ax.plot(tx, ty, "o-", ms=4, label=f"φ = {ph:.4g}, γ0_I = {g0:.3g}")
        err = np.array([_error(r, "storage_modulus") for r in rs])
        keep = (err > 0) & np.array([f is None for f in floors], dtype=bool)
        if keep.any():  # ensemble rows: one standard error over the seeds
            ax.errorbar(th[keep] / math.pi, gp[keep], yerr=err[keep], fmt="none", ecolor=line.get_color(), capsize=2)
        if len(nx):
            ax.plot(nx, ny, ls="none", marker="v", mfc="none", color=line.get_color(), ms=5,
                    label="below noise (at its floor)")
    ax.axhline(g_th, color="k", ls="--", lw=0.8, label=f"G_th = {g_th:g}")
    ax.set_xlabel("phase θ / π")
    ax.set_ylabel("storage modulus G′  [k_n]")
    ax.set_title(_title("G′ against θ", n))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    fig.tight_layout()
    return _save(fig, path)


# ---------------------------------------------------------------- phase diagram

def _dst_style(theta: float, others: list[float]) -> dict[str, Any]:
    # Fig. 9: thick black at theta = 0, thin blue at pi/4, thin red at pi/2; other thetas get a colormap.
    if _close(theta, 0.0):
        return {"color": "black", "lw": 2.5}
    if _close(theta, math.pi / 4):
        return {"color": "tab:blue", "lw": 1.2}
    if _close(theta, math.pi / 2):
        return {"color": "tab:red", "lw": 1.2}
    return {"color": colormaps["tab10"]((others.index(theta) + 3) % 10), "lw": 1.2}


def plot_phase_diagram(labels: Iterable[Any], path: str | os.PathLike, *, dst: Iterable[Any] = (),
                       n: int | None = None) -> str:
    """The phase diagram in the (phi, gamma0_I) plane (paper Fig. 9).

    `labels`: dicts with phi, gamma0_initial and phase ("J", "SJ", "F", "UJ"), optionally
    unconverged (marked with a dot).
    `dst`: dicts with phi, theta and gamma_dst (None/NaN/absent where eta never exceeds eta_th);
    drawn as one gamma_DST(phi) line per theta.
    """
    labels = list(labels)
    if not labels:
        raise ValueError("plot_phase_diagram: no phase labels to plot")
    fig = _new_figure(7.0, 5.2)
    ax = fig.add_subplot(1, 1, 1)
    by_phase = _group(labels, lambda r: str(_field(r, "phase")))
    for phase in ("J", "SJ", "F", "UJ"):
        rs = by_phase.pop(phase, [])
        if not rs:
            continue
        x = [float(_field(r, "phi")) for r in rs]
        y = [float(_field(r, "gamma0_initial")) for r in rs]
        marker = PHASE_MARKERS[phase]
        style = ({"c": PHASE_COLORS[phase]} if marker == "x"  # an unfilled marker takes one colour
                 else {"facecolors": "none", "edgecolors": PHASE_COLORS[phase]})
        ax.scatter(x, y, marker=marker, s=46, linewidths=1.3, label=PHASE_NAMES[phase], zorder=3, **style)
    if by_phase:
        raise ValueError(f"plot_phase_diagram: unknown phase label(s) {sorted(by_phase)}; "
                         f"allowed {list(PHASE_MARKERS)}")
    # A label that rests on an unconverged point gets a small dot in its marker.
    unconv = [r for r in labels if _field(r, "unconverged", False)]
    if unconv:
        ax.scatter([float(_field(r, "phi")) for r in unconv], [float(_field(r, "gamma0_initial")) for r in unconv],
                   marker=".", s=12, c="black", zorder=4, label="unconverged")
    dst_by_theta = _group(dst, lambda r: float(_field(r, "theta", 0.0)))
    thetas = list(dst_by_theta)
    for th, rs in dst_by_theta.items():
        pts = sorted((float(_field(r, "phi")), _field(r, "gamma_dst")) for r in rs)
        pts = [(p, float(g)) for p, g in pts if g is not None and np.isfinite(float(g)) and float(g) > 0]
        if not pts:
            continue
        px, py = zip(*pts)
        ax.plot(px, py, "-", label=f"γ_DST, θ = {theta_label(th)}", zorder=2, **_dst_style(th, thetas))
    ys = [float(_field(r, "gamma0_initial")) for r in labels]
    if min(ys) > 0:
        ax.set_yscale("log")
    ax.set_xlabel("area fraction φ")
    ax.set_ylabel("initial strain amplitude γ0_I")
    ax.set_title(_title("phase diagram", n))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small", loc="best")
    fig.tight_layout()
    return _save(fig, path)


PHASE_COUNT_FIELDS = {"J": "jammed", "SJ": "shear_jammed", "F": "fragile", "UJ": "unjammed"}


def phase_cells(labels_by_seed: Mapping[Any, Iterable[Any]]) -> list[dict]:
    """Counts per-seed phase labels into cells shaped like the daemon's ensemble PhaseCell
    (phi, gamma0_initial, jammed, shear_jammed, fragile, unjammed, seeds, unconverged), so that
    separate sweeps per seed and one ensemble sweep plot alike with plot_phase_fractions."""
    cells: dict[tuple[float, float], dict] = {}
    for labels in labels_by_seed.values():
        for r in labels:
            key = (float(_field(r, "phi")), float(_field(r, "gamma0_initial")))
            c = cells.setdefault(key, {"phi": key[0], "gamma0_initial": key[1], "seeds": 0, "unconverged": 0,
                                       **{f: 0 for f in PHASE_COUNT_FIELDS.values()}})
            phase = str(_field(r, "phase"))
            if phase not in PHASE_COUNT_FIELDS:
                raise ValueError(f"phase_cells: unknown phase label {phase!r}; allowed {list(PHASE_COUNT_FIELDS)}")
            c[PHASE_COUNT_FIELDS[phase]] += 1
            c["seeds"] += 1
            c["unconverged"] += bool(_field(r, "unconverged", False))
    return [cells[k] for k in sorted(cells)]


def plot_phase_fractions(cells: Iterable[Any], path: str | os.PathLike, *, dst: Iterable[Any] = (),
                         n: int | None = None) -> str:
    """The phase diagram over an ensemble of seeds (paper Fig. 8): one cell per (phi, gamma0_I),
    split into bars whose heights are the fractions of seeds in J, SJ, F and UJ.

    `cells`: dicts with phi, gamma0_initial and the counts jammed, shear_jammed, fragile,
    unjammed (the daemon's PhaseCell, or phase_cells() of per-seed labels); a cell with fewer
    seeds than the fullest one is labelled k/n. `dst`: dicts with phi, theta, gamma_dst, one per
    seed or already averaged; drawn as the geometric mean over the seeds with a finite value.
    The axes are the grid's own indices (an irregular grid gets equal cells), labelled with the
    grid values; the gamma_DST lines are interpolated in log gamma0_I between grid rows."""
    cells = list(cells)
    if not cells:
        raise ValueError("plot_phase_fractions: no cells to plot")
    phis = sorted({float(_field(c, "phi")) for c in cells})
    gammas = sorted({float(_field(c, "gamma0_initial")) for c in cells})
    if min(gammas) <= 0:
        raise ValueError(f"plot_phase_fractions: gamma0_initial must be > 0 for the log axis, got {min(gammas)}")
    full = max(int(_field(c, "seeds", 0)) for c in cells)
    fig = _new_figure(max(6.0, 0.55 * len(phis) + 2.5), max(4.0, 0.45 * len(gammas) + 2.0))
    ax = fig.add_subplot(1, 1, 1)
    width = 0.9
    for c in cells:
        x, y = phis.index(float(_field(c, "phi"))), gammas.index(float(_field(c, "gamma0_initial")))
        total = int(_field(c, "seeds", 0)) or sum(int(_field(c, f, 0)) for f in PHASE_COUNT_FIELDS.values())
        if total == 0:
            continue
        left = x - width / 2
        for phase, f in PHASE_COUNT_FIELDS.items():
            share = int(_field(c, f, 0)) / total
            if share > 0:
                ax.add_patch(_rectangle(left, y - width / 2, share * width, width, PHASE_COLORS[phase]))
                left += share * width
        if total < full:
            ax.text(x, y, f"{total}/{full}", ha="center", va="center", fontsize=6, color="black")
        if _field(c, "unconverged", 0):
            ax.plot(x + 0.35, y + 0.35, ".", color="black", ms=3)
    log_g = np.log10(gammas)
    dst_by_theta = _group(dst, lambda r: float(_field(r, "theta", 0.0)))
    thetas = list(dst_by_theta)
    for th, rs in dst_by_theta.items():
        per_phi = _group(rs, lambda r: float(_field(r, "phi")))
        pts = []
        for phi, vals in per_phi.items():
            g = [float(v) for v in (_field(r, "gamma_dst") for r in vals) if v is not None]
            g = [v for v in g if np.isfinite(v) and v > 0]
            if g and phis[0] <= phi <= phis[-1]:
                pts.append((np.interp(phi, phis, range(len(phis))),
                            np.interp(np.mean(np.log10(g)), log_g, range(len(gammas)))))
        if pts:
            px, py = zip(*pts)
            ax.plot(px, py, "-", label=f"γ_DST, θ = {theta_label(th)}", zorder=3, **_dst_style(th, thetas))
    for phase in PHASE_COUNT_FIELDS:
        ax.add_patch(_rectangle(0, 0, 0, 0, PHASE_COLORS[phase], label=PHASE_NAMES[phase]))
    ax.set_xlim(-0.6, len(phis) - 0.4)
    ax.set_ylim(-0.6, len(gammas) - 0.4)
    ax.set_xticks(range(len(phis)), [f"{p:g}" for p in phis], rotation=60, fontsize="small")
    ax.set_yticks(range(len(gammas)), [f"{g:g}" for g in gammas], fontsize="small")
    ax.set_xlabel("area fraction φ")
    ax.set_ylabel("initial strain amplitude γ0_I")
    ax.set_title(_title(f"phase fractions over {full} seeds", n))
    ax.legend(fontsize="x-small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return _save(fig, path)


def _rectangle(x: float, y: float, w: float, h: float, color: str, **kw) -> Rectangle:
    return Rectangle((x, y), w, h, facecolor=color, edgecolor="none", **kw)


# ---------------------------------------------------------------- force chains

def min_image(dx: np.ndarray, dy: np.ndarray, box: float, gamma: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Lees–Edwards minimum image (SPEC §4 / MODEL.md §5): wrap y, shift x by the image's
    strain offset gamma*L, then wrap x."""
    k = np.round(dy / box)
    dy = dy - k * box
    dx = dx - k * gamma * box
    dx = dx - box * np.round(dx / box)
    return dx, dy


def contacts_from_positions(positions: np.ndarray, diameters: np.ndarray, box: float, gamma: float = 0.0,
                            kn: float = 1.0) -> dict[str, np.ndarray]:
    """Overlapping pairs and their elastic normal force |F| = kn |u_n| (MODEL.md §2).

    For a state that carries no per-contact forces: the elastic normal part is what makes
    the chains visible; the dashpot and tangential parts are left out (a picture, not a
    measurement). O(N^2) in blocks, fine for the N of a force-chain picture (<= ~10^4).
    """
    pos = np.asarray(positions, dtype=float)
    d = np.asarray(diameters, dtype=float)
    n = len(pos)
    ii, jj, ff = [], [], []
    block = max(1, 2_000_000 // max(1, n))
    for start in range(0, n, block):
        i = np.arange(start, min(n, start + block))
        dx = pos[i, 0][:, None] - pos[None, :, 0]
        dy = pos[i, 1][:, None] - pos[None, :, 1]
        dx, dy = min_image(dx, dy, box, gamma)
        r = np.hypot(dx, dy)
        dij = 0.5 * (d[i][:, None] + d[None, :])
        mask = (r < dij) & (i[:, None] < np.arange(n)[None, :])
        a, b = np.nonzero(mask)
        ii.append(i[a])
        jj.append(b)
        ff.append(kn * (dij[a, b] - r[a, b]))
    cat = (lambda xs: np.concatenate(xs) if xs else np.zeros(0))
    return {"i": cat(ii).astype(int), "j": cat(jj).astype(int), "force": cat(ff).astype(float)}


def plot_force_chains(positions: np.ndarray, diameters: np.ndarray, box: float, path: str | os.PathLike, *,
                      contacts: Mapping[str, Sequence] | None = None, gamma: float = 0.0,
                      title: str = "force chains", n: int | None = None, max_width: float = 3.0) -> str:
    """Snapshot of the disks and the contact network (paper Fig. 3).

    `positions` (N, 2), `diameters` (N,), square box side `box`, Lees–Edwards strain `gamma`.
    `contacts`: {"i": (M,), "j": (M,), "force": (M,) |F|}; computed from the overlaps when None.
    Each contact is a line between the two centres (through the minimum image; a line that
    leaves the box is drawn from both ends), its width and colour following |F|/max|F|.
    """
    pos = np.asarray(positions, dtype=float)
    d = np.asarray(diameters, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 2 or len(d) != len(pos):
        raise ValueError(f"plot_force_chains: positions must be (N, 2) and diameters (N,); got "
                         f"{pos.shape} and {d.shape}")
    if not box > 0:
        raise ValueError(f"plot_force_chains: box = {box} must be > 0")
    if contacts is None:
        contacts = contacts_from_positions(pos, d, box, gamma)
    ci = np.asarray(contacts["i"], dtype=int)
    cj = np.asarray(contacts["j"], dtype=int)
    f = np.abs(np.asarray(contacts["force"], dtype=float))
    fig = _new_figure(7.0, 7.0)
    ax = fig.add_subplot(1, 1, 1)
    ax.add_collection(EllipseCollection(d, d, np.zeros(len(d)), units="xy", offsets=pos,
                                        offset_transform=ax.transData, facecolors="0.92",
                                        edgecolors="0.6", linewidths=0.3))
    if len(f):
        fmax = float(f.max()) if f.max() > 0 else 1.0
        dx, dy = min_image(pos[ci, 0] - pos[cj, 0], pos[ci, 1] - pos[cj, 1], box, gamma)
        # From i towards j (i - r_ij) and from j towards i (j + r_ij): inside the box these are
        # the same segment; across a boundary they are the two visible halves.
        seg_i = np.stack([pos[ci], pos[ci] - np.stack([dx, dy], axis=1)], axis=1)
        seg_j = np.stack([pos[cj], pos[cj] + np.stack([dx, dy], axis=1)], axis=1)
        wrapped = ~(np.isclose(pos[ci, 0] - pos[cj, 0], dx) & np.isclose(pos[ci, 1] - pos[cj, 1], dy))
        segs = np.concatenate([seg_i, seg_j[wrapped]])
        fs = np.concatenate([f, f[wrapped]])
        norm = colors.Normalize(vmin=0.0, vmax=fmax)
        lc = LineCollection(segs, linewidths=0.2 + max_width * fs / fmax, cmap="inferno_r", norm=norm)
        lc.set_array(fs)
        ax.add_collection(lc)
        fig.colorbar(lc, ax=ax, fraction=0.046, pad=0.04, label="|F|  [k_n d0]")
    ax.set_xlim(0, box)
    ax.set_ylim(0, box)
    ax.set_aspect("equal")
    ax.set_xlabel("x  [d0]")
    ax.set_ylabel("y  [d0]")
    ax.set_title(_title(f"{title}, {len(f)} contacts", n or len(pos)))
    fig.tight_layout()
    return _save(fig, path)


def plot_loop(samples: Iterable[Any], path: str | os.PathLike, *, title: str = "stress–strain loop",
              n: int | None = None, cycles: Iterable[int] | None = None) -> str:
    """A stored σ(γ) record as a static figure; `cycles` selects which cycles to draw."""
    keep = None if cycles is None else set(int(c) for c in cycles)
    view = LiveLoop(title=title, n=n, redraw_every=1 << 62)
    for s in samples:
        if keep is None or int(_field(s, "cycle", 0)) in keep:
            view.add(s)
    if view.count == 0:
        raise ValueError("plot_loop: no samples to plot")
    return view.save(path)


__all__ = [
    "G_TH", "ETA_TH", "PHASE_MARKERS", "LiveLoop", "live_loop", "plot_loop", "plot_moduli_vs_amplitude",
    "plot_modulus_vs_theta", "plot_phase_diagram", "plot_force_chains", "contacts_from_positions",
    "min_image",
]

