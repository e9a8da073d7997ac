#!/usr/bin/python3
"""Fig. 5's plateau against the rate: is sigma ~ 0 on the fragile loop's plateau at a slow enough omega?

    SHEARJAMD=build/server/shearjamd SHEARJAM_PROTO_PATH=build/python nice -n 19 /usr/bin/python3 \\
        tests/validation/loop_rate.py --data docs/data/campaign/campaign --seed 1 \\
        --omegas 0.01,0.005,0.0025,0.00125,0.000625,0.0003125 \\
        --out docs/data/campaign/campaign/loop_rate/loop_rate_n1000_s1.json --figure seed1.png
    /usr/bin/python3 tests/validation/loop_rate.py summary docs/data/campaign/campaign/loop_rate/*.json --figure F.png

figures.py draws the summary (fig05_rate.png) and its paper_numbers.json entries from the
campaign folder's loop_rate/ files.

The paper's Fig. 5 (omega = 1e-4) shows a fragile state's last initial cycle with sigma ~ 0 over a
range of strain; the campaign's loop (omega = 1e-2) has the plateau but not sigma ~ 0 on it
(docs/VALIDATION.md). This reruns the campaign's fragile point (its main sweep's preparation and
oscillation spec, --phi and --gamma0 defaulting to the mode's phi_f and gamma_f, theta = 0) at each
--omegas, and measures on the last initial cycle: the peak |sigma|, the median |sigma| on the
plateau (--plateau, in gamma), and that median over gamma0_I omega (the peak strain rate): a
viscous stress, eta gamma-dot, keeps the last ratio fixed as omega falls, a rate-independent one
(friction, the paper's picture) keeps the median itself fixed. The run at the campaign's own omega
must give the committed G' to the bit (the same specs on the same engine): a check that the rerun
is the campaign's point.

The preparation is submitted with phi as its only target, which does not change its path (the
compression does not depend on the targets, docs/MODEL.md §7); on a daemon that holds the
campaign's preparation it is a new job all the same (other targets, other spec).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from campaign_data import Archive  # noqa: E402
from reproduce_paper import one  # noqa: E402
from sj_common import add_daemon_args, close, connect, fetch_loop, log, mean_std, wait_jobs  # noqa: E402

import numpy as np  # noqa: E402

FORMAT = "shearjam-loop-rate/1"


def plateau_stats(samples: list, cycle: int, plateau: tuple[float, float]) -> dict:
    """Peak |sigma| and median |sigma| over plateau[0] < gamma < plateau[1] on one cycle's loop
    samples (fetch_loop's dicts)."""
    a = np.array([(s["gamma"], s["shear_stress"]) for s in samples if s["cycle"] == cycle])
    if not len(a):
        return {"samples": 0}
    on = (a[:, 0] > plateau[0]) & (a[:, 0] < plateau[1])
    peak = float(np.max(np.abs(a[:, 1])))
    median = float(np.median(np.abs(a[on, 1]))) if on.any() else float("nan")
    return {"samples": int(len(a)), "plateau_samples": int(on.sum()), "peak_abs_sigma": peak,
            "plateau_median_abs_sigma": median, "plateau_over_peak": median / peak if peak > 0 else float("nan")}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["summary"]:
        return summary(argv[1:])
    add_daemon_args(p)
    p.add_argument("--data", required=True, help="the campaign folder (its main sweep of --seed gives the specs)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--phi", type=float, help="default: the mode's phi_f")
    p.add_argument("--gamma0", type=float, help="gamma0_I; default: the mode's gamma_f")
    p.add_argument("--theta", type=float, default=0.0)
    p.add_argument("--omegas", default="0.01,0.005,0.0025,0.00125")
    p.add_argument("--plateau", type=float, nargs=2, default=(0.03, 0.2), metavar=("LO", "HI"),
                   help="the plateau's strain range (default 0.03 0.2, Fig. 5's)")
    p.add_argument("--priority", type=int, default=50)
    p.add_argument("--out", required=True, help="JSON file to write")
    p.add_argument("--figure", help="PNG of the loops, sigma over the peak against gamma")
    args = p.parse_args(argv)

    arch = Archive(args.data)
    recs = [r for r in arch.records.values() if r["sweep"]["group"] == "main" and r["sweep"]["seed"] == args.seed]
    if not recs:
        p.error(f"--data {args.data}: no main sweep of seed {args.seed}")
    rec = recs[0]
    mode = rec["mode"]
    phi = args.phi if args.phi is not None else mode["phi_f"]
    gamma0 = args.gamma0 if args.gamma0 is not None else mode["gamma_f"]
    spec = rec["provenance"]["sweep_spec"]["sweep"]
    prep = dict(spec["preparation"], phi_targets=[phi])
    osc = {k: v for k, v in spec["oscillation"].items() if v is not None}
    omegas = [float(x) for x in args.omegas.split(",")]
    committed = one(rec["rows"], phi=phi, gamma=gamma0, theta=args.theta)

    client, daemon = connect(args)
    try:
        pj = client.submit({"preparation": prep}, priority=args.priority)
        log(f"preparation {pj['id']} (N = {prep['n']}, seed {prep['seed']}, to phi = {phi})")
        jobs = {}
        for w in omegas:
            o = dict(osc, omega=w, gamma0_initial=gamma0, theta=args.theta,
                     preparation={"job_id": pj["id"], "phi": phi})
            jobs[w] = client.submit({"oscillation": o}, priority=args.priority)
            log(f"omega = {w:g}: job {jobs[w]['id']}")
        done = wait_jobs(client, [pj["id"]] + [j["id"] for j in jobs.values()], "loop rate")
        runs = []
        for w, j in jobs.items():
            entry = {"omega": w, "job_id": j["id"], "state": done[j["id"]]["state"]}
            if entry["state"] == "SUCCEEDED":
                row = next(r for r in client.results(phi=phi, gamma0_initial=gamma0, omega=w) if r["job_id"] == j["id"])
                entry.update({k: row[k] for k in ("storage_modulus", "loss_modulus", "viscosity", "pressure", "steps")})
                samples = fetch_loop(client, j["id"])
                last = osc["cycles_initial"] - 1
                entry.update(plateau_stats(samples, last, tuple(args.plateau)))
                entry["plateau_over_rate"] = entry["plateau_median_abs_sigma"] / (gamma0 * w)
                if committed is not None and close(w, committed["omega"]):
                    entry["same_bits_as_committed"] = row["storage_modulus"] == committed["storage_modulus"]
                entry["loop"] = [[x["cycle"], float(f"{x['gamma']:.7g}"), float(f"{x['shear_stress']:.7g}")]
                                 for x in samples if x["cycle"] == last]  # 7 digits, as the campaign files
            else:
                entry["error"] = done[j["id"]].get("error", "")
            runs.append(entry)
            log(f"omega = {w:g}: " + ", ".join(f"{k} {entry[k]:.4g}" for k in
                                               ("storage_modulus", "peak_abs_sigma", "plateau_median_abs_sigma",
                                                "plateau_over_peak", "plateau_over_rate") if k in entry))
        info = client.server_info()
    finally:
        if daemon:
            daemon.stop()

    out = {"format": FORMAT, "seed": args.seed, "n": prep["n"], "phi": phi, "gamma0_initial": gamma0,
           "theta": args.theta, "plateau": list(args.plateau), "preparation": prep, "oscillation": osc,
           "engine_version": info.get("engine_version"), "committed_point": committed and
           {k: committed[k] for k in ("job_id", "omega", "storage_modulus")}, "runs": runs}
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(out, f, separators=(",", ":"))  # compact, as the campaign's files
    log(f"wrote {args.out}")
    if args.figure:
        draw(out, args.figure)
        log(f"wrote {args.figure}")
    return 0


def draw(data: dict, path: str) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.5, 4.0), dpi=90)
    FigureCanvasAgg(fig)
    ax, bx = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    ok = [r for r in data["runs"] if r.get("loop")]
    for r in ok:
        a = np.array(r["loop"])
        ax.plot(a[:, 1], a[:, 2] / r["peak_abs_sigma"], lw=1, label=f"ω = {r['omega']:g}")
    ax.axvspan(*data["plateau"], color="0.92", lw=0)
    ax.axhline(0, color="0.7", lw=0.8)
    ax.set(xlabel="γ", ylabel="σ / max|σ|", title="last initial cycle")
    ax.legend(fontsize="small")
    w = np.array([r["omega"] for r in ok])
    bx.loglog(w, [r["plateau_median_abs_sigma"] for r in ok], "o-", label="median |σ| on the plateau")
    bx.loglog(w, [r["peak_abs_sigma"] for r in ok], "s-", label="peak |σ|")
    if len(w):
        ref = ok[0]["plateau_median_abs_sigma"] * w / w[0]
        bx.loglog(w, ref, "k:", lw=0.8, label="∝ ω (viscous)")
    bx.set(xlabel="ω", ylabel="σ [k_n]", title="plateau against rate")
    bx.legend(fontsize="small")
    fig.suptitle(f"Fig. 5 against ω: N = {data['n']}, φ = {data['phi']}, γ0_I = {data['gamma0_initial']}, "
                 f"θ = {data['theta']:g}, seed {data['seed']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, format="png")


def load(paths) -> list[dict]:
    out = []
    for path in paths:
        with open(path) as f:
            d = json.load(f)
        if d.get("format") != FORMAT:
            raise ValueError(f"{path}: format {d.get('format')!r}, this reader knows {FORMAT}")
        out.append(d)
    return sorted(out, key=lambda d: d["seed"])


def summarize(data: list[dict]) -> list[dict]:
    """Per omega, fastest first: the seeds, and (mean, standard error) over them of the plateau's
    median |sigma|, of it over the peak, and of G'."""
    by_omega: dict = {}
    for d in data:
        for r in d["runs"]:
            if "plateau_median_abs_sigma" in r:
                by_omega.setdefault(r["omega"], []).append((d["seed"], r))
    table = []
    for w in sorted(by_omega, reverse=True):
        rs = [r for _, r in by_omega[w]]

        def mse(key):
            return list(mean_std(r[key] for r in rs)[:2])
        table.append({"omega": w, "seeds": [s for s, _ in by_omega[w]], "plateau": mse("plateau_median_abs_sigma"),
                      "ratio": mse("plateau_over_peak"), "per_seed_ratio": [r["plateau_over_peak"] for r in rs],
                      # The ratio spans decades between seeds where one of them is solid on the plateau:
                      # the median says what most seeds do.
                      "median_ratio": float(np.median([r["plateau_over_peak"] for r in rs])),
                      "storage_modulus": mse("storage_modulus")})
    return table


def paper_numbers(data: list[dict], table: list[dict]) -> dict:
    """paper_numbers.json entries: the plateau's median |sigma| over the peak, per omega. The paper's
    loop (omega = 1e-4) has sigma ~ 0 on its plateau: 0 is its value."""
    d0 = data[0]
    prep, osc = d0["preparation"], d0["oscillation"]
    versions = sorted({str(d.get("engine_version")) for d in data})
    out = {}
    for t in table:
        m, e = t["ratio"]
        out[f"fig05_plateau_over_peak_w{t['omega']:g}"] = {
            "value": m, "stderr": e if np.isfinite(e) else None, "seeds": t["seeds"], "per_seed": t["per_seed_ratio"],
            "median": t["median_ratio"],
            "n": d0["n"], "omega": t["omega"], "dphi": prep["dphi"], "cycles_initial": osc["cycles_initial"],
            "paper": 0.0, "paper_omega": 1e-4, "phi": d0["phi"], "gamma0_initial": d0["gamma0_initial"],
            "theta": d0["theta"], "plateau": d0["plateau"], "engine_versions": versions}
    return out


def draw_summary(data: list[dict], table: list[dict], path: str) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.5, 4.0), dpi=90)
    FigureCanvasAgg(fig)
    ax, bx = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    for d in data:
        ok = sorted((r for r in d["runs"] if "plateau_over_peak" in r), key=lambda r: r["omega"])
        ax.loglog([r["omega"] for r in ok], [r["plateau_over_peak"] for r in ok], ".-", lw=0.6, alpha=0.5,
                  label=f"seed {d['seed']}")
    w = np.array([t["omega"] for t in table])
    ax.loglog(w, [t["median_ratio"] for t in table], "o-", color="k", label="median over seeds")
    ax.set(xlabel="ω", ylabel="median |σ| on the plateau / max |σ|",
           title=f"plateau γ ∈ ({data[0]['plateau'][0]:g}, {data[0]['plateau'][1]:g})")
    ax.legend(fontsize="small")
    slow = min(table, key=lambda t: t["omega"])  # the slowest rate's loops, seed by seed
    for d in data:
        r = next((r for r in d["runs"] if r["omega"] == slow["omega"] and r.get("loop")), None)
        if r:
            a = np.array(r["loop"])
            bx.plot(a[:, 1], a[:, 2] / r["peak_abs_sigma"], lw=0.8, label=f"seed {d['seed']}")
    bx.axvspan(*data[0]["plateau"], color="0.92", lw=0)
    bx.axhline(0, color="0.7", lw=0.8)
    bx.set(xlabel="γ", ylabel="σ / max|σ|", title=f"last initial cycle at ω = {slow['omega']:g}")
    bx.legend(fontsize="small")
    d0 = data[0]
    fig.suptitle(f"Fig. 5 against ω: N = {d0['n']}, φ = {d0['phi']}, γ0_I = {d0['gamma0_initial']}, "
                 f"θ = {d0['theta']:g}, Nc_I = {d0['oscillation']['cycles_initial']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, format="png")


def summary(argv) -> int:
    """`loop_rate.py summary FILE... --figure F`: the seeds' files side by side, without a daemon. Prints
    one line per omega (mean and standard error over seeds of the plateau's median |sigma|, of it
    over the peak, and of G') and draws them against omega."""
    p = argparse.ArgumentParser(prog="loop_rate.py summary")
    p.add_argument("files", nargs="+")
    p.add_argument("--figure")
    args = p.parse_args(argv)
    try:
        data = load(args.files)
    except ValueError as e:
        p.error(str(e))
    table = summarize(data)
    print("omega  seeds  median|sigma| on plateau  plateau/peak (mean; median; per seed)  G'")
    for t in table:
        print(f"{t['omega']:<8g} {len(t['seeds'])}  {t['plateau'][0]:.3g} ± {t['plateau'][1]:.2g}  "
              f"{t['ratio'][0]:.3f} ± {t['ratio'][1]:.3f}; {t['median_ratio']:.2g}; "
              + " ".join(f"{x:.2g}" for x in t["per_seed_ratio"])
              + f"  {t['storage_modulus'][0]:.4f} ± {t['storage_modulus'][1]:.4f}")
    if args.figure:
        draw_summary(data, table, args.figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())
