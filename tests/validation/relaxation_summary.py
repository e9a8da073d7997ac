#!/usr/bin/python3
"""Tables and figure of the relaxation-criterion study (docs/VALIDATION.md, "Relaxation").

Reads the CSV rows of tests/validation/relaxation_scan (docs/data/relaxation_*.csv), prints one
markdown table row per criterion (mean +- standard deviation over seeds) and writes
docs/relaxation.png. phi_th is the issue-17 definition: the smallest phi of the grid from which
G' > 1e-3 at every larger phi of the grid (gamma0_I = 1e-3). The grid is 0.79, 0.795, ..., 0.84 for
every criterion: rows beyond 0.84 (the N = 1000 seeds 4 and 5 run on to 0.85 to time the whole
0.75 -> 0.85 preparation) are left out here, so that every criterion is judged on the same grid.

    /usr/bin/python3 tests/validation/relaxation_summary.py docs/data/relaxation_*.csv
"""
import collections
import csv
import statistics
import sys

KEY = ("n", "tol", "tth", "dphi", "check", "minimize")
PHI_MAX = 0.84  # the common grid's last point


def phi_th(rows):
    rows = sorted(rows, key=lambda r: float(r["phi"]))
    for i in range(len(rows)):
        if all(float(x["storage_modulus"]) > 1e-3 for x in rows[i:]):
            return float(rows[i]["phi"])
    return None


def wait_below_jamming(rows):
    """The mean relaxation per increment in t0 (steps x dt, dt = 0.05 in every run here)
    over the increments from phi_th - 0.015 to phi_th - 0.005: how long the unjammed disks
    evolved per compression just before they jammed. None when that window leaves the grid."""
    pt = phi_th(rows)
    if pt is None:
        return None
    at = {round(float(r["phi"]), 4): r for r in rows}
    lo, hi = round(pt - 0.015, 4), round(pt - 0.005, 4)
    if lo not in at or hi not in at:
        return None
    increments = (hi - lo) / float(rows[0]["dphi"])
    return (int(at[hi]["relax_steps_total"]) - int(at[lo]["relax_steps_total"])) / increments * 0.05


def per_seed(rows, phi=0.83):
    groups = collections.defaultdict(list)
    for r in rows:
        if float(r["phi"]) <= PHI_MAX + 1e-9:
            groups[tuple(r[k] for k in KEY)].append(r)
    out = {}
    for key, rs in groups.items():
        seeds = {}
        for s in sorted({r["seed"] for r in rs}, key=int):
            mine = [r for r in rs if r["seed"] == s]
            at = {round(float(r["phi"]), 4): r for r in mine}
            if len(mine) < 11 or phi not in at:
                continue  # an unfinished seed
            last = max(mine, key=lambda r: float(r["phi"]))
            seeds[int(s)] = {
                "phi_th": phi_th(mine),
                "g": float(at[phi]["storage_modulus"]),
                "z": float(at[phi]["z"]),
                "p": float(at[phi]["pressure"]),
                "steps": int(last["relax_steps_total"]),
                "steps_max": int(last["relax_steps_max"]),
                "seconds": float(last["prep_seconds"]),
                "wait": wait_below_jamming(mine),
            }
        if seeds:
            out[key] = seeds
    return out


def mean_sd(xs):
    xs = [x for x in xs if x is not None]
    if not xs:
        return float("nan"), float("nan")
    return statistics.mean(xs), (statistics.stdev(xs) if len(xs) > 1 else 0.0)


def label(key):
    n, tol, tth, dphi, check, minimize = key
    return f"N={n} tol={tol} T_th={tth} dphi={dphi} check={check}{'' if minimize == '1' else ' no-FIRE'}"


def main(paths):
    rows = []
    for p in paths:
        with open(p) as f:
            rows += list(csv.DictReader(f))
    data = per_seed(rows)
    print("| N | tolerance | T_th | Δφ | check interval | FIRE | seeds | φ_th | G′₀(0.83) | Z(0.83) | P(0.83) | relaxation steps 0.75→0.84 | longest |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    order = sorted(data, key=lambda k: (int(k[0]), k[5], k[4], float(k[3]), float(k[2]), -float(k[1])))
    for key in order:
        d = data[key]
        cells = []
        for name, fmt in (("phi_th", "%.4f"), ("g", "%.4f"), ("z", "%.3f"), ("p", "%.5f"), ("steps", "%.3g"), ("steps_max", "%.3g")):
            m, s = mean_sd([v[name] for v in d.values()])
            cells.append((fmt % m) + " ± " + (fmt % s) if name not in ("steps", "steps_max") else fmt % m)
        n, tol, tth, dphi, check, minimize = key
        print(f"| {n} | {tol} | {tth} | {dphi} | {check} | {'yes' if minimize == '1' else 'no'} | {len(d)} | " + " | ".join(cells) + " |")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(15, 7.5))
    axes = axes.ravel()
    for n, colour in (("256", "C0"), ("1000", "C3")):
        keys = sorted((k for k in data if k[0] == n and k[2] == "1e-08" and k[3] == "0.0001" and k[4] == "10" and k[5] == "1"),
                      key=lambda k: float(k[1]))
        if not keys:
            continue
        tols = [float(k[1]) for k in keys]
        for ax, name in zip(axes, ("phi_th", "g", "z", "steps")):
            ms = [mean_sd([v[name] for v in data[k].values()]) for k in keys]
            ax.errorbar(tols, [m for m, _ in ms], yerr=[s for _, s in ms], marker="o", color=colour, capsize=3,
                        label=f"N = {n} (mean ± sd, {min(len(data[k]) for k in keys)}+ seeds)")
            for k in keys:  # the seeds themselves
                ax.plot([float(k[1])] * len(data[k]), [v[name] for v in data[k].values()], ".", color=colour, alpha=0.35)
    # The wait below jamming: phi_th against the shortest relaxation an increment can have
    # (check_interval steps), at two temperature thresholds.
    ax = axes[4]
    for tth, colour in (("1e-08", "C0"), ("1e-10", "C1")):
        keys = sorted((k for k in data if k[0] == "256" and k[1] == "0.0001" and k[2] == tth and k[3] == "0.0001" and k[5] == "1"),
                      key=lambda k: int(k[4]))
        if not keys:
            continue
        xs = [int(k[4]) * 0.05 for k in keys]
        ms = [mean_sd([v["phi_th"] for v in data[k].values()]) for k in keys]
        ax.errorbar(xs, [m for m, _ in ms], yerr=[s for _, s in ms], marker="s", color=colour, capsize=3, label=f"T_th = {tth}")
        for x, k in zip(xs, keys):
            ax.plot([x] * len(data[k]), [v["phi_th"] for v in data[k].values()], ".", color=colour, alpha=0.35)
    ax.set_xscale("log")
    ax.set_xlabel("shortest relaxation per increment (check_interval × dt, t0)")
    ax.set_title("φ_th against the wait, N = 256")
    ax.legend(fontsize=7)
    # Every criterion and both N on one axis: phi_th of each seed against how long its unjammed
    # disks evolved per increment just before they jammed (wait_below_jamming).
    ax = axes[5]
    groups = (("N = 256, T_th scan (check 10)", lambda k: k[0] == "256" and k[1] == "0.0001" and k[3] == "0.0001" and k[4] == "10" and k[5] == "1", "C0", "o"),
              ("N = 256, check interval ≥ 100", lambda k: k[0] == "256" and k[1] == "0.0001" and k[3] == "0.0001" and int(k[4]) >= 100 and k[5] == "1", "C1", "s"),
              ("N = 256, Δφ = 5e-5", lambda k: k[0] == "256" and k[3] == "5e-05", "C2", "^"),
              ("N = 1000, default", lambda k: k[0] == "1000", "C3", "D"))
    for lab, sel, colour, marker in groups:
        pts = [(v["wait"], v["phi_th"]) for k in data if sel(k) for v in data[k].values() if v["wait"] is not None]
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker, color=colour, alpha=0.7, label=lab)
    ax.set_xscale("log")
    ax.set_xlabel("mean wait per increment over φ_th − 0.015 … φ_th − 0.005 (t0)")
    ax.set_title("φ_th against the wait before jamming (seeds)")
    ax.legend(fontsize=7)
    titles = ("φ_th (γ0_I = 1e-3)", "G′₀ at φ = 0.83", "Z at φ = 0.83", "relaxation steps, 0.75 → 0.84")
    for ax, t in zip(axes[:4], titles):
        ax.set_xscale("log")
        ax.set_xlabel("force_balance_tolerance")
        ax.set_title(t)
    axes[3].set_yscale("log")
    axes[0].legend(fontsize=7)
    fig.suptitle("Relaxation criterion T < 1e-8 and max net force/torque < tol × <f_n> (Δφ = 1e-4, ω = 1e-2, Nc = 4 + 2)", fontsize=9)
    fig.tight_layout()
    fig.savefig("docs/relaxation.png", dpi=90)


if __name__ == "__main__":
    main(sys.argv[1:])
