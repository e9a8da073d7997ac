#!/usr/bin/python3
"""Reproduce the figures of Otsuki & Hayakawa, PRE 101, 032905 (2020) through the daemon.

    /usr/bin/python3 tests/validation/reproduce_paper.py --quick            # ~15 min on 2 cores
    /usr/bin/python3 tests/validation/reproduce_paper.py --full --estimate  # what the paper's scale costs
    /usr/bin/python3 tests/validation/reproduce_paper.py --quick --server 127.0.0.1:50051

It submits the sweeps (one per figure group and seed) to a shearjamd, waits for them, reads every
result back through the API (QueryResults, GetPhaseDiagram, StreamLoop, GetForceChains) and draws
the paper's figures into --out (default docs/figures) with shearjam.plot where a function fits.
It prints the numbers of docs/VALIDATION.md and writes them to <out>/numbers_<mode>.json.

Re-running is cheap: identical specs are deduplicated by the daemon, so only missing points run.
Without --server a shearjamd is started on --db (default validation.db) with --workers 2.

Modes (the paper's protocol in both; only the sizes differ, see docs/VALIDATION.md):
  --quick  N = 256, omega = 1e-2, dphi = 1e-3, Nc_I = 4, Nc_F = 2, seeds 1-3
  --full   N = 4000, omega = 1e-4, dphi = 1e-4, Nc_I = Nc_F = 10, seeds 1-5 (the paper's)
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field, replace

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from sj_common import (REPO, close, connect, fmt_pm, log, mean_std, oscillation_children,  # noqa: E402
                       add_daemon_args, theta_name, wait_jobs, wall_seconds, TERMINAL)
from shearjam import plot  # noqa: E402
from campaign_data import (Archive, already_done, bisection_numbers, export_sweep, grid_interval,  # noqa: E402
                           numerical_failures, paper_numbers, sweep_key)

PI = math.pi
G_TH = plot.G_TH
ETA_TH = plot.ETA_TH
PHI_F = 0.82     # the paper's fragile example (Figs. 3-5, 13, 14)
GAMMA_F = 0.12   # its fragile amplitude (Fig. 4 inset, Fig. 5)
GAMMA_SJ = 0.2   # its shear-jammed amplitude (Fig. 12)


@dataclass(frozen=True)
class Mode:
    name: str
    n: int
    seeds: tuple
    omega: float
    dphi: float
    nc_i: int
    nc_f: int
    samples: int
    phis: tuple           # main sweep (Figs. 3-9, 12-14)
    gammas: tuple
    thetas: tuple
    theta_scan: tuple     # Fig. 4 inset, at (PHI_F, GAMMA_F)
    mus: tuple            # Fig. 10
    mu_phis: tuple
    mu_gammas: tuple      # (the smallest, 4): phi_iso and phi_SJ
    nc_list: tuple        # Fig. 11: Nc_I values besides nc_i
    nc_phis: tuple
    nc_gammas: tuple
    nc_thetas: tuple = (0.0, PI / 2)
    dt: float = 0.05
    # Amplitudes run at a lower omega (a sweep of their own): the largest strain rate gamma0 omega
    # must stay small (docs/VALIDATION.md: at omega = 1e-2, gamma0_I = 4 the runs fail with a
    # runaway overlap). Empty: every amplitude runs at omega.
    large_gammas: tuple = ()
    large_omega: float = 0.0
    large_thetas: tuple = ()
    mu_seeds: tuple = ()  # the seeds of Figs. 10 and 11 (empty: all)
    nc_seeds: tuple = ()
    extra_thetas: tuple = ()       # main-sweep phases run only for extra_theta_seeds
    extra_theta_seeds: tuple = ()
    # The fragile example of Figs. 3-5, 12-14: the paper's phi = 0.82 sits just below its
    # phi_iso = 0.821; at small N phi_iso is lower (docs/VALIDATION.md), so the quick mode looks
    # just below its own phi_iso. The theta scan (Fig. 4 inset) stays at (0.82, 0.12).
    phi_f: float = 0.82
    gamma_f: float = GAMMA_F           # its fragile amplitude (Fig. 5)
    gamma_sj: float = GAMMA_SJ         # its shear-jammed amplitude (Fig. 12)
    chain_gammas: tuple = (0.1, 0.12, 1.0)  # Fig. 3: unjammed, fragile, shear jammed
    # Solid/liquid and DST thresholds: the paper's G_th = 1e-4, eta_th = 1e-3 lie below the noise
    # of the probe at small N and fast omega (docs/VALIDATION.md); the quick mode uses larger ones.
    g_th: float = G_TH
    eta_th: float = ETA_TH
    # More probe cycles, up to this many in all, while a result is unconverged (MODEL.md §8: the
    # first probe cycle still rings from the switch, so its drift to the second says little). 0: never.
    max_cycles_probe: int = 0


def frange(a: float, b: float, step: float) -> tuple:
    k = int(round((b - a) / step))
    return tuple(round(a + i * step, 10) for i in range(k + 1))


QUICK = Mode(
    name="quick", n=256, seeds=(1, 2, 3), omega=1e-2, dphi=1e-3, nc_i=4, nc_f=2, samples=128,
    phis=(0.77, 0.78, 0.79, 0.80, 0.81, 0.815, 0.82, 0.825, 0.83, 0.84, 0.85),
    gammas=(1e-3, 0.01, 0.03, 0.06, 0.1, 0.12, 0.2, 0.5, 1.0),
    large_gammas=(4.0,), large_omega=2.5e-3, large_thetas=(0.0, PI / 2),
    thetas=(0.0, PI / 2), extra_thetas=(PI / 4,), extra_theta_seeds=(1,),
    theta_scan=tuple(k * PI / 4 for k in range(8)),
    mus=(0.0, 0.1, 0.5), mu_phis=frange(0.77, 0.86, 0.01), mu_gammas=(1e-3, 4.0),  # mu = 1: the main sweep
    mu_seeds=(1,), nc_seeds=(1,),  # what two shared cores allowed in this session
    phi_f=0.80, gamma_f=0.2, gamma_sj=1.0, chain_gammas=(0.12, 0.2, 1.0), g_th=5e-3, eta_th=0.1,
    nc_list=(1, 2), nc_phis=(0.80, 0.81, 0.82), nc_gammas=(0.03, 0.06, 0.1, 0.2, 0.5, 1.0),
)

FULL = Mode(
    name="full", n=4000, seeds=(1, 2, 3, 4, 5), omega=1e-4, dphi=1e-4, nc_i=10, nc_f=10, samples=256,
    phis=(0.78, 0.79, 0.795, 0.80, 0.805, 0.81, 0.815, 0.82, 0.822, 0.824, 0.826, 0.83, 0.84, 0.85, 0.86),
    gammas=(1e-3, 3e-3, 0.01, 0.02, 0.04, 0.07, 0.1, 0.11, 0.12, 0.15, 0.2, 0.5, 1.0, 2.0, 4.0),
    thetas=(0.0, PI / 4, PI / 2),
    theta_scan=tuple(k * PI / 8 for k in range(16)),
    mus=(0.0, 0.01, 0.1, 0.2, 0.5, 1.0), mu_phis=frange(0.76, 0.86, 0.002), mu_gammas=(1e-3, 4.0),
    nc_list=(1, 3, 5, 20), nc_phis=(0.79, 0.80, 0.81, 0.82),
    nc_gammas=(0.04, 0.07, 0.1, 0.12, 0.15, 0.2, 0.5, 1.0),
)


# The campaign of issue 14 (docs/VALIDATION.md): N = 1000, 5 seeds, the paper's dphi and Nc_I, at the
# fastest omega the speed-accuracy chart accepts for small amplitudes (1e-2); amplitudes above 1 run
# at omega = 2.5e-3 so that the peak strain rate gamma0_I omega stays <= 1e-2 (the stability map).
# Thresholds are the paper's: noise-level moduli are handled by the quality flags (MODEL.md §8).
CAMPAIGN = Mode(
    name="campaign", n=1000, seeds=(1, 2, 3, 4, 5), omega=1e-2, dphi=1e-4, nc_i=10, nc_f=2, samples=256,
    phis=(0.78, 0.79, 0.795, 0.80, 0.805, 0.81, 0.815, 0.82, 0.825, 0.83, 0.84, 0.85),
    gammas=(1e-3, 0.01, 0.03, 0.06, 0.1, 0.12, 0.2, 0.5, 1.0),
    large_gammas=(2.0, 4.0), large_omega=2.5e-3, large_thetas=(0.0, PI / 2),
    thetas=(0.0, PI / 2),
    theta_scan=tuple(k * PI / 4 for k in range(8)),
    mus=(0.01, 0.1, 0.2, 0.5), mu_phis=frange(0.76, 0.85, 0.005), mu_gammas=(1e-3, 4.0),
    nc_list=(1, 3, 20), nc_phis=(0.80, 0.81, 0.82), nc_gammas=(0.03, 0.06, 0.1, 0.2, 0.5, 1.0),
    max_cycles_probe=4,
)

# A few seconds of everything, for the pipeline test (tests/validation/CMakeLists.txt): every group,
# export, resume and figures.py, at sizes that say nothing about physics.
TINY = Mode(
    name="tiny", n=64, seeds=(1, 2), omega=0.1, dphi=1e-3, nc_i=1, nc_f=2, samples=32,
    phis=(0.78, 0.82, 0.86), gammas=(1e-3, 0.05), large_gammas=(0.2,), large_omega=0.05,
    large_thetas=(0.0,), thetas=(0.0, PI / 2), theta_scan=(0.0, PI),
    mus=(0.1,), mu_phis=(0.78, 0.82, 0.86), mu_gammas=(1e-3, 0.2),
    nc_list=(2,), nc_phis=(0.82,), nc_gammas=(1e-3, 0.05), max_cycles_probe=3,
    phi_f=0.82, gamma_f=0.05, gamma_sj=0.05, chain_gammas=(1e-3, 0.05), g_th=1e-3, eta_th=0.1,
)

MODES = {m.name: m for m in (QUICK, FULL, CAMPAIGN, TINY)}


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--quick", action="store_true", help="small N, fast omega (runs in ~15 min on 2 cores)")
    g.add_argument("--full", action="store_true", help="the paper's N = 4000, omega = 1e-4 (weeks of CPU)")
    g.add_argument("--campaign", action="store_true", help="issue 14's N = 1000, 5 seeds (about 7e11 particle-steps)")
    g.add_argument("--tiny", action="store_true", help="seconds of everything, for testing the pipeline")
    add_daemon_args(p)
    p.add_argument("--out", default=os.path.join(REPO, "docs", "figures"), help="directory for the PNGs")
    p.add_argument("--data", help="campaign folder: finished sweeps are exported there, sweeps found there "
                                  "complete (same engine version) are not run again, and the figures are drawn "
                                  "from it (default: docs/data/campaign/<mode>)")
    p.add_argument("--seeds", help="comma-separated seeds (default: the mode's)")
    p.add_argument("--n", type=int, help="override N")
    p.add_argument("--omega", type=float, help="override omega")
    p.add_argument("--large-omega", type=float, help="override the omega of the large amplitudes")
    p.add_argument("--priority-boost", type=int, default=0,
                   help="added to every sweep's queue priority (e.g. to run a cheap group ahead of a running campaign)")
    p.add_argument("--dphi", type=float, help="override the preparation's compression step")
    p.add_argument("--groups", default="main,theta,mu,nc",
                   help="which sweep groups to submit: main (Figs. 3-9, 12-14), iso (only main's smallest "
                        "amplitude: phi_iso; ignored with main), sj (only the large sweep's "
                        "largest amplitude at theta = 0: phi_SJ; ignored with main), theta (Fig. 4 inset), "
                        "mu (Fig. 10), nc (Fig. 11)")
    p.add_argument("--estimate", action="store_true", help="print the cost of the mode and exit")
    p.add_argument("--export-every", type=float, default=10,
                   help="minutes between exports of the sweeps finished meanwhile (0: only at the end)")
    p.add_argument("--wait-minutes", type=float, default=0,
                   help="stop waiting after this long and plot what has finished (0: wait for everything); "
                        "the rest keeps running in the daemon, and a rerun plots it")
    p.add_argument("--rate", type=float, default=3.9e7,
                   help="particle-steps per second per core, for --estimate (default: the dense jammed "
                        "scene's OscillationRun with stress every step on one core, 3.97e7 at main 84489ea, "
                        "docs/BENCHMARKS.md)")
    return p.parse_args(argv)


# ---------------------------------------------------------------- submitting

@dataclass
class Sweep:
    group: str
    seed: int
    key: float  # mu for "mu", Nc_I for "nc", 0 otherwise
    phis: tuple
    gammas: tuple
    thetas: tuple
    nc_i: int
    omega: float
    mu: float = 1.0
    samples: int = 0
    job: dict = field(default_factory=dict)


def plan(mode: Mode, groups: set[str]) -> list[Sweep]:
    out = []
    w, wl = mode.omega, mode.large_omega
    for s in mode.seeds:
        if "iso" in groups and "main" not in groups:
            # Only the smallest amplitude of the main sweep: G'0(phi), so phi_iso (Fig. 9's limit), at a
            # tenth of the main sweep's cost. The main sweep, run later, finds these points done.
            out.append(Sweep("iso", s, 0, mode.phis, (min(mode.gammas),), mode.thetas, mode.nc_i, w,
                             samples=mode.samples))
        if "main" in groups:
            th = mode.thetas + (mode.extra_thetas if s in mode.extra_theta_seeds else ())
            out.append(Sweep("main", s, 0, mode.phis, mode.gammas, tuple(sorted(th)), mode.nc_i, w,
                             samples=mode.samples))
            if mode.large_gammas:
                out.append(Sweep("large", s, 0, mode.phis, mode.large_gammas, mode.large_thetas or mode.thetas,
                                 mode.nc_i, wl))
        elif "sj" in groups and mode.large_gammas:
            # Only the large sweep's point that defines phi_SJ (the paper's App. B: phi_th at the largest
            # gamma0_I, theta = 0), at a quarter of the large sweep's cost; the same oscillation spec, so
            # the large sweep, run later, finds these points done.
            out.append(Sweep("sj", s, 0, mode.phis, (max(mode.large_gammas),), (0.0,), mode.nc_i, wl))
        if "theta" in groups:
            out.append(Sweep("theta", s, 0, (PHI_F,), (GAMMA_F,), mode.theta_scan, mode.nc_i, w))
        if "mu" in groups and (not mode.mu_seeds or s in mode.mu_seeds):
            for mu in mode.mus:
                small = tuple(g for g in mode.mu_gammas if g not in mode.large_gammas)
                large = tuple(g for g in mode.mu_gammas if g in mode.large_gammas)
                out.append(Sweep("mu", s, mu, mode.mu_phis, small, (0.0,), mode.nc_i, w, mu=mu))
                if large:
                    out.append(Sweep("mu", s, mu, mode.mu_phis, large, (0.0,), mode.nc_i, wl, mu=mu))
        if "nc" in groups and (not mode.nc_seeds or s in mode.nc_seeds):
            for k in mode.nc_list:
                out.append(Sweep("nc", s, k, mode.nc_phis, mode.nc_gammas, mode.nc_thetas, k, w))
    return out


def steps_per_cycle(mode: Mode, omega: float | None = None) -> int:
    return math.ceil(2 * PI / (omega or mode.omega) / mode.dt)  # MODEL.md §8: a whole number of steps per cycle


def estimate(mode: Mode, sweeps: list[Sweep], rate: float, folder: str) -> None:
    done = [w for w in sweeps if already_done(folder, w, mode, engine_version=None)]
    if done:
        print(f"{len(done)} of {len(sweeps)} sweeps are complete in {folder} (any engine version): left out below")
        sweeps = [w for w in sweeps if w not in done]
    spc = steps_per_cycle(mode)
    points = sum(len(w.phis) * len(w.gammas) * len(w.thetas) for w in sweeps)
    steps = sum(len(w.phis) * len(w.gammas) * len(w.thetas) * (w.nc_i + mode.nc_f) * steps_per_cycle(mode, w.omega)
                for w in sweeps)
    core_s = steps * mode.n / rate
    print(f"mode {mode.name}: N = {mode.n}, omega = {mode.omega:g}, {spc} steps per cycle, "
          f"Nc_I = {mode.nc_i}, Nc_F = {mode.nc_f}, seeds {list(mode.seeds)}")
    print(f"  {len(sweeps)} sweeps, {points} oscillation points, {steps:.3g} steps, "
          f"{steps * mode.n:.3g} particle-steps")
    print(f"  at {rate:.3g} particle-steps/s per core: {core_s / 3600:.3g} core-hours "
          f"({core_s / 86400 / 2:.3g} days on 2 cores), preparation not counted")
    if mode.max_cycles_probe > mode.nc_f:
        worst = sum(len(w.phis) * len(w.gammas) * len(w.thetas) * (w.nc_i + mode.max_cycles_probe)
                    * steps_per_cycle(mode, w.omega) for w in sweeps)
        print(f"  up to {worst * mode.n:.3g} particle-steps if every point runs all {mode.max_cycles_probe} probe cycles")


def submit(client, mode: Mode, sweeps: list[Sweep], boost: int = 0) -> None:
    for w in sweeps:
        if w.job.get("archived"):
            continue
        prio = {"iso": 35, "main": 30, "sj": 28, "large": 25, "theta": 20, "mu": 10, "nc": 0}[w.group] - w.seed + boost
        w.job = client.submit_sweep(
            mode.n, w.phis, w.gammas, w.thetas, omega=w.omega, cycles_initial=w.nc_i,
            cycles_probe=mode.nc_f, samples_per_cycle=w.samples, dphi=mode.dphi, seed=w.seed, mu=w.mu,
            max_cycles_probe=mode.max_cycles_probe or None,
            priority=prio)
        log(f"sweep {w.job['id']} ({w.group}, seed {w.seed}, key {w.key:g}, omega {w.omega:g}): "
            f"{len(w.phis) * len(w.gammas) * len(w.thetas)} points"
            + (" (already known: deduplicated)" if w.job["deduplicated"] else ""))


# ---------------------------------------------------------------- analysis helpers

def pick(rows, phi=None, gamma=None, theta=None):
    return [r for r in rows if (phi is None or close(r["phi"], phi)) and
            (gamma is None or close(r["gamma0_initial"], gamma)) and (theta is None or close(r["theta"], theta))]


def one(rows, **kw):
    r = pick(rows, **kw)
    return r[0] if r else None


def thresholds(pd, gamma, theta):
    for t in pd["thresholds"]:
        if close(t["gamma0_initial"], gamma) and close(t["theta"], theta):
            return t["phi_th"]
    return None


def label_at(pd, phi, gamma):
    for lab in pd["labels"]:
        if close(lab["phi"], phi) and close(lab["gamma0_initial"], gamma):
            return lab["phase"]
    return None


def new_fig(w=6.4, h=4.6):
    fig = Figure(figsize=(w, h), dpi=90)
    FigureCanvasAgg(fig)
    return fig


def save(fig, out, name):
    path = os.path.join(out, name)
    fig.tight_layout()
    fig.savefig(path, format="png")
    _shrink(path)
    return path


FLOOR = 1e-7  # where G' <= FLOOR is drawn on log axes (an unjammed state has G' ~ 0 or < 0)


def shade_fragile(ax, pds, phi, gammas):
    """Shades the gamma0_I intervals labelled F at phi; darker where more seeds agree."""
    gs = sorted(gammas)
    for i, g in enumerate(gs):
        frac = np.mean([label_at(pd, phi, g) == "F" for pd in pds]) if pds else 0
        if frac > 0:
            lo = math.sqrt(gs[i - 1] * g) if i > 0 else g / 1.5
            hi = math.sqrt(gs[i + 1] * g) if i + 1 < len(gs) else g * 1.5
            ax.axvspan(lo, hi, color="tab:orange", alpha=0.12 + 0.25 * frac, lw=0)


def seed_curves(ax, rows_by_seed, phi, theta, key, color, label, floor=None, usable=None):
    """Mean ± SE over seeds of rows[key] against gamma0_I, each seed's value as a faint dot. Rows for
    which usable(row) is false are left out of both, and the legend says how many."""
    gs = sorted({r["gamma0_initial"] for rows in rows_by_seed.values() for r in pick(rows, phi=phi, theta=theta)})
    means, errs, shown_gs, left_out = [], [], [], 0
    for g in gs:
        vals = [one(rows, phi=phi, gamma=g, theta=theta) for rows in rows_by_seed.values()]
        vals = [v for v in vals if v is not None]
        kept = [v[key] for v in vals if usable is None or usable(v)]
        left_out += len(vals) - len(kept)
        if not kept:
            continue
        m, e, _ = mean_std(kept)
        means.append(m)
        errs.append(e if np.isfinite(e) else 0.0)
        shown_gs.append(g)
        for v in kept:
            ax.plot([g], [max(v, floor) if floor else v], ".", color=color, alpha=0.35, ms=5)
    means = np.array(means)
    shown = np.maximum(means, floor) if floor else means
    if left_out:
        label = f"{label} ({left_out} points left out)"
    ax.errorbar(shown_gs, shown, yerr=errs, fmt="o-", color=color, ms=4, capsize=2, label=label)


def pressure_resolved(row) -> bool:
    """tau/P means something only where P is above its noise floor (MODEL.md §8's pressure_below_noise);
    rows from before the quality flags count as resolved."""
    return not (row.get("quality") or {}).get("pressure_below_noise", False)


# ---------------------------------------------------------------- figures

def figures(src, mode: Mode, sweeps: list[Sweep], out: str) -> dict:
    """Draws every figure from src (campaign_data.LiveSource or Archive) and returns the numbers."""
    os.makedirs(out, exist_ok=True)
    n = mode.n
    phi_f, G_TH, ETA_TH = mode.phi_f, mode.g_th, mode.eta_th  # noqa: N806
    tag = f"N = {n}, ω = {mode.omega:g}, Nc = {mode.nc_i}+{mode.nc_f}"
    # Figures over every amplitude: the large ones ran at their own, slower rate.
    tag_all = tag + (f"; γ0_I ≥ {min(mode.large_gammas):g} at ω = {mode.large_omega:g}" if mode.large_gammas else "")
    numbers: dict = {"mode": asdict(mode), "figures": []}
    # The main sweep of each seed, or where it has not finished, its smallest-amplitude part ("iso").
    main = {w.seed: w for w in sweeps if w.group == "iso" and src.results(w)}
    main.update({w.seed: w for w in sweeps if w.group == "main" and src.results(w)})
    # Likewise the large sweep, or its phi_SJ part ("sj").
    large = {w.seed: w for w in sweeps if w.group == "sj" and src.results(w)}
    large.update({w.seed: w for w in sweeps if w.group == "large"})
    rows = {s: src.results(w) for s, w in main.items()}
    rows = {s: r for s, r in rows.items() if r}  # a seed with no finished point yet is left out
    pds = {s: src.phase_diagram(main[s], mode.g_th, mode.eta_th) for s in rows}
    for s, w in large.items():
        if s in rows:
            lrows = src.results(w)
            pds[s] = merge_large(pds[s], src.phase_diagram(w, mode.g_th, mode.eta_th), lrows, G_TH, ETA_TH)
            rows[s] = rows[s] + lrows
    all_gammas = tuple(sorted(set(mode.gammas) | set(mode.large_gammas)))
    seeds = sorted(rows)
    numbers["points_main"] = {s: len(r) for s, r in rows.items()}
    written = numbers["figures"]

    # Fig. 4 and inset: G' vs gamma0_I at phi_f for theta = 0, pi/2; G' vs theta at GAMMA_F. The inset
    # (the theta scan, a sweep group of its own) is drawn also when no main sweep has finished yet.
    theta_rows = {w.seed: src.results(w) for w in sweeps if w.group == "theta"}
    theta_rows = {s: tr for s, tr in theta_rows.items() if tr}
    if rows or theta_rows:
        fig = new_fig(9.5, 4.2) if rows else new_fig()
        if rows:
            ax = fig.add_subplot(1, 2, 1)
            shade_fragile(ax, [pds[s] for s in seeds], phi_f, all_gammas)
            seed_curves(ax, rows, phi_f, 0.0, "storage_modulus", "k", "θ = 0", floor=FLOOR)
            seed_curves(ax, rows, phi_f, PI / 2, "storage_modulus", "tab:red", "θ = π/2", floor=FLOOR)
            ax.axhline(G_TH, ls="--", color="0.4", lw=0.8, label=f"G_th = {G_TH:g}")
            ax.legend(fontsize="small")
            ax.set(xscale="log", yscale="log", xlabel="γ0_I", ylabel="G′ [k_n]",
                   title=f"Fig. 4: φ = {phi_f} (shaded: F)")
        ax = fig.add_subplot(1, 2, 2) if rows else fig.add_subplot(1, 1, 1)
        numbers["theta_scan"] = {}
        for s, tr in sorted(theta_rows.items()):
            tr = sorted(tr, key=lambda r: r["theta"])
            th = np.array([r["theta"] for r in tr])
            gp = np.array([r["storage_modulus"] for r in tr])
            ax.plot(th / PI, np.maximum(gp, FLOOR), ".-", ms=4, lw=0.6, alpha=0.5, label=f"seed {s}")
            numbers["theta_scan"][s] = [[float(a), float(b)] for a, b in zip(th, gp)]
        if theta_rows:
            thetas = sorted({r["theta"] for tr in theta_rows.values() for r in tr})
            stats = [mean_std(r["storage_modulus"] for tr in theta_rows.values() for r in pick(tr, theta=t))
                     for t in thetas]
            ax.errorbar(np.array(thetas) / PI, [max(m, FLOOR) for m, _, _ in stats],
                        yerr=[e if np.isfinite(e) else 0 for _, e, _ in stats], fmt="o-", color="k", ms=5,
                        capsize=2, label="mean ± SE")
            numbers["theta_mean"] = {f"{t:.6f}": list(st) for t, st in zip(thetas, stats)}
            numbers["theta_point"] = {"phi": PHI_F, "gamma0_initial": GAMMA_F}
            # Solid: G' above G_th and above its own noise floor (MODEL.md §8: a below-noise G' counts as 0).
            numbers["theta_solid"] = {f"{t:.6f}": sorted(s for s, tr in theta_rows.items() for r in pick(tr, theta=t)
                                                        if r["storage_modulus"] > G_TH and not
                                                        (r.get("quality") or {}).get("storage_below_noise"))
                                      for t in thetas}
        ax.axhline(G_TH, ls="--", color="0.4", lw=0.8)
        ax.set(yscale="log", xlabel="θ / π", ylabel="G′ [k_n]", title=f"inset: φ = {PHI_F}, γ0_I = {GAMMA_F}")
        ax.legend(fontsize="x-small")
        fig.suptitle(f"G′ against γ0_I and θ ({tag}; {len(seeds) or len(theta_rows)} seeds; dots: seeds, "
                     f"line: mean)", fontsize=9)
        written.append(save(fig, out, "fig04_gp_vs_gamma_theta.png"))

    if rows:
        s1 = seeds[0]
        # Fig. 3: force chains at phi_f, theta = 0, gamma0_I = 0.1, 0.12, 1.0 (seed s1).
        for tagc, g in zip("abc", mode.chain_gammas):
            r = one(rows[s1], phi=phi_f, gamma=g, theta=0.0)
            if r is None:
                continue
            fc = src.force_chains(r)
            if fc is None:
                continue
            fig_path = os.path.join(out, f"fig03{tagc}_force_chains_g{g:g}.png")
            plot.plot_force_chains(fc["positions"], fc["diameters"], fc["box"], fig_path, contacts=fc["contacts"],
                                   gamma=fc["gamma"], n=n,
                                   title=f"φ = {phi_f}, θ = 0, γ0_I = {g:g}: G′ = {r['storage_modulus']:.2g}, "
                                         f"{label_at(pds[s1], phi_f, g)}")
            _shrink(fig_path)
            written.append(fig_path)

        # Fig. 5: the last initial cycle at (phi_f, GAMMA_F), theta = 0 and pi/2.
        fig = new_fig(9.5, 4.0)
        for k, th in enumerate((0.0, PI / 2)):
            ax = fig.add_subplot(1, 2, k + 1)
            r = one(rows[s1], phi=phi_f, gamma=mode.gamma_f, theta=th)
            if r is None:
                continue
            samples = src.loop(r)
            if not samples:
                continue
            loop = {k: np.array([x[k] for x in samples]) for k in ("cycle", "gamma", "shear_stress")}
            sel = loop["cycle"] == mode.nc_i - 1
            ax.plot(loop["gamma"][sel], loop["shear_stress"][sel], "-", lw=1.2)
            probe = loop["cycle"] == mode.nc_i
            if probe.any():  # where the linear response is measured (the paper's solid squares)
                ax.plot(loop["gamma"][probe][:1], loop["shear_stress"][probe][:1], "s", color="k", ms=7)
            ax.axhline(0, color="0.8", lw=0.8)
            ax.set(xlabel="γ", ylabel="σ [k_n]", title=f"θ = {theta_name(th)}: G′ = {r['storage_modulus']:.2g}")
        fig.suptitle(f"Fig. 5: last initial cycle, φ = {phi_f}, γ0_I = {mode.gamma_f} ({tag}, seed {s1})", fontsize=9)
        written.append(save(fig, out, "fig05_loops_fragile.png"))

        # Figs. 6 and 7: G' and eta vs gamma0_I per phi at theta = 0, seed means.
        mean_rows = []
        for phi in mode.phis:
            for g in all_gammas:
                vals = [one(rows[s], phi=phi, gamma=g, theta=0.0) for s in seeds]
                vals = [v for v in vals if v is not None]
                if vals:
                    mean_rows.append({"phi": phi, "gamma0_initial": g, "theta": 0.0,
                                      "storage_modulus": float(np.mean([v["storage_modulus"] for v in vals])),
                                      "viscosity": float(np.mean([v["viscosity"] for v in vals]))})
        if mean_rows:
            p = plot.plot_moduli_vs_amplitude(mean_rows, os.path.join(out, "fig06_07_moduli_vs_gamma.png"),
                                              theta=0.0, n=n, g_th=G_TH, eta_th=ETA_TH)
            _shrink(p)
            written.append(p)

        # The measured noise floor of G' (MODEL.md §8) against the paper's G_th (issue 14 item 5):
        # where the floor is above G_th, the classification rests on the quality flags.
        floors = {}
        for s in seeds:
            for r in rows[s]:
                f = (r.get("quality") or {}).get("noise_floor")
                if f is not None:
                    floors.setdefault(r["phi"], []).append((f, r["storage_modulus"] > G_TH,
                                                            bool(r["quality"].get("storage_below_noise"))))
        if floors:
            fig = new_fig()
            ax = fig.add_subplot(1, 1, 1)
            ph = sorted(floors)
            med = [float(np.median([f for f, _, _ in floors[p]])) for p in ph]
            lo = [float(np.min([f for f, _, _ in floors[p]])) for p in ph]
            hi = [float(np.max([f for f, _, _ in floors[p]])) for p in ph]
            ax.fill_between(ph, lo, hi, color="0.85", label="noise floor: range over points")
            ax.plot(ph, med, "o-", color="k", ms=4, label="noise floor: median")
            ax.axhline(G_TH, ls="--", color="tab:red", lw=1, label=f"G_th = {G_TH:g}")
            ax.set(yscale="log", xlabel="φ", ylabel="noise floor of G′ [k_n]",
                   title=f"G′ noise floor over γ0_I, θ and seeds ({tag_all})")
            ax.legend(fontsize="small")
            written.append(save(fig, out, "fig08_noise_floor.png"))
            # Per phi: median floor, largest floor, points above G_th, of those flagged below noise.
            numbers["noise_floor"] = {f"{p:g}": [m, h, sum(a for _, a, _ in floors[p]),
                                                 sum(a and b for _, a, b in floors[p]), len(floors[p])]
                                      for p, m, h in zip(ph, med, hi)}

        # Fig. 8: the phase fractions over the seeds in each cell (issue 14 item 5), with the
        # seeds' mean gamma_DST lines; then each seed's own diagram (the daemon's classification).
        labelled = {s: pds[s]["labels"] for s in seeds if pds[s]["labels"]}
        if labelled:
            p = plot.plot_phase_fractions(plot.phase_cells(labelled), os.path.join(out, "fig08_phase_fractions.png"),
                                          dst=[d for s in labelled for d in pds[s]["dst"]], n=n)
            _shrink(p)
            written.append(p)
        for s in seeds:
            if not pds[s]["labels"]:
                log(f"fig08 seed {s}: no finished points yet")
                continue
            p = plot.plot_phase_diagram(pds[s]["labels"], os.path.join(out, f"fig08_phase_seed{s}.png"),
                                        dst=pds[s]["dst"], n=n)
            _shrink(p)
            written.append(p)

        # Fig. 9: phi_th(gamma0_I) at theta = 0 (and pi/2), mean over seeds, phi_iso line.
        fig = new_fig()
        ax = fig.add_subplot(1, 1, 1)
        numbers["phi_th"] = {}
        for th, color in ((0.0, "k"), (PI / 2, "tab:red")):
            ms, es = [], []
            for g in all_gammas:
                per_seed = [thresholds(pds[s], g, th) for s in seeds]
                m, e, c = mean_std(per_seed)
                ms.append(m)
                es.append(e if np.isfinite(e) else 0)
                numbers["phi_th"][f"{theta_name(th)}@{g:g}"] = [m, e, c, per_seed]
            ax.errorbar(all_gammas, ms, yerr=es, fmt="o-", color=color, ms=4, capsize=2, label=f"θ = {theta_name(th)}")
        iso = phi_iso_sj(pds, seeds, all_gammas, mode.phis)
        if np.isfinite(iso["phi_iso"][0]):
            ax.axhline(iso["phi_iso"][0], color="0.3", lw=0.8, label=f"φ_iso = {iso['phi_iso'][0]:.4f}")
        ax.set(xscale="log", xlabel="γ0_I", ylabel="φ_th", title=f"Fig. 9: φ_th against γ0_I ({tag_all})")
        ax.legend(fontsize="small")
        written.append(save(fig, out, "fig09_phi_th.png"))
        numbers["main_phi_iso_sj"] = iso

        # Fig. 12: the whole loop at (phi_f, GAMMA_SJ), theta = 0.
        r = one(rows[s1], phi=phi_f, gamma=mode.gamma_sj, theta=0.0)
        samples = src.loop(r) if r is not None else None
        if samples:
            p = plot.plot_loop(samples,
                               os.path.join(out, "fig12_loop_sj.png"), n=n,
                               title=f"Fig. 12: φ = {phi_f}, γ0_I = {mode.gamma_sj}, θ = 0, all cycles; "
                                     f"G′ = {r['storage_modulus']:.2g}")
            _shrink(p)
            written.append(p)

        # Figs. 13 and 14: R1 - R2 and tau/P right after the amplitude is reduced.
        for fname, key, ylabel in (("fig13_fabric_anisotropy.png", "fabric_anisotropy", "R1 − R2"),
                                   ("fig14_stress_anisotropy.png", "stress_anisotropy", "τ/P")):
            fig = new_fig()
            ax = fig.add_subplot(1, 1, 1)
            shade_fragile(ax, [pds[s] for s in seeds], phi_f, all_gammas)
            # tau/P only where P is resolved (issue 14 item 8): an unjammed point's P is noise, and
            # dividing by it gave tau/P of -70 ... +420 in the first quick run.
            usable = pressure_resolved if key == "stress_anisotropy" else None
            seed_curves(ax, rows, phi_f, 0.0, key, "k", "θ = 0", usable=usable)
            seed_curves(ax, rows, phi_f, PI / 2, key, "tab:red", "θ = π/2", usable=usable)
            note = "; points with P below its noise floor left out" if usable else ""
            ax.set(xscale="log", xlabel="γ0_I", ylabel=ylabel)
            ax.set_title(f"{ylabel} at φ = {phi_f} ({tag})\nshaded: F{note}", fontsize=9)
            ax.legend(fontsize="small")
            written.append(save(fig, out, fname))

        numbers.update(main_numbers(mode, rows, pds, seeds, all_gammas))
        numbers["thresholds"] = {"g_th": G_TH, "eta_th": ETA_TH, "phi_f": phi_f}

    # Fig. 10: phi_iso and phi_SJ against mu.
    mu_sweeps = [w for w in sweeps if w.group == "mu"]
    if mu_sweeps:
        by_mu: dict = {}
        for w in mu_sweeps:  # the small- and large-amplitude sweeps of one (mu, seed) share one entry
            pd = src.phase_diagram(w, mode.g_th, mode.eta_th)
            if not pd["labels"]:
                continue
            entry = dict(by_mu.setdefault(w.mu, {}).setdefault(w.seed, {"thresholds": []}))
            by_mu[w.mu][w.seed]["thresholds"] = entry["thresholds"] + pd["thresholds"]
        if rows and not any(close(mu, 1.0) for mu in by_mu):  # mu = 1 from the main (+ large) sweeps
            by_mu[1.0] = {s: {"thresholds": pds[s]["thresholds"]} for s in seeds}
        by_mu = {mu: sorted(v.items()) for mu, v in by_mu.items()}
        fig = new_fig()
        ax = fig.add_subplot(1, 1, 1)
        numbers["mu"] = {}
        numbers["mu_seeds"] = {f"{mu:g}": [s for s, _ in v] for mu, v in by_mu.items()}
        mus = sorted(by_mu)
        for key, color, label in (("phi_iso", "k", "φ_iso"), ("phi_sj", "tab:green", "φ_SJ")):
            ms, es, mids, mid_es = [], [], [], []
            for mu in mus:
                g = mode.mu_gammas[0] if key == "phi_iso" else mode.mu_gammas[-1]
                vals = [thresholds(pd, g, 0.0) for _, pd in by_mu[mu]]
                m, e, c = mean_std(vals)
                ms.append(m)
                es.append(e if np.isfinite(e) else 0)
                numbers["mu"].setdefault(f"{mu:g}", {})[key] = [m, e, c, vals]
                # The same crossings at their grid intervals' middles (bracket_midpoint: the
                # interpolation sits at the liquid end of a jump); mu = 1 comes from the main grid.
                grid = mode.phis if close(mu, 1.0) and not any(w.mu == mu for w in mu_sweeps) else mode.mu_phis
                mv = [bracket_midpoint(grid, v) if v is not None else None for v in vals]
                mm, me, mc = mean_std(mv)
                mids.append(mm)
                mid_es.append(me if np.isfinite(me) else 0)
                numbers["mu"][f"{mu:g}"][f"{key}_mid"] = [mm, me, mc, mv]
            ax.errorbar(mus, ms, yerr=es, fmt="o-", color=color, ms=5, capsize=3, label=f"{label} (interpolated)")
            ax.errorbar(mus, mids, yerr=mid_es, fmt="s--", color=color, ms=5, mfc="none", capsize=3, lw=0.8,
                        label=f"{label} (grid intervals' middles)")
        ax.set(xscale="symlog", xlabel="μ", ylabel="φ",
               title=f"Fig. 10: φ_iso (γ0_I = {mode.mu_gammas[0]:g}) and φ_SJ (γ0_I = {mode.mu_gammas[-1]:g}); N = {n}")
        ax.set_xscale("symlog", linthresh=0.1)
        ax.legend(fontsize="small")
        written.append(save(fig, out, "fig10_phi_vs_mu.png"))

    # Fig. 11: gamma0_min(phi) for several Nc_I.
    nc_sweeps = [w for w in sweeps if w.group == "nc"]
    if nc_sweeps and rows:
        fig = new_fig()
        ax = fig.add_subplot(1, 1, 1)
        numbers["nc"] = {}
        sets = {k: {w.seed: rr for w in nc_sweeps if w.key == k and (rr := src.results(w))}
                for k in sorted({w.key for w in nc_sweeps})}
        sets[mode.nc_i] = {s: [r for r in rr if any(close(r["phi"], p) for p in mode.nc_phis)
                               and any(close(r["gamma0_initial"], g) for g in mode.nc_gammas)
                               and any(close(r["theta"], t) for t in mode.nc_thetas)] for s, rr in rows.items()}
        numbers["nc_seeds"] = {f"{int(k)}": list(v) for k, v in sets.items()}
        for k in sorted(sets):
            ms, es = [], []
            for phi in mode.nc_phis:
                vals = [gamma_min(rr, phi, mode.nc_thetas, G_TH) for rr in sets[k].values()]
                m, e, c = mean_std(vals)
                ms.append(m)
                es.append(e if np.isfinite(e) else 0)
                numbers["nc"].setdefault(f"{int(k)}", {})[f"{phi:g}"] = [m, e, c, vals]
            ax.errorbar(mode.nc_phis, ms, yerr=es, fmt="o-", ms=4, capsize=2, label=f"Nc_I = {int(k)}")
        ax.set(yscale="log", xlabel="φ", ylabel="γ0,min",
               title=f"Fig. 11: smallest γ0_I that jams for every θ ({tag})")
        ax.legend(fontsize="small")
        written.append(save(fig, out, "fig11_gamma_min_vs_nc.png"))
    return numbers


def gamma_min(rows, phi, thetas, g_th=G_TH):
    """The smallest gamma0_I above which G' > G_th for every theta (paper App. C); nan if none."""
    gs = sorted({r["gamma0_initial"] for r in pick(rows, phi=phi)})
    solid = []
    for g in gs:
        vals = [one(rows, phi=phi, gamma=g, theta=t) for t in thetas]
        solid.append(all(v is not None and v["storage_modulus"] > g_th for v in vals))
    best = float("nan")
    for i in range(len(gs) - 1, -1, -1):
        if not solid[i]:
            break
        best = gs[i]
    return best


def bracket_midpoint(grid, value):
    """The middle of the grid interval that holds a crossing (None for none). Where G' jumps from the
    noise to a solid value across one interval, the linear interpolation of the crossing of G_th sits
    at the interval's liquid end; with nothing known inside the interval its middle is the unbiased
    reading (docs/VALIDATION.md, "The verdicts")."""
    ab = grid_interval(grid, value)
    return 0.5 * (ab[0] + ab[1]) if ab else None


def phi_iso_sj(pds, seeds, gammas, grid=None) -> dict:
    g_small, g_large = min(gammas), max(gammas)
    iso, iso_mid = [], []
    for s in seeds:
        v = [thresholds(pds[s], g_small, t["theta"]) for t in pds[s]["thresholds"] if close(t["gamma0_initial"], g_small)]
        v = [x for x in v if x is not None]
        iso.append(float(np.mean(v)) if v else None)
        mids = [bracket_midpoint(grid, x) for x in v]
        iso_mid.append(float(np.mean(mids)) if mids and None not in mids else None)
    sj = [thresholds(pds[s], g_large, 0.0) for s in seeds]
    sj_mid = [bracket_midpoint(grid, x) for x in sj]
    return {"phi_iso": mean_std(iso) + (iso,), "phi_sj": mean_std(sj) + (sj,), "gamma_small": g_small,
            "gamma_large": g_large, "phi_iso_mid": mean_std(iso_mid) + (iso_mid,),
            "phi_sj_mid": mean_std(sj_mid) + (sj_mid,)}


def merge_large(pd: dict, pd_large: dict, rows_large: list, g_th: float = G_TH, eta_th: float = ETA_TH) -> dict:
    """The main sweep's phase diagram extended by the amplitudes run at a lower omega. The daemon
    classifies each sweep on its own, taking G'0 from the smallest amplitude present; for the
    large-amplitude sweep that is the wrong G'0, so J and SJ are re-decided with the main sweep's
    G'0 (the rule of MODEL.md §9, unchanged)."""
    g0 = {round(l["phi"], 9): l["storage_modulus_zero"] for l in pd["labels"]}
    labels = list(pd["labels"])
    for l in pd_large["labels"]:
        l = dict(l)
        z = g0.get(round(l["phi"], 9))
        if z is not None and l["phase"] in ("J", "SJ"):
            l["phase"] = "J" if z > g_th else "SJ"
            l["storage_modulus_zero"] = z
        labels.append(l)
    dst = []
    for d in pd["dst"]:
        d = dict(d)
        if d["gamma_dst"] is None:  # eta never exceeded eta_th below: does it at the large amplitudes?
            hits = sorted(r["gamma0_initial"] for r in rows_large
                          if close(r["phi"], d["phi"]) and close(r["theta"], d["theta"]) and r["viscosity"] > eta_th)
            d["gamma_dst"] = hits[0] if hits else None
        dst.append(d)
    return dict(pd, labels=labels, dst=dst, thresholds=pd["thresholds"] + pd_large["thresholds"])


def main_numbers(mode, rows, pds, seeds, all_gammas) -> dict:
    out: dict = {}
    gs = sorted(all_gammas)
    # The fragile window at mode.phi_f and the onset of G' > G_th for theta = 0 and pi/2.
    win = {}
    for s in seeds:
        f = [g for g in gs if label_at(pds[s], mode.phi_f, g) == "F"]
        onset = {}
        for th in (0.0, PI / 2):
            sol = [g for g in gs if (r := one(rows[s], phi=mode.phi_f, gamma=g, theta=th)) and r["storage_modulus"] > mode.g_th]
            onset[theta_name(th)] = min(sol) if sol else None
        win[s] = {"F": f, "labels": [label_at(pds[s], mode.phi_f, g) for g in gs], "onset": onset}
    out["fragile_window"] = {"gammas": gs, "per_seed": win}
    # gamma_DST at mode.phi_f and the eta jump there (theta = 0).
    dst = {}
    for s in seeds:
        d = {theta_name(x["theta"]): x["gamma_dst"] for x in pds[s]["dst"] if close(x["phi"], mode.phi_f)}
        jump = None
        g_dst = d.get("0")
        if g_dst is not None and g_dst > gs[0]:
            before = one(rows[s], phi=mode.phi_f, gamma=gs[gs.index(min(gs, key=lambda g: abs(g - g_dst))) - 1], theta=0.0)
            at = one(rows[s], phi=mode.phi_f, gamma=g_dst, theta=0.0)
            if before and at and before["viscosity"] > 0:
                jump = at["viscosity"] / before["viscosity"]
            elif before and at:
                jump = float("inf")
        dst[s] = {"gamma_dst": d, "eta_jump_theta0": jump}
    out["dst_at_phi_f"] = dst
    # Softening above 0.84 and flat eta above phi_iso: the densest phi of the sweep.
    dense = max(mode.phis)
    soft = {}
    for s in seeds:
        rr = sorted(pick(rows[s], phi=dense, theta=0.0), key=lambda r: r["gamma0_initial"])
        if rr:
            gp = [r["storage_modulus"] for r in rr]
            eta = [r["viscosity"] for r in rr]
            soft[s] = {"gp_first": gp[0], "gp_last": gp[-1], "gp_min": min(gp),
                       "eta_max_over_min": (max(eta) / min(eta)) if min(eta) > 0 else None}
    out["dense"] = {"phi": dense, "per_seed": soft}
    # Re-entrance (G' > th -> < th -> > th with gamma0_I at theta = 0) near phi_iso.
    reent = {}
    for phi in mode.phis:
        flags = []
        for s in seeds:
            rr = sorted(pick(rows[s], phi=phi, theta=0.0), key=lambda r: r["gamma0_initial"])
            sol = [r["storage_modulus"] > mode.g_th for r in rr]
            seq = [x for i, x in enumerate(sol) if i == 0 or x != sol[i - 1]]
            flags.append(seq[:3] == [True, False, True])
        reent[f"{phi:g}"] = flags
    out["reentrant"] = reent
    return out


def _shrink(path: str, limit: int = 150_000) -> None:
    """Keeps a PNG of shearjam.plot under ~150 KB for the docs: an oversize one is re-encoded with
    a 128-colour palette (the plots have few colours; nothing is re-drawn)."""
    size = os.path.getsize(path)
    if size > limit:
        try:
            from PIL import Image
            Image.open(path).convert("RGB").quantize(colors=128).save(path, optimize=True)
        except ImportError:
            pass
    log(f"wrote {path} ({size // 1024} KB -> {os.path.getsize(path) // 1024} KB)")


def print_table(numbers: dict) -> None:
    iso = numbers.get("main_phi_iso_sj", {})
    print("\n## numbers (mean ± standard error over seeds)")
    if iso:
        print(f"phi_iso (main sweep, gamma0_I = {iso['gamma_small']:g}): {fmt_pm(*iso['phi_iso'][:3])}"
              f"  per seed {iso['phi_iso'][3]}")
        print(f"phi_SJ  (main sweep, gamma0_I = {iso['gamma_large']:g}, theta = 0): "
              f"{fmt_pm(*iso['phi_sj'][:3])}  per seed {iso['phi_sj'][3]}")
    for mu, v in sorted(numbers.get("mu", {}).items(), key=lambda kv: float(kv[0])):
        print(f"mu = {mu}: phi_iso {fmt_pm(*v['phi_iso'][:3])} {v['phi_iso'][3]}, "
              f"phi_SJ {fmt_pm(*v['phi_sj'][:3])} {v['phi_sj'][3]}")
    fw = numbers.get("fragile_window")
    if fw:
        print(f"fragile window at phi = {numbers.get('thresholds', {}).get('phi_f')}, gammas {fw['gammas']}:")
        for s, v in fw["per_seed"].items():
            print(f"  seed {s}: labels {v['labels']}  onset of G' > G_th {v['onset']}")
    for s, v in numbers.get("theta_scan", {}).items():
        th = np.array([a for a, _ in v])
        gp = np.array([b for _, b in v])
        print(f"G'(theta) seed {s}: " + ", ".join(f"{theta_name(a)}: {b:.3g}" for a, b in zip(th, gp)))
    for s, v in numbers.get("dst_at_phi_f", {}).items():
        print(f"gamma_DST at phi_f, seed {s}: {v['gamma_dst']}, eta jump (theta = 0) {v['eta_jump_theta0']}")
    d = numbers.get("dense")
    if d:
        for s, v in d["per_seed"].items():
            print(f"phi = {d['phi']}, seed {s}: G' {v['gp_first']:.3g} (smallest gamma0_I) -> {v['gp_last']:.3g} "
                  f"(largest), min {v['gp_min']:.3g}; eta max/min {v['eta_max_over_min']}")
    for phi, flags in numbers.get("reentrant", {}).items():
        if any(flags):
            print(f"re-entrant at phi = {phi}: seeds {flags}")
    for k, v in numbers.get("nc", {}).items():
        print(f"gamma0_min, Nc_I = {k}: " + ", ".join(f"phi {p}: {fmt_pm(*x[:3])}" for p, x in v.items()))


def run_and_export(client, mode: Mode, todo: list[Sweep], folder: str, info: dict, args) -> dict:
    """Waits for the submitted sweeps, exporting each to the campaign folder as soon as it has
    finished (every --export-every minutes), so that a long campaign leaves committed data behind
    as it goes. When waiting stops early (--wait-minutes), the unfinished sweeps are exported too,
    marked incomplete: a rerun runs them again (the daemon's deduplication makes that cheap on the
    same database; on a fresh machine their points are computed again)."""
    ids = oscillation_children(client, [w.job["id"] for w in todo]) + [w.job["id"] for w in todo]
    exported: set[str] = set()
    t0 = time.monotonic()
    jobs: dict = {}
    while True:
        left = 60 * args.wait_minutes - (time.monotonic() - t0) if args.wait_minutes else 0
        step = 60 * args.export_every if args.export_every else 0
        budget = min(x for x in (left, step) if x > 0) if (left > 0 or step > 0) else 0
        jobs = wait_jobs(client, ids, f"{mode.name} sweeps", max_seconds=budget)
        for w in todo:
            key = sweep_key(w)
            state = jobs[w.job["id"]]["state"]
            if key in exported or state not in TERMINAL:
                continue
            # A sweep whose only failures are numerical ones is finished: a rerun would fail the same way.
            failed = [] if state == "SUCCEEDED" else numerical_failures(client, w.job["id"])
            if failed is not None:
                log(f"exported {export_sweep(client, mode, w, folder, info, complete=True, failed=failed)}"
                    + (f" ({len(failed)} points stopped with a numerical failure)" if failed else ""))
                exported.add(key)
        if all(j["state"] in TERMINAL for j in jobs.values()):
            break
        if args.wait_minutes and time.monotonic() - t0 >= 60 * args.wait_minutes:
            break
    for w in todo:
        if sweep_key(w) not in exported and client.results(sweep_id=w.job["id"]):
            log(f"exported (incomplete) {export_sweep(client, mode, w, folder, info, complete=False)}")
    return jobs


def main(argv=None) -> int:
    args = parse_args(argv)
    mode = next(m for m in MODES.values() if getattr(args, m.name))
    if args.seeds:
        mode = replace(mode, seeds=tuple(int(s) for s in args.seeds.split(",")), mu_seeds=(), nc_seeds=(),
                       extra_theta_seeds=tuple(int(s) for s in args.seeds.split(",")))
    if args.n:
        mode = replace(mode, n=args.n)
    if args.omega:
        mode = replace(mode, omega=args.omega)
    if args.large_omega:
        mode = replace(mode, large_omega=args.large_omega)
    if args.dphi:
        mode = replace(mode, dphi=args.dphi)
    groups = set(args.groups.split(","))
    sweeps = plan(mode, groups)
    folder = args.data or os.path.join(REPO, "docs", "data", "campaign", mode.name)
    if args.estimate:
        estimate(mode, sweeps, args.rate, folder)
        return 0
    client, local = connect(args)
    try:
        info = client.server_info()
        for w in sweeps:
            if already_done(folder, w, mode, info["engine_version"]):
                w.job = {"id": sweep_key(w), "archived": True}
        todo = [w for w in sweeps if not w.job.get("archived")]
        log(f"{len(sweeps) - len(todo)} of {len(sweeps)} sweeps are complete in {folder} "
            f"(engine {info['engine_version']}): not run again")
        submit(client, mode, todo, args.priority_boost)
        jobs = run_and_export(client, mode, todo, folder, info, args)
        bad = [j for j in jobs.values() if j["state"] in ("FAILED", "CANCELLED") and j["kind"] != "SWEEP"]
        unfinished = sum(j["state"] not in TERMINAL for j in jobs.values())
        for j in bad[:10]:
            log(f"job {j['id']} {j['state']}: {j['error']}")
        osc = [j for j in jobs.values() if j["kind"] == "OSCILLATION" and j["state"] == "SUCCEEDED"]
        steps = sum(int(j["progress"].get("step", 0)) for j in osc)
        log(f"{len(osc)} points run here; daemon wall time {sum(wall_seconds(j) for j in osc):.0f} job-s, "
            f"{steps * mode.n:.3g} particle-steps (oscillations only)")
        numbers = draw(folder, mode, sweeps, args.out)
        numbers["failed_jobs"] = [{"id": j["id"], "state": j["state"], "error": j["error"]} for j in bad]
        numbers["sweep_ids"] = {sweep_key(w): w.job["id"] for w in sweeps}
        numbers["particle_steps_this_run"] = steps * mode.n
        path = os.path.join(args.out, f"numbers_{mode.name}.json")
        with open(path, "w") as f:
            json.dump(numbers, f, indent=1, default=float)
        print_table(numbers)
        print(f"\nfigures: {len(numbers['figures'])} files in {args.out}; numbers: {path}")
        if unfinished:
            print(f"{unfinished} jobs were still unfinished: the figures are partial; rerun to complete them")
        return 0 if not bad and not unfinished else 4
    finally:
        client.close()
        if local is not None:
            local.stop()


def draw(folder: str, mode: Mode, sweeps: list[Sweep], out: str) -> dict:
    """The figures and numbers from the campaign folder alone (what figures.py does, too), plus the
    headline numbers in out/paper_numbers.json."""
    archive = Archive(folder)
    numbers = figures(archive, mode, sweeps, out)
    numbers["engine_versions"] = archive.engine_versions()
    headline = paper_numbers(numbers, asdict(mode))
    for v in headline.values():
        v["engine_versions"] = numbers["engine_versions"]
    headline.update(bisection_numbers(folder, asdict(mode)))  # they carry their own engine versions
    # Fig. 5 against omega (loop_rate.py), where the folder has its runs.
    runs = sorted(glob.glob(os.path.join(folder, "loop_rate", "*.json")))
    if runs:
        import loop_rate  # late: it imports this module (for one)
        data = loop_rate.load(runs)
        table = loop_rate.summarize(data)
        path = os.path.join(out, "fig05_rate.png")
        loop_rate.draw_summary(data, table, path)
        _shrink(path)
        numbers["figures"].append(path)
        numbers["loop_rate"] = table
        headline.update(loop_rate.paper_numbers(data, table))
    with open(os.path.join(out, "paper_numbers.json"), "w") as f:
        json.dump(headline, f, indent=1, default=float)
        f.write("\n")
    return numbers


if __name__ == "__main__":
    sys.exit(main())
