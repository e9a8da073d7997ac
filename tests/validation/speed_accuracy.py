#!/usr/bin/python3
"""Speed against accuracy: G', G'' (and eta = G''/omega) of representative states against omega,
dt, N and the numbers of cycles, each against the wall time the daemon spent.

    /usr/bin/python3 tests/validation/speed_accuracy.py                     # the measured chart
    /usr/bin/python3 tests/validation/speed_accuracy.py --axes omega,dt     # a subset
    /usr/bin/python3 tests/validation/speed_accuracy.py --n 64 --axes omega # a tiny trial

Writes docs/speed_accuracy.csv (one row per run) and docs/speed_accuracy.png (error against wall
time per axis; G' and eta against omega). Everything goes through a shearjamd (started here on
--db unless --server is given) and the Python client.

The base setting is the quick mode of reproduce_paper.py: N = 256, omega = 1e-2, dt = 0.05,
Nc_I = 4, Nc_F = 2, dphi = 1e-3, mu = 1, seeds 1-2 (every setting runs for every seed, from the
same prepared packing of that seed). Each axis varies one parameter from it:
  omega   1e-1, 3e-2, 1e-2, 3e-3, 1e-3   reference: 1e-3 (state SJ4: 1e-2 ... 1e-3, base 2.5e-3)
  dt      0.01, 0.02, 0.05, 0.1          reference: 0.01. The prepared state is exported as a LAMMPS
          data file and imported once per dt (ImportState with engine.dt), so every dt starts from
          the same positions; the import drops the tangential contact histories (the format has
          none), the same for every dt. The row "dt = 0.05 native" is the prepared state itself.
  cycles  (Nc_I, Nc_F) = (1,1), (2,1), (4,1), (4,2), (10,2), (4,4), (10,4)  reference: (10,4)
  N       256, 512, 1000: the spread over seeds against N (no reference: the error shown is the
          standard error of the seed mean, relative to it)
The error of a run is paired: |x - x_ref| / max(|<x_ref>|, floor), against the reference run of
the same seed, <x_ref> the mean over seeds, floor G_th = 1e-4 for G' and eta_th = 1e-3 for eta (a
modulus below the paper's threshold counts as zero). The chart shows its mean over seeds.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from sj_common import REPO, add_daemon_args, close, connect, log, wait_jobs, wall_seconds  # noqa: E402

PI = math.pi
G_TH, ETA_TH = 1e-4, 1e-3

# name: (phi, gamma0_I, theta, what it stands for, its base omega, the axes it is measured on)
STATES = {
    "J": (0.85, 0.01, 0.0, "jammed, well above phi_iso", 1e-2, "omega,dt,cycles,n"),
    "iso": (0.82, 1e-3, 0.0, "at the paper's phi_iso = 0.821, smallest amplitude", 1e-2, "omega,dt,cycles,n"),
    "F0": (0.82, 0.12, 0.0, "the paper's fragile point, theta = 0", 1e-2, "omega,dt,cycles,n"),
    "F90": (0.82, 0.12, PI / 2, "the paper's fragile point, theta = pi/2", 1e-2, "omega,dt,cycles,n"),
    # gamma0_I = 4 fails at omega = 1e-2 (runaway overlap, docs/VALIDATION.md): base 2.5e-3, omega axis only.
    "SJ4": (0.80, 4.0, 0.0, "largest amplitude (where phi_SJ is read)", 2.5e-3, "omega"),
}
BASE = {"n": 256, "omega": 1e-2, "dt": 0.05, "nc_i": 4, "nc_f": 2, "dphi": 1e-3}
SEEDS = (1, 2)
OMEGAS = (1e-1, 3e-2, 1e-2, 3e-3, 1e-3)
OMEGAS_SJ4 = (1e-2, 3e-3, 2.5e-3, 1e-3)
DTS = (0.01, 0.02, 0.05, 0.1)
CYCLES = ((1, 1), (2, 1), (4, 1), (4, 2), (10, 2), (4, 4), (10, 4))
NS = (256, 512, 1000)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    add_daemon_args(p)
    p.add_argument("--axes", default="omega,dt,cycles,n", help="which axes to measure")
    p.add_argument("--states", default=",".join(STATES), help="which states")
    p.add_argument("--n", type=int, default=BASE["n"], help="N of the base setting")
    p.add_argument("--phi-iso", type=float, help="phi of the 'iso' state (default 0.83)")
    p.add_argument("--omegas", help="comma-separated omegas (default %s)" % ",".join(map(str, OMEGAS)))
    p.add_argument("--seeds", default=",".join(map(str, SEEDS)), help="seeds of every setting")
    p.add_argument("--ns", help="comma-separated N of the N axis (default %s)" % ",".join(map(str, NS)))
    p.add_argument("--csv", default=os.path.join(REPO, "docs", "speed_accuracy.csv"))
    p.add_argument("--png", default=os.path.join(REPO, "docs", "speed_accuracy.png"))
    p.add_argument("--tolerance", type=float, default=0.1, help="relative error accepted for the defaults")
    p.add_argument("--wait-minutes", type=float, default=0, help="plot what finished after this long (0: all)")
    p.add_argument("--priority", type=int, default=25, help="queue priority of the runs (reproduce_paper.py's "
                   "main sweeps have 27-29, the rest less)")
    return p.parse_args(argv)


class Runner:
    def __init__(self, client, base):
        self.c = client
        self.base = base
        self.preps: dict = {}
        self.runs: list[dict] = []  # {"state", "axis", "value", "job", settings...}

    def prep(self, n, seed, phis):
        key = (n, seed)
        if key not in self.preps:
            j = self.c.submit_preparation(n, sorted(set(phis)), seed=seed, dphi=self.base["dphi"], priority=50)
            log(f"preparation {j['id']} N = {n} seed {seed}" + (" (deduplicated)" if j["deduplicated"] else ""))
            self.preps[key] = j
        return self.preps[key]

    def osc(self, state, axis, value, seed, *, n=None, omega=None, nc_i=None, nc_f=None, state_id=None,
            dt=None, source="prepared"):
        phi, g0, th = STATES[state][:3]
        n = n or self.base["n"]
        omega = omega or STATES[state][4]
        nc_i = self.base["nc_i"] if nc_i is None else nc_i
        nc_f = nc_f or self.base["nc_f"]
        kw = dict(gamma0_initial=g0, theta=th, omega=omega, cycles_initial=nc_i, cycles_probe=nc_f,
                  samples_per_cycle=0)
        if state_id is not None:
            j = self.c.submit_oscillation(state_id=state_id, priority=self.priority, **kw)
        else:
            p = self.prep(n, seed, [STATES[s][0] for s in STATES])
            j = self.c.submit_oscillation(preparation=(p["id"], phi), priority=self.priority, **kw)
        self.runs.append({"state": state, "axis": axis, "value": value, "job_id": j["id"], "n": n, "seed": seed,
                          "omega": omega, "dt": dt or self.base["dt"], "nc_i": nc_i, "nc_f": nc_f, "source": source})


def imported_state(client, prep_id, phi, dt, n, seed):
    """The prepared state at phi re-imported with engine.dt = dt (found again by its name)."""
    name = f"speed_accuracy N{n} seed{seed} phi{phi:g} dt{dt:g} from prep {prep_id}"
    for s in client.list_states():
        if s["origin"] == "IMPORTED" and s["name"] == name:
            return s["state_id"]
    data = client.get_state((prep_id, phi), lammps=True)["lammps_data"]
    info = client.import_state(data, name=name, engine={"dt": dt})
    return info["state_id"]


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.phi_iso:
        STATES["iso"] = (args.phi_iso,) + STATES["iso"][1:]
    base = dict(BASE, n=args.n)
    axes = set(args.axes.split(","))
    states = [s for s in args.states.split(",") if s]
    seeds = tuple(int(x) for x in args.seeds.split(","))
    omegas = tuple(float(x) for x in args.omegas.split(",")) if args.omegas else OMEGAS
    ns = tuple(int(x) for x in args.ns.split(",")) if args.ns else NS
    on = {a: [st for st in states if a in STATES[st][5].split(",")] for a in ("omega", "dt", "cycles", "n")}
    client, local = connect(args)
    try:
        r = Runner(client, base)
        r.priority = args.priority
        for seed in seeds:
            if "omega" in axes:
                for st in on["omega"]:
                    for w in (OMEGAS_SJ4 if st == "SJ4" else omegas):
                        r.osc(st, "omega", w, seed, omega=w)
            if "cycles" in axes:
                for st in on["cycles"]:
                    for ci, cf in CYCLES:
                        r.osc(st, "cycles", f"{ci}+{cf}", seed, nc_i=ci, nc_f=cf)
        if "dt" in axes:
            preps = [r.prep(base["n"], seed, [STATES[s][0] for s in STATES]) for seed in seeds]
            wait_jobs(client, [p["id"] for p in preps], "preparations for the dt axis")
            for seed, p in zip(seeds, preps):
                for st in on["dt"]:
                    r.osc(st, "dt", "0.05 native", seed)
                    for dt in DTS:
                        sid = imported_state(client, p["id"], STATES[st][0], dt, base["n"], seed)
                        r.osc(st, "dt", dt, seed, state_id=sid, dt=dt, source="imported")
        if "n" in axes:
            for n in ns:
                for seed in seeds:
                    for st in on["n"]:
                        r.osc(st, "n", n, seed, n=n)
        jobs = wait_jobs(client, [x["job_id"] for x in r.runs] + [p["id"] for p in r.preps.values()],
                         "speed/accuracy runs", max_seconds=60 * args.wait_minutes)
        rows = collect(client, r.runs, jobs)
        add_errors(rows)
        write_csv(rows, args.csv)
        draw(rows, args.png, base, args.tolerance)
        summarize(rows, args.tolerance)
        return 0
    finally:
        client.close()
        if local is not None:
            local.stop()


def collect(client, runs, jobs):
    res = {}
    for x in runs:
        if x["job_id"] not in res and jobs[x["job_id"]]["state"] == "SUCCEEDED":
            res[x["job_id"]] = None
    # Results by job id: query by N and omega (cheap), then index.
    for row in client.results():
        if row["job_id"] in res:
            res[row["job_id"]] = row
    out = []
    for x in runs:
        job = jobs[x["job_id"]]
        row = res.get(x["job_id"])
        d = dict(x)
        d["job_state"] = job["state"]
        d["error_message"] = job["error"][:200] if job["state"] != "SUCCEEDED" else ""
        d["wall_s"] = wall_seconds(job)
        if row is not None:
            d.update(storage=row["storage_modulus"], loss=row["loss_modulus"], viscosity=row["viscosity"],
                     dt_used=row["dt"], steps=row["steps"], particle_steps=row["steps"] * row["n"],
                     z=row["z"], pressure=row["pressure"])
        else:
            d.update(storage=float("nan"), loss=float("nan"), viscosity=float("nan"), dt_used=float("nan"),
                     steps=0, particle_steps=0, z=float("nan"), pressure=float("nan"))
        out.append(d)
    return out


def is_value(v, ref):
    if isinstance(ref, float) and isinstance(v, float):
        return close(v, ref)
    return v == ref


def add_errors(rows):
    """Paired errors: a run is compared with the reference run of the same seed and state (same
    prepared packing), |x - x_ref| / max(|<x_ref>|, floor), <x_ref> the mean over seeds. The seed
    scatter of the reference, std(x_ref) / max(|<x_ref>|, floor), is the sample-to-sample noise."""
    refs = {"omega": None, "dt": 0.01, "cycles": "10+4"}
    for row in rows:
        for k in ("storage", "viscosity"):
            row["ref_" + k] = row["err_" + k] = row["scatter_" + k] = float("nan")
    for axis, refv in refs.items():
        for st in STATES:
            sel = [r for r in rows if r["axis"] == axis and r["state"] == st]
            if not sel:
                continue
            rv = min(r["value"] for r in sel) if axis == "omega" else refv  # omega: the smallest measured
            ref = {r["seed"]: r for r in sel if is_value(r["value"], rv) and r["job_state"] == "SUCCEEDED"}
            if not ref:
                continue
            for key, floor in (("storage", G_TH), ("viscosity", ETA_TH)):
                v = np.array([x[key] for x in ref.values()])
                scale = max(abs(v.mean()), floor)
                scatter = v.std(ddof=1) / scale if len(v) > 1 else float("nan")
                for r in sel:
                    r["scatter_" + key] = scatter
                    if r["seed"] in ref and np.isfinite(r[key]):
                        r["ref_" + key] = ref[r["seed"]][key]
                        r["err_" + key] = abs(r[key] - ref[r["seed"]][key]) / scale
    # N axis: the standard error of the seed mean relative to it (the statistical error of a mean
    # over these seeds at that N), and the shift of the mean from the largest N's.
    ns = sorted({r["value"] for r in rows if r["axis"] == "n"})
    for st in STATES:
        for key, floor in (("storage", G_TH), ("viscosity", ETA_TH)):
            means = {}
            for n in ns:
                sel = [r for r in rows if r["axis"] == "n" and r["state"] == st and r["value"] == n]
                v = np.array([r[key] for r in sel if np.isfinite(r[key])])
                if len(v) >= 2:
                    means[n] = v.mean()
                    e = v.std(ddof=1) / math.sqrt(len(v)) / max(abs(v.mean()), floor)
                    for r in sel:
                        r["ref_" + key] = float(v.mean())
                        r["err_" + key] = float(e)
                        r["scatter_" + key] = float(v.std(ddof=1) / max(abs(v.mean()), floor))


def groups(rows):
    """(axis, value, state) -> the runs of that setting (one per seed)."""
    out: dict = {}
    for r in rows:
        out.setdefault((r["axis"], str(r["value"]), r["state"]), []).append(r)
    return out


def group_summary(rs):
    ok = [r for r in rs if r["job_state"] == "SUCCEEDED"]
    f = lambda k: float(np.nanmean([r[k] for r in ok])) if ok else float("nan")  # noqa: E731
    return {"runs": len(rs), "failed": len(rs) - len(ok), "wall_s": f("wall_s"), "storage": f("storage"),
            "viscosity": f("viscosity"), "err_storage": f("err_storage"), "err_viscosity": f("err_viscosity"),
            "scatter_storage": f("scatter_storage"), "scatter_viscosity": f("scatter_viscosity")}


COLUMNS = ["state", "axis", "value", "source", "n", "seed", "omega", "dt", "dt_used", "nc_i", "nc_f", "job_id",
           "job_state", "storage", "loss", "viscosity", "ref_storage", "ref_viscosity", "err_storage",
           "err_viscosity", "scatter_storage", "scatter_viscosity", "wall_s", "steps", "particle_steps", "z",
           "pressure", "error_message"]


def write_csv(rows, path):
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    log(f"wrote {path} ({len(rows)} rows)")


MARK = {"omega": "o", "dt": "s", "cycles": "^", "n": "D"}
COLOR = {"J": "tab:blue", "iso": "tab:purple", "F0": "tab:orange", "F90": "tab:red", "SJ4": "tab:green"}


def draw(rows, path, base, tol):
    fig = Figure(figsize=(11, 8.4), dpi=80)
    FigureCanvasAgg(fig)
    for k, (key, floor, name) in enumerate((("storage", G_TH, "G′"), ("viscosity", ETA_TH, "η = G″/ω"))):
        ax = fig.add_subplot(2, 2, k + 1)
        for (axis, value, st), rs in groups(rows).items():
            g = group_summary(rs)
            e = g["err_" + key]
            if not np.isfinite(e) or not np.isfinite(g["wall_s"]) or e == 0.0:  # e == 0: the reference itself
                continue
            ax.plot([g["wall_s"]], [max(e, 1e-4)], MARK[axis], color=COLOR.get(st, "k"), ms=6,
                    alpha=0.85, mfc="none" if axis == "n" else None)
            ax.annotate(value.replace(" native", "n"), (g["wall_s"], max(e, 1e-4)), fontsize=5, alpha=0.7,
                        xytext=(2, 2), textcoords="offset points")
        ax.axhline(tol, color="k", ls="--", lw=0.8)
        ax.set(xscale="log", yscale="log", xlabel="wall time per run [s] (one core, mean over seeds)",
               ylabel=f"relative error of {name} (paired, mean over seeds)", title=f"error of {name} against cost")
        ax.grid(True, which="both", alpha=0.3)
    # Legends: markers = axes, colours = states.
    ax = fig.axes[0]
    for a, m in MARK.items():
        ax.plot([], [], m, color="k", mfc="none" if a == "n" else None, label=f"axis: {a}")
    for s, c in COLOR.items():
        ax.plot([], [], "-", color=c, label=f"{s}: φ={STATES[s][0]}, γ0_I={STATES[s][1]:g}")
    ax.legend(fontsize=7, loc="lower left")
    for k, (key, name) in enumerate((("storage", "G′"), ("viscosity", "η"))):
        ax = fig.add_subplot(2, 2, 3 + k)
        for st in STATES:
            pts = []
            for w in sorted({r["value"] for r in rows if r["axis"] == "omega" and r["state"] == st}):
                v = np.array([r[key] for r in rows if r["axis"] == "omega" and r["state"] == st
                              and r["value"] == w and np.isfinite(r[key])])
                if len(v):
                    pts.append((w, v.mean(), v.std(ddof=1) / math.sqrt(len(v)) if len(v) > 1 else 0.0))
                    ax.plot([w] * len(v), np.maximum(v, 1e-7), ".", color=COLOR[st], alpha=0.4)
            if pts:
                w, m, e = map(np.array, zip(*pts))
                ax.errorbar(w, np.maximum(m, 1e-7), yerr=e, fmt="o-", color=COLOR[st], ms=4, capsize=2, label=st)
        ax.axvline(1e-2, color="0.5", ls=":", lw=1)
        ax.set(xscale="log", yscale="log", xlabel="ω", ylabel=name,
               title=f"{name} against ω (paper: independent for ω ≤ 1e-2)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"speed vs accuracy: base N = {base['n']}, ω = {base['omega']:g} (SJ4: 2.5e-3), dt = {base['dt']}, "
                 f"Nc = {base['nc_i']}+{base['nc_f']}, seeds {sorted({r['seed'] for r in rows})} "
                 f"(dashed: tolerance {tol:g}; N axis: standard error of the seed mean)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, format="png")
    log(f"wrote {path} ({os.path.getsize(path) // 1024} KB)")


def summarize(rows, tol):
    print(f"\n{'axis':<7} {'value':<12} {'state':<5} {'runs':>4} {'fail':>4} {'wall_s':>8} {'G_p':>10} "
          f"{'err_G_p':>8} {'eta':>10} {'err_eta':>8} {'scat_G_p':>8} {'scat_eta':>8}")
    gs = groups(rows)
    for (axis, value, st), rs in sorted(gs.items(), key=lambda kv: (kv[0][0], kv[0][2], kv[0][1])):
        g = group_summary(rs)
        print(f"{axis:<7} {value:<12} {st:<5} {g['runs']:>4} {g['failed']:>4} {g['wall_s']:>8.2f} {g['storage']:>10.4g} "
              f"{g['err_storage']:>8.3g} {g['viscosity']:>10.4g} {g['err_viscosity']:>8.3g} "
              f"{g['scatter_storage']:>8.3g} {g['scatter_viscosity']:>8.3g}")
    print(f"\nper axis, cheapest first: states whose paired G' and eta errors are both <= {tol:g}")
    for axis in ("omega", "dt", "cycles", "n"):
        vals = sorted({v for (a, v, _) in gs if a == axis},
                      key=lambda v: np.nanmean([group_summary(rs)["wall_s"] for (a, vv, _), rs in gs.items()
                                                if a == axis and vv == v]))
        for v in vals:
            sts = [(st, group_summary(rs)) for (a, vv, st), rs in gs.items() if a == axis and vv == v]
            good = [st for st, g in sts if max(g["err_storage"], g["err_viscosity"]) <= tol]
            cost = np.nanmean([g["wall_s"] for _, g in sts])
            print(f"  {axis} = {v}: {cost:.2f} s/run; within: {good}; all: {[st for st, _ in sts]}")


if __name__ == "__main__":
    sys.exit(main())
