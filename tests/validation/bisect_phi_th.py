#!/usr/bin/python3
"""Refine a campaign's phi_th by bisection (issue 14 item 3: phi_iso bisected on G'0).

    SHEARJAMD=build/server/shearjamd SHEARJAM_PROTO_PATH=build/python /usr/bin/python3 \\
        tests/validation/bisect_phi_th.py --data docs/data/campaign/campaign --group iso \\
        --gamma0 1e-3 --resolution 5e-4 --db campaign.db

For every seed of the group's exported sweeps (reproduce_paper.py's JSON files in --data), and
for each theta of the sweep: the grid interval in which G' first exceeds G_th going up in phi
(at gamma0_I = --gamma0) is bisected through the daemon's Bisect call (docs/MODEL.md §11) down to
--resolution. The probes are ordinary oscillation jobs with the sweep's own oscillation spec,
started from the sweep's own preparation (resubmitted, so deduplicated to the stored one; a probe
at a phi that preparation lacks continues it from its nearest stored state below). So the grid's
points are reused and every probe is a point the sweep could have had.

Each seed's result goes to <data>/bisections/<group>_g<gamma0>_s<seed>.json: the specs, the
engine version, the bracket, every probe (phi, job, G', above, below noise) and the value
(G' interpolated to G_th in the last bracket, and the last bracket's middle). figures.py reads
them into paper_numbers.json (campaign_data.bisection_numbers). A seed whose file exists for the
same engine version is not run again.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from campaign_data import BISECTION_FORMAT, bisection_path, grid_interval  # noqa: E402
from reproduce_paper import thresholds  # noqa: E402
from sj_common import add_daemon_args, connect, log  # noqa: E402
from shearjam import InvalidArgument  # noqa: E402  (sj_common puts the client on the path)


def preparation_spec(sweep_spec: dict) -> dict:
    """The preparation a sweep made (the daemon's sweepPreparation): its preparation with the sweep's
    phis as targets; resubmitted, it deduplicates to the stored job."""
    s = sweep_spec["sweep"]
    prep = dict(s["preparation"])
    prep["phi_targets"] = sorted(s["phis"])
    return prep


def bisect_seed(client, rec: dict, args, engine_version: str) -> dict:
    spec = rec["provenance"]["sweep_spec"]
    prep = preparation_spec(spec)
    job = client.submit({"preparation": prep}, priority=args.priority)
    if not job["deduplicated"]:
        log(f"seed {rec['sweep']['seed']}: the sweep's preparation was not found stored; it is running again "
            f"(job {job['id']})")
    prep_job = client.wait(job["id"])
    osc = {k: v for k, v in spec["sweep"]["oscillation"].items() if v is not None}
    if args.omega:
        osc["omega"] = args.omega  # a rate check: new probes, the grid's bracket as the start
    g_th = rec["mode"]["g_th"]
    # No state lies between two compression steps: the bracket cannot get narrower than dphi.
    resolution = max(args.resolution, prep["dphi"])
    out = {"format": BISECTION_FORMAT, "group": rec["sweep"]["group"], "seed": rec["sweep"]["seed"],
           "n": prep["n"], "gamma0_initial": args.gamma0, "resolution": resolution,
           "storage_modulus_threshold": g_th, "sweep_key": rec["key"],
           "preparation": prep, "preparation_job_id": prep_job["id"], "oscillation": osc,
           "omega_override": args.omega, "engine_version": engine_version, "thetas": []}
    for theta in rec["sweep"]["thetas"]:
        # The grid interval that holds the daemon's own phi_th (GetPhaseDiagram at G_th, exported with
        # the sweep): where G' first exceeds G_th going up in phi, below-noise G' counting as below.
        bracket = (tuple(args.bracket) if args.bracket
                   else grid_interval(rec["sweep"]["phis"], thresholds(rec["phase_diagram"], args.gamma0, theta)))
        entry = {"theta": theta, "grid_bracket": bracket}
        if bracket is None:
            entry["failure"] = "no crossing inside the sweep's grid"
            out["thetas"].append(entry)
            continue
        t0 = time.monotonic()
        grid = sorted(rec["sweep"]["phis"])
        lo, hi = bracket
        for _ in range(args.widen + 1):
            try:
                r = client.bisect(prep_job["id"], "PHI_TH", lo, hi, gamma0_initial=args.gamma0,
                                  theta=theta, resolution=resolution, storage_modulus_threshold=g_th,
                                  priority=args.priority, **osc)
                break
            except InvalidArgument as e:
                r = None
                if "lo, hi" not in str(e):  # refused for another field than the bracket: widening won't help
                    entry["failure"] = str(e)
                    log(f"seed {out['seed']}, theta {theta:.4g}: {e}")
                    break
                # At another omega the grid's bracket may not straddle the crossing any more.
                log(f"seed {out['seed']}, theta {theta:.4g}: ({lo:g}, {hi:g}) does not straddle: {e}")
                entry["failure"] = str(e)
                # One grid interval wider on each side; the end probes already run are stored and reused.
                i = min(range(len(grid)), key=lambda k: abs(grid[k] - lo))
                j = min(range(len(grid)), key=lambda k: abs(grid[k] - hi))
                if i == 0 and j == len(grid) - 1:
                    break
                lo, hi = grid[max(i - 1, 0)], grid[min(j + 1, len(grid) - 1)]
        if r is None:
            out["thetas"].append(entry)
            continue
        entry.pop("failure", None)
        entry["start_bracket"] = [lo, hi]
        entry.update(value=r.get("value"), error=r.get("error"), lo=r["lo"], hi=r["hi"], midpoint=(r["lo"] + r["hi"]) / 2,
                     probes=r.get("probes", []), probes_needed=r.get("probes_needed"),
                     grid_points=r.get("grid_points"), preparations=r.get("preparations", []),
                     wall_seconds=round(time.monotonic() - t0, 1))
        log(f"seed {out['seed']}, theta {theta:.4g}: phi_th = {entry['value']:.5f} in ({r['lo']:.5f}, {r['hi']:.5f}), "
            f"{entry['probes_needed']} probes, {len(entry['preparations'])} preparations extended")
        out["thetas"].append(entry)
    out["exported"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    add_daemon_args(p)
    p.add_argument("--data", required=True, help="the campaign folder with the group's exported sweeps")
    p.add_argument("--group", default="iso", help="which sweeps: iso (phi_iso), sj (phi_SJ), ...")
    p.add_argument("--gamma0", type=float, default=1e-3, help="gamma0_I of the crossing (default 1e-3: phi_iso)")
    p.add_argument("--resolution", type=float, default=5e-4, help="final bracket width in phi (>= the preparation's dphi)")
    p.add_argument("--seeds", help="comma-separated seeds (default: every exported sweep of the group)")
    p.add_argument("--priority", type=int, default=40, help="queue priority of the probes")
    p.add_argument("--widen", type=int, default=2,
                   help="times a bracket that does not straddle is widened by one grid interval on each side")
    p.add_argument("--bracket", type=float, nargs=2, metavar=("LO", "HI"),
                   help="start every seed from this bracket of grid points instead of its grid crossing "
                        "(e.g. where a rate check at a nearby omega found it)")
    p.add_argument("--omega", type=float, help="probe at this omega instead of the sweep's (a rate check; the "
                                               "grid's bracket is the start and must still straddle)")
    args = p.parse_args(argv)

    recs = []
    for name in sorted(os.listdir(args.data)):
        if not name.endswith(".json"):
            continue
        with open(os.path.join(args.data, name)) as f:
            rec = json.load(f)
        if rec["sweep"]["group"] == args.group and rec.get("complete"):
            recs.append(rec)
    if args.seeds:
        wanted = {int(s) for s in args.seeds.split(",")}
        recs = [r for r in recs if r["sweep"]["seed"] in wanted]
    if not recs:
        print(f"bisect_phi_th.py: no complete '{args.group}' sweeps in {args.data}", file=sys.stderr)
        return 2
    client, daemon = connect(args)
    try:
        engine = client.server_info()["engine_version"]
        todo = []
        for rec in recs:
            path = bisection_path(args.data, args.group, args.gamma0, rec["sweep"]["seed"], args.omega)
            if os.path.exists(path):
                with open(path) as f:
                    old = json.load(f)
                if old.get("engine_version") == engine and all(t.get("value") is not None for t in old["thetas"]):
                    log(f"seed {rec['sweep']['seed']}: {path} exists (engine {engine}): not run again")
                    continue
            todo.append((rec, path))
        # One thread per seed: each waits on its own probes, and the daemon's workers run them.
        with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, len(todo))) as pool:
            futures = {pool.submit(bisect_seed, client, rec, args, engine): path for rec, path in todo}
            for fut in concurrent.futures.as_completed(futures):
                path = futures[fut]
                res = fut.result()
                os.makedirs(os.path.dirname(path), exist_ok=True)
                with open(path, "w") as f:
                    json.dump(res, f, indent=1)
                log(f"wrote {path}")
    finally:
        if daemon:
            daemon.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
