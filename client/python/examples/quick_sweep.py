#!/usr/bin/python3
"""A small sweep through the Python client, and its plots.

    /usr/bin/python3 client/python/examples/quick_sweep.py            # submit (or reuse) the sweep, plot it
    /usr/bin/python3 client/python/examples/quick_sweep.py --sweep last  # plot the newest finished sweep

Which daemon: --server if given; else one on 127.0.0.1:50051 ($SHEARJAM_DEFAULT_SERVER moves it); else a shearjamd started here on
./shearjam.db — the file the `shearjam` CLI's embedded default uses, so a sweep the CLI ran is
found again (identical specs are deduplicated by the daemon: nothing is recomputed).

Writes into --out (default ./plots): loop.png (σ(γ) of one point, drawn live while it streams),
moduli.png (G′ and η against γ0_I per φ), theta.png (G′ against θ), phase.png (the phase
diagram with the paper's markers and γ_DST lines) and force_chains.png (the contact network of
the last state of the densest, largest-amplitude point at θ = 0).

The defaults are the README's main command: N = 256, φ ∈ {0.80, 0.82, 0.84}, γ0_I ∈ {0.01, 0.05,
0.2, 0.5}, θ ∈ {0, π/2}, ω = 0.02, Nc_I = 4, Nc_F = 2, Δφ = 1e-3. They are chosen to run in about
a minute on two cores, not to reproduce the paper's numbers (N = 4000, ω = 1e-4, Δφ = 1e-4).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import threading
import time

sys.path.insert(0, os.path.abspath(os.path.join(os.path.dirname(__file__), "..")))

import shearjam  # noqa: E402
from shearjam import plot  # noqa: E402
from shearjam.client import DEFAULT_ADDRESS, Client  # noqa: E402


def number_list(text: str) -> list[float]:
    out = []
    for item in text.split(","):
        item = item.strip()
        if item.endswith("pi") or "pi/" in item or item == "pi":
            head, _, den = item.partition("/")
            coef = head[:-2].rstrip("*") if head.endswith("pi") else head
            out.append((float(coef) if coef not in ("", "-") else (-1.0 if coef == "-" else 1.0)) * math.pi
                       / (float(den) if den else 1.0))
        else:
            out.append(float(item))
    return out


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--server", help="daemon host:port (default: 127.0.0.1:50051, else a local shearjamd on --db)")
    p.add_argument("--token", default=os.environ.get("SHEARJAM_TOKEN"), help="bearer token")
    p.add_argument("--tls-ca", help="PEM of the daemon's CA (turns TLS on)")
    p.add_argument("--db", default="shearjam.db", help="database of the local daemon, if one is started")
    p.add_argument("--out", default="plots", help="directory for the PNGs")
    p.add_argument("--sweep", help="plot this sweep id (or 'last') instead of submitting one")
    p.add_argument("--plot-partial", action="store_true",
                   help="if the sweep failed or was cancelled, plot the points that finished (still exit 4)")
    p.add_argument("--n", type=int, default=256)
    p.add_argument("--phi", type=number_list, default=[0.80, 0.82, 0.84])
    p.add_argument("--gamma0", type=number_list, default=[0.01, 0.05, 0.2, 0.5])
    p.add_argument("--theta", type=number_list, default=[0.0, math.pi / 2])
    p.add_argument("--omega", type=float, default=0.02)
    p.add_argument("--cycles-initial", type=int, default=4)
    p.add_argument("--cycles-probe", type=int, default=2)
    p.add_argument("--samples-per-cycle", type=int, default=64)
    p.add_argument("--dphi", type=float, default=1e-3)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--mu", type=float, default=None)
    return p.parse_args(argv)


def connect(args):
    """(client, local daemon or None)."""
    kw = {"token": args.token, "tls_ca": args.tls_ca}
    if args.server:
        return Client(args.server, **kw), None
    c = Client(DEFAULT_ADDRESS, **kw)
    if c.ping(timeout=0.5):
        return c, None
    c.close()
    from shearjam.daemon import LocalDaemon
    d = LocalDaemon(args.db, log=os.path.splitext(os.path.abspath(args.db))[0] + ".daemon.log")
    print(f"quick_sweep: no daemon at {DEFAULT_ADDRESS}; started {d.binary} on {d.db} ({d.address})", file=sys.stderr)
    d.start()
    return d.client(**kw), d


def progress_printer(client: Client, sweep_id: int, stop: threading.Event):
    """Prints a one-line summary of the sweep's points every second (stderr)."""
    tty = sys.stderr.isatty()
    while not stop.wait(1.0):
        kids = client.list_jobs(parent_id=sweep_id, kinds=["OSCILLATION"])
        done = sum(k["state"] == "SUCCEEDED" for k in kids)
        frac = sum(1.0 if k["state"] in ("SUCCEEDED", "FAILED", "CANCELLED") else k["progress"]["fraction"]
                   for k in kids) / max(1, len(kids))
        line = f"sweep {sweep_id}: {100 * frac:5.1f}%  points {done}/{len(kids)} done"
        print(("\r\033[K" + line) if tty else line, end="" if tty else "\n", file=sys.stderr, flush=True)
    if tty:
        print(file=sys.stderr)


def main(argv=None) -> int:
    args = parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    try:
        client, local = connect(args)
    except (shearjam.ShearjamError, FileNotFoundError) as e:
        print(f"quick_sweep: {e}", file=sys.stderr)
        return 3
    try:
        if args.sweep == "last":
            sweeps = client.list_jobs(kinds=["SWEEP"], states=["SUCCEEDED", "FAILED"])
            if not sweeps:
                print("quick_sweep: no finished sweep in this database; run without --sweep first", file=sys.stderr)
                return 5
            sweep = sweeps[-1]
        elif args.sweep:
            sweep = client.get_job(int(args.sweep))
        else:
            extra = {k: v for k, v in (("seed", args.seed), ("mu", args.mu)) if v is not None}
            sweep = client.submit_sweep(args.n, args.phi, args.gamma0, args.theta, omega=args.omega,
                                        cycles_initial=args.cycles_initial, cycles_probe=args.cycles_probe,
                                        samples_per_cycle=args.samples_per_cycle, dphi=args.dphi, **extra)
            print(f"sweep {sweep['id']}" + (" (already computed: reused)" if sweep["deduplicated"] else " submitted"),
                  file=sys.stderr)
        sid = sweep["id"]
        n = sweep["spec"]["sweep"]["preparation"]["n"]

        # The σ(γ) loop of the first point, drawn while it streams (live if it is still running).
        kids = client.list_jobs(parent_id=sid, kinds=["OSCILLATION"])
        stop = threading.Event()
        printer = threading.Thread(target=progress_printer, args=(client, sid, stop), daemon=True)
        printer.start()
        try:
            if kids:
                osc = kids[0]["spec"]["oscillation"]
                title = (f"σ(γ), φ = {osc['preparation']['phi'] if osc.get('preparation') else '?'}, "
                         f"γ0_I = {osc['gamma0_initial']:g}")
                try:
                    plot.live_loop(client.stream_loop(kids[0]["id"]), os.path.join(args.out, "loop.png"),
                                   title=title, n=n, redraw_every=128)
                except ValueError:
                    print(f"quick_sweep: point {kids[0]['id']} produced no loop samples", file=sys.stderr)
            sweep = client.wait(sid, raise_on_failure=False)
        finally:
            stop.set()
            printer.join()
        if sweep["state"] != "SUCCEEDED":
            # A failed sweep stops the script (exit 4) rather than drawing a partial picture that reads like
            # the whole one; --plot-partial asks for the points that finished, still exiting 4.
            if not args.plot_partial:
                print(f"quick_sweep: sweep {sid} {sweep['state']}: {sweep['error']}\n"
                      f"  no summary plots drawn; `--sweep {sid} --plot-partial` plots the points that finished",
                      file=sys.stderr)
                return 4
            print(f"quick_sweep: sweep {sid} {sweep['state']}: {sweep['error']} — plotting the points that finished",
                  file=sys.stderr)

        rows = client.results(sweep_id=sid)
        if not rows:
            print(f"quick_sweep: sweep {sid} has no finished points to plot", file=sys.stderr)
            return 4
        written = []
        thetas = sorted({r["theta"] for r in rows})
        written.append(plot.plot_moduli_vs_amplitude(rows, os.path.join(args.out, "moduli.png"),
                                                     theta=thetas[0], n=n))
        if len(thetas) > 1:
            written.append(plot.plot_modulus_vs_theta(rows, os.path.join(args.out, "theta.png"), n=n))
        d = client.phase_diagram(sid)
        written.append(plot.plot_phase_diagram(d["labels"], os.path.join(args.out, "phase.png"), dst=d["dst"], n=n))
        densest = max(rows, key=lambda r: (r["theta"] == thetas[0], r["phi"], r["gamma0_initial"]))
        fc = client.force_chains({"job_final": densest["job_id"]})
        written.append(plot.plot_force_chains(
            fc["positions"], fc["diameters"], fc["box"], os.path.join(args.out, "force_chains.png"),
            contacts=fc["contacts"], gamma=fc["gamma"],
            title=f"force chains, φ = {densest['phi']:g}, γ0_I = {densest['gamma0_initial']:g}"))
        if os.path.exists(os.path.join(args.out, "loop.png")):
            written.insert(0, os.path.join(args.out, "loop.png"))

        print(f"\nG' of sweep {sid} (N = {n}; rows phi, columns gamma0_I; theta = {thetas[0]:g}):")
        gammas = sorted({r["gamma0_initial"] for r in rows})
        print("phi     " + "".join(f"{g:>12g}" for g in gammas))
        for phi in sorted({r["phi"] for r in rows}):
            cells = {r["gamma0_initial"]: r["storage_modulus"] for r in rows if r["phi"] == phi and r["theta"] == thetas[0]}
            print(f"{phi:<8g}" + "".join(f"{cells[g]:>12.4g}" if g in cells else f"{'.':>12}" for g in gammas))
        print("\nplots:", *written, sep="\n  ")
        return 0 if sweep["state"] == "SUCCEEDED" else 4
    except shearjam.ShearjamError as e:
        print(f"quick_sweep: {e}", file=sys.stderr)
        return {"INVALID_ARGUMENT": 2, "UNAVAILABLE": 3, "NOT_FOUND": 5}.get(e.code, 1)
    finally:
        client.close()
        if local is not None:
            local.stop()


if __name__ == "__main__":
    sys.exit(main())
