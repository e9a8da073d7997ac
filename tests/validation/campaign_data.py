"""The validation campaign's committed data, and the two places the figures read it from.

A finished sweep of reproduce_paper.py is exported to one JSON file under the campaign folder
(docs/data/campaign/<mode>/<sweep key>.json). The file is the whole record of that sweep:

    format            FORMAT below
    key, sweep        the sweep's place in the plan (group, seed, key, phis, gammas, thetas, nc_i, omega, mu)
    mode              the mode it belongs to (N, dphi, Nc_F, samples, thresholds, ...)
    provenance        engine version, daemon version and build revision, the sweep's job id and spec
                      as the daemon stored it (defaults filled in), export time
    complete          every point of the sweep finished: SUCCEEDED, or FAILED with a numerical failure,
                      which the deterministic engine repeats on any machine; a partial export says False
    failed_points     the points that stopped with a numerical failure: phi, gamma0_I, theta, message
    rows              the QueryResults rows, one per finished point (seed, N, mu, omega, dt included)
    phase_diagram     GetPhaseDiagram at the mode's thresholds
    loops             {job id: [[cycle, gamma, sigma], ...]}: the loops the figures draw
    force_chains      {job id: {...}}: the snapshots of Fig. 3

Bisections of a crossing (bisect_phi_th.py) go to <folder>/bisections/<group>_g<gamma0>_s<seed>.json,
one per seed: the preparation and oscillation specs, the engine version and per theta the grid's
bracket, every probe and the result (BISECTION_FORMAT; `bisection_numbers` reads them).

`LiveSource` (a daemon) and `Archive` (a campaign folder) answer the same four questions, so the
figures are drawn by one piece of code from either; reproduce_paper.py draws them from the
archive it has just written, which keeps the committed data the single source of every figure.
Nothing here computes physics.
"""

from __future__ import annotations

import glob
import json
import os
import time
from dataclasses import asdict

import numpy as np

from sj_common import fetch_loop, mean_std

FORMAT = 1
BISECTION_FORMAT = 1


def sweep_key(w) -> str:
    """A file name for a planned sweep: unique within a mode (group, seed, key, omega, Nc_I, mu)."""
    return f"{w.group}_s{w.seed}_k{w.key:g}_w{w.omega:g}_nc{w.nc_i}_mu{w.mu:g}"


def _round(x, digits=7):
    return float(f"{x:.{digits}g}")


# ---------------------------------------------------------------- the two sources

class LiveSource:
    """Results straight from a daemon (reproduce_paper.py before it exports)."""

    def __init__(self, client):
        self.client = client

    def results(self, w) -> list[dict]:
        return self.client.results(sweep_id=w.job["id"])

    def phase_diagram(self, w, g_th: float, eta_th: float) -> dict:
        return self.client.phase_diagram(w.job["id"], storage_modulus_threshold=g_th, viscosity_threshold=eta_th)

    def force_chains(self, row) -> dict | None:
        return self.client.force_chains({"job_final": row["job_id"]})

    def loop(self, row) -> list[dict] | None:
        return fetch_loop(self.client, row["job_id"])


class Archive:
    """Results from a campaign folder (figures.py, and reproduce_paper.py after exporting)."""

    def __init__(self, folder: str):
        self.folder = folder
        self.records: dict[str, dict] = {}
        for path in sorted(glob.glob(os.path.join(folder, "*.json"))):
            with open(path) as f:
                rec = json.load(f)
            if rec.get("format") != FORMAT:
                raise ValueError(f"{path}: format {rec.get('format')!r}, this reader knows {FORMAT}")
            for r in rec["rows"]:
                r["_key"] = rec["key"]
            self.records[rec["key"]] = rec

    def record(self, w) -> dict | None:
        return self.records.get(sweep_key(w))

    def results(self, w) -> list[dict]:
        rec = self.record(w)
        return list(rec["rows"]) if rec else []

    def phase_diagram(self, w, g_th: float, eta_th: float) -> dict:
        rec = self.record(w)
        if rec is None:
            return {"labels": [], "dst": [], "thresholds": [], "points_finished": 0, "points_total": 0}
        pd = rec["phase_diagram"]
        if (pd["storage_modulus_threshold"], pd["viscosity_threshold"]) != (g_th, eta_th):
            raise ValueError(f"{rec['key']}: phase diagram stored at G_th = {pd['storage_modulus_threshold']}, "
                             f"eta_th = {pd['viscosity_threshold']}; the figures ask for {g_th}, {eta_th}")
        return pd

    def force_chains(self, row) -> dict | None:
        fc = self.records[row["_key"]]["force_chains"].get(str(row["job_id"]))
        if fc is None:
            return None
        c = fc["contacts"]
        return dict(fc, positions=np.array(fc["positions"]), diameters=np.array(fc["diameters"]),
                    contacts={k: np.array(v) for k, v in c.items()})

    def loop(self, row) -> list[dict] | None:
        samples = self.records[row["_key"]]["loops"].get(str(row["job_id"]))
        if samples is None:
            return None
        return [{"cycle": int(c), "gamma": g, "shear_stress": s} for c, g, s in samples]

    def sweeps(self):
        """The planned sweeps recorded here, as reproduce_paper.Sweep objects (job = {"id": key})."""
        from reproduce_paper import Sweep  # the plan's own type; imported late to keep the modules apart
        out = []
        for key, rec in sorted(self.records.items()):
            s = dict(rec["sweep"])
            for k in ("phis", "gammas", "thetas"):
                s[k] = tuple(s[k])
            out.append(Sweep(**s, job={"id": key}))
        return out

    def engine_versions(self) -> list[str]:
        return sorted({str(r["provenance"].get("engine_version")) for r in self.records.values()})

    def mode_dict(self) -> dict:
        """The folder's one mode. Runs that differ only in which seeds they covered (a campaign run
        seed by seed, or on several machines) combine: their seed lists are joined."""
        modes = {json.dumps(mode_identity(r["mode"]), sort_keys=True) for r in self.records.values()}
        if len(modes) != 1:
            raise ValueError(f"{self.folder}: {len(modes)} different modes in one campaign folder")
        out = json.loads(modes.pop())
        for k in SEED_FIELDS:
            lists = [r["mode"].get(k, []) for r in self.records.values()]
            # An empty mu_seeds / nc_seeds means every seed: any run that had it so keeps it so.
            joined = sorted({s for v in lists for s in v})
            out[k] = [] if k in ("mu_seeds", "nc_seeds") and any(not v for v in lists) else joined
        return out


# Which seeds a run covered is not part of what its sweeps mean (each sweep records its own seed).
SEED_FIELDS = ("seeds", "mu_seeds", "nc_seeds", "extra_theta_seeds")


def mode_identity(mode: dict) -> dict:
    return {k: v for k, v in mode.items() if k not in SEED_FIELDS}


# ---------------------------------------------------------------- exporting

def figure_points(mode, w) -> tuple[list, list]:
    """(phi, gamma0_I, theta) of the loops and force chains that the figures draw from this sweep:
    only the main sweep of the mode's first seed (Figs. 3, 5 and 12 show one sample)."""
    if w.group != "main" or w.seed != mode.seeds[0]:
        return [], []
    loops = [(mode.phi_f, mode.gamma_f, 0.0), (mode.phi_f, mode.gamma_f, np.pi / 2), (mode.phi_f, mode.gamma_sj, 0.0)]
    chains = [(mode.phi_f, g, 0.0) for g in mode.chain_gammas]
    return loops, chains


def _match(rows, phi, gamma, theta):
    from sj_common import close
    for r in rows:
        if close(r["phi"], phi) and close(r["gamma0_initial"], gamma) and close(r["theta"], theta):
            return r
    return None


def numerical_failures(client, sweep_id: int) -> list[dict] | None:
    """The sweep's points that stopped with a numerical failure, as {job_id, phi, gamma0_initial, theta,
    error}, once every point is terminal; None while a point is unfinished or ended otherwise (cancelled,
    or failed for a reason that a rerun might not repeat). The engine is deterministic, so such a point
    fails again the same way on any machine: the sweep is as complete as it will get."""
    out = []
    for k in client.list_jobs(parent_id=int(sweep_id), kinds=["OSCILLATION"]):
        if k["state"] == "SUCCEEDED":
            continue
        if k["state"] != "FAILED" or not (k.get("error") or "").startswith("numerical failure"):
            return None
        o = k["spec"]["oscillation"]
        out.append({"job_id": k["id"], "phi": o["preparation"]["phi"], "gamma0_initial": o["gamma0_initial"],
                    "theta": o.get("theta", 0.0), "error": k["error"]})
    return out


def export_sweep(client, mode, w, folder: str, info: dict, complete: bool, failed: list | None = None) -> str:
    """Writes the sweep's record (module docstring) and returns its path. Written to a temporary
    name and renamed, so an interrupted export never leaves a half file behind. failed: the points
    that stopped with a numerical failure (numerical_failures), kept with their messages."""
    rows = client.results(sweep_id=w.job["id"])
    pd = client.phase_diagram(w.job["id"], storage_modulus_threshold=mode.g_th, viscosity_threshold=mode.eta_th)
    pd = dict(pd, storage_modulus_threshold=mode.g_th, viscosity_threshold=mode.eta_th)
    for lab in pd["labels"]:
        lab.pop("phase_enum", None)
    loop_at, chain_at = figure_points(mode, w)
    loops, chains = {}, {}
    for p in loop_at:
        r = _match(rows, *p)
        if r is not None:
            loops[str(r["job_id"])] = [[s["cycle"], _round(s["gamma"]), _round(s["shear_stress"])]
                                       for s in fetch_loop(client, r["job_id"])]
    for p in chain_at:
        r = _match(rows, *p)
        if r is not None:
            fc = client.force_chains({"job_final": r["job_id"]})
            chains[str(r["job_id"])] = {
                "box": fc["box"], "gamma": fc["gamma"],
                "positions": [[_round(a, 6), _round(b, 6)] for a, b in fc["positions"]],
                "diameters": [_round(d, 6) for d in fc["diameters"]],
                "contacts": {"i": [int(i) for i in fc["contacts"]["i"]], "j": [int(j) for j in fc["contacts"]["j"]],
                             "force": [_round(x, 4) for x in fc["contacts"]["force"]]}}
    job = client.get_job(w.job["id"])
    sweep = {k: v for k, v in asdict(w).items() if k != "job"}
    rec = {
        "format": FORMAT,
        "key": sweep_key(w),
        "sweep": sweep,
        "mode": asdict(mode),
        "provenance": {
            "engine_version": info.get("engine_version"),
            "daemon_version": info.get("version"),
            "git_revision": info.get("git_revision"),
            "sweep_job_id": w.job["id"],
            "sweep_spec": job.get("spec"),
            "exported": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        },
        "complete": bool(complete),
        "failed_points": list(failed or []),
        "rows": [{k: v for k, v in r.items() if k != "cycles"} for r in rows],
        "phase_diagram": pd,
        "loops": loops,
        "force_chains": chains,
    }
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, sweep_key(w) + ".json")
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(rec, f, separators=(",", ":"), default=float)
        f.write("\n")
    os.replace(tmp, path)
    return path


def already_done(folder: str, w, mode, engine_version: str | None) -> bool:
    """Whether the committed data hold this sweep complete, for the same plan and mode, computed by
    this engine version (None: any): then it is not submitted again (the resume rule of
    reproduce_paper.py)."""
    path = os.path.join(folder, sweep_key(w) + ".json")
    if not os.path.exists(path):
        return False
    with open(path) as f:
        rec = json.load(f)
    same_plan = {k: v for k, v in rec["sweep"].items()} == json.loads(json.dumps(
        {k: v for k, v in asdict(w).items() if k != "job"}))
    same_mode = mode_identity(rec["mode"]) == mode_identity(json.loads(json.dumps(asdict(mode))))
    same_engine = engine_version is None or rec["provenance"].get("engine_version") == engine_version
    return (bool(rec.get("complete")) and same_engine
            and same_plan and same_mode)


# ---------------------------------------------------------------- headline numbers

PAPER = {"phi_iso": 0.821, "phi_sj": 0.795}


def grid_interval(grid, value) -> tuple[float, float] | None:
    """The grid interval (a, b) that holds value, the first one on a shared end (None outside the
    grid or for nan)."""
    g = sorted(grid or ())
    if value is None or not np.isfinite(value):
        return None
    for a, b in zip(g, g[1:]):
        if a <= value <= b:
            return a, b
    return None


def grid_step(grid, value) -> float | None:
    """The spacing of the grid interval that holds value (None outside the grid or for nan)."""
    ab = grid_interval(grid, value)
    return round(float(ab[1] - ab[0]), 12) if ab else None


def theta_tag(theta: float) -> str:
    """The names' theta: "0" or "pi2" (the two phases of the main and large sweeps)."""
    return "0" if np.isclose(theta, 0.0) else ("pi2" if np.isclose(theta, np.pi / 2) else f"{theta:.4g}")


def midpoint_entry(stats) -> dict:
    """A crossing read at its grid intervals' middles ((mean, stderr, count, per seed), from
    reproduce_paper.bracket_midpoint) as paper_numbers.json's bracket_midpoint field."""
    m, e, _, vals = stats
    return {"value": m if np.isfinite(m) else None, "stderr": e if np.isfinite(e) else None,
            "per_seed": [v for v in vals if v is not None]}


def paper_numbers(numbers: dict, mode: dict) -> dict:
    """The headline numbers in the layout of docs/data/paper_numbers.json: for each, value, stderr,
    seeds (those that gave a value), n, omega, dphi, cycles_initial and the paper's value (None where
    the paper prints only a curve)."""
    base = {"n": mode["n"], "omega": mode["omega"], "dphi": mode["dphi"], "cycles_initial": mode["nc_i"]}
    out: dict = {}

    def put(name, entry, seeds, paper=None, grid=None, **extra):
        m, e, _, vals = entry
        good = [s for s, v in zip(seeds, vals) if v is not None and np.isfinite(v)]
        rec = dict(base, value=m if np.isfinite(m) else None, stderr=e if np.isfinite(e) else None,
                   seeds=good, per_seed=[v for v in vals if v is not None and np.isfinite(v)],
                   paper=paper, **extra)
        step = grid_step(grid, m) if grid else None
        if step is not None:
            # Each seed's crossing is interpolated inside one grid interval; read as uniform there
            # (standard deviation step/sqrt(12)) and not averaged down over seeds, since all seeds share
            # the grid, it adds in quadrature to the seed scatter (docs/VALIDATION.md, "Campaign data").
            rec["grid_step"] = step
            se = rec["stderr"] or 0.0
            rec["uncertainty"] = float(np.hypot(se, step / np.sqrt(12)))
        out[name] = rec

    phis, mu_phis = mode.get("phis"), mode.get("mu_phis")
    iso = numbers.get("main_phi_iso_sj")
    seeds = sorted(int(s) for s in numbers.get("points_main", {}))
    if iso:
        put("phi_iso", iso["phi_iso"], seeds, PAPER["phi_iso"], phis, gamma0_initial=iso["gamma_small"])
        # phi_SJ comes from the large amplitudes, run at their own (lower) omega.
        put("phi_sj", iso["phi_sj"], seeds, PAPER["phi_sj"], phis, gamma0_initial=iso["gamma_large"], theta=0.0,
            omega=mode.get("large_omega") or mode["omega"])
        # The same crossings read at the middle of their grid intervals (reproduce_paper.bracket_midpoint).
        for key in ("phi_iso", "phi_sj"):
            if f"{key}_mid" in iso and key in out:
                out[key]["bracket_midpoint"] = midpoint_entry(iso[f"{key}_mid"])
    # phi_th at every amplitude and theta of the main and large sweeps (Fig. 9; issue 14 item 4 asks
    # for gamma0_I = 1, 2, 4 at theta = 0 and pi/2), each from the seeds that reached a crossing.
    large = set(mode.get("large_gammas") or ())
    for key, v in sorted(numbers.get("phi_th", {}).items()):
        if len(v) < 4 or not v[2]:
            continue  # written before per-seed values were kept, or no seed crossed
        theta, gamma = key.split("@")
        th = {"0": 0.0, "π/2": np.pi / 2}.get(theta)
        if th is None:
            continue
        g = float(gamma)
        put(f"phi_th_g{g:g}_theta{theta_tag(th)}", v, seeds,
            PAPER["phi_sj"] if g in large and g == max(large) and th == 0.0 else None, phis,
            gamma0_initial=g, theta=th,
            **({"omega": mode.get("large_omega") or mode["omega"]} if g in large else {}))
    for mu, v in numbers.get("mu", {}).items():
        mu_seeds = list(numbers.get("mu_seeds", {}).get(mu, []))
        for key in ("phi_iso", "phi_sj"):
            if key in v:
                name = f"{key}_mu{mu}"
                put(name, v[key], mu_seeds or seeds, PAPER[key] if float(mu) == 1.0 else None,
                    phis if float(mu) == 1.0 else mu_phis, mu=float(mu))
                if f"{key}_mid" in v:
                    out[name]["bracket_midpoint"] = midpoint_entry(v[f"{key}_mid"])
    # The theta scan at the fragile point (Fig. 4 inset): G' per theta over seeds. The paper: peaks at
    # n pi, ~0 near (n + 1/2) pi; mirror symmetry makes theta and theta + pi equally likely.
    scan = numbers.get("theta_scan", {})
    for t, (m, e, c) in numbers.get("theta_mean", {}).items():
        t = float(t)
        vals = [b for s in sorted(scan, key=int) for a, b in scan[s] if abs(a - t) < 1e-6]
        put(f"gp_theta{t / np.pi:.3g}pi", (m, e, c, vals), sorted((int(s) for s in scan), key=int), None,
            theta=t, solid_seeds=numbers.get("theta_solid", {}).get(f"{t:.6f}"),
            **numbers.get("theta_point", {}))
    for nc, per_phi in numbers.get("nc", {}).items():
        nc_seeds = list(numbers.get("nc_seeds", {}).get(nc, []))
        for phi, v in per_phi.items():
            put(f"gamma0_min_nc{nc}_phi{phi}", v, nc_seeds or seeds, None, nc_initial=int(nc), phi=float(phi))
    return out


# ---------------------------------------------------------------- bisections

def bisected_name(group: str, gamma0: float, mode: dict, theta: float | None = None) -> str:
    """The paper_numbers.json name of a bisected crossing: phi_iso_bisected at the main sweep's
    smallest amplitude over every theta (phi_iso is theta-free by definition); phi_sj_bisected at
    the large sweep's largest amplitude and theta = 0 (the paper's App. B); otherwise
    phi_th_g<gamma0>_theta<0|pi2>_bisected, beside the grid's phi_th_g<gamma0>_theta<0|pi2>.
    theta None: the iso case, or any theta."""
    if is_iso_crossing(group, gamma0, mode):
        return "phi_iso_bisected"
    if (group in ("sj", "large") and np.isclose(gamma0, max(mode.get("large_gammas") or [np.nan]))
            and theta is not None and np.isclose(theta, 0.0)):
        return "phi_sj_bisected"
    return f"phi_th_g{gamma0:g}" + (f"_theta{theta_tag(theta)}" if theta is not None else "") + "_bisected"


def is_iso_crossing(group: str, gamma0: float, mode: dict) -> bool:
    return group in ("iso", "main") and bool(np.isclose(gamma0, min(mode.get("gammas") or [np.nan])))


def bisection_path(folder: str, group: str, gamma0: float, seed: int, omega: float | None = None) -> str:
    """omega: probes at another rate than the sweep's (a rate check), kept apart by name."""
    w = f"_w{omega:g}" if omega else ""
    return os.path.join(folder, "bisections", f"{group}_g{gamma0:g}{w}_s{seed}.json")


def bisection_numbers(folder: str, mode: dict) -> dict:
    """paper_numbers.json entries from the bisections in <folder>/bisections: per group and
    amplitude (and theta, but for phi_iso: bisected_name), e.g. phi_iso_bisected, each seed's value
    the mean over its thetas of G' interpolated to G_th in the
    last bracket (MODEL.md §11), its standard error over seeds; and the same from the last brackets'
    middles. The resolution adds in quadrature as a uniform error over one bracket, as for the grid."""
    recs: dict[tuple, list] = {}
    for path in sorted(glob.glob(os.path.join(folder, "bisections", "*.json"))):
        with open(path) as f:
            rec = json.load(f)
        if rec.get("format") != BISECTION_FORMAT:
            raise ValueError(f"{path}: format {rec.get('format')!r}, this reader knows {BISECTION_FORMAT}")
        recs.setdefault((rec["group"], rec["gamma0_initial"], rec.get("omega_override") or 0.0), []).append(rec)
    out = {}
    for (group, gamma0, omega), rs in sorted(recs.items()):
        rs.sort(key=lambda r: r["seed"])
        # phi_iso averages a seed's thetas; at a larger amplitude each theta is a crossing of its own.
        thetas = [None] if is_iso_crossing(group, gamma0, mode) else \
            sorted({t["theta"] for r in rs for t in r["thetas"]})
        for theta in thetas:
            base = bisected_name(group, gamma0, mode, theta)
            name = base + (f"_w{omega:g}" if omega else "")
            entry = _bisected_entry(rs, theta, base)
            # The sj group is the large sweep's (4, 0) alone, so both give phi_sj_bisected from the
            # same deduplicated probes: keep the one with more seeds.
            if entry and (name not in out or len(entry["seeds"]) > len(out[name]["seeds"])):
                out[name] = entry
    return out


def _bisected_entry(rs: list, theta: float | None, base: str) -> dict | None:
    """One paper_numbers.json entry from a group's per-seed bisection records, at one theta (None:
    each seed's mean over its thetas); None if no seed reached a value."""
    done = [(r, [t for t in r["thetas"] if t.get("value") is not None
                 and (theta is None or np.isclose(t["theta"], theta))]) for r in rs]
    done = [(r, ts) for r, ts in done if ts]
    if not done:
        return None
    per_seed = [float(np.mean([t["value"] for t in ts])) for _, ts in done]
    mids = [float(np.mean([t["midpoint"] for t in ts])) for _, ts in done]
    m, e, _ = mean_std(per_seed)
    mm, me, _ = mean_std(mids)
    r0 = done[0][0]
    res = max(t["hi"] - t["lo"] for _, ts in done for t in ts)
    return {
        "n": r0["n"], "omega": r0["oscillation"]["omega"], "dphi": r0["preparation"]["dphi"],
        "cycles_initial": r0["oscillation"]["cycles_initial"],
        "value": m, "stderr": e if np.isfinite(e) else None,
        "seeds": [r["seed"] for r, _ in done], "per_seed": per_seed,
        "paper": PAPER.get(base.removesuffix("_bisected")),
        "gamma0_initial": r0["gamma0_initial"], "thetas": sorted({t["theta"] for _, ts in done for t in ts}),
        "resolution": res,
        "uncertainty": float(np.hypot(e if np.isfinite(e) else 0.0, res / np.sqrt(12))),
        "probes": sum(len(t.get("probes", [])) for _, ts in done for t in ts),
        "bracket_midpoint": {"value": mm, "stderr": me if np.isfinite(me) else None, "per_seed": mids},
        "engine_versions": sorted({r["engine_version"] for r, _ in done}),
    }
