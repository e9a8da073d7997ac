"""Shared plumbing of the validation scripts (reproduce_paper.py, speed_accuracy.py).

Everything goes through a shearjamd daemon and the Python client, as a user would: the scripts
submit jobs, wait for them and read the results back from the daemon's database. Nothing here
computes physics; the only arithmetic is statistics over seeds and interpolation of thresholds.

Which daemon: --server HOST:PORT if given, else a shearjamd started here on --db (its binary is
$SHEARJAMD, else the newest <repo>/build*/server/shearjamd). The gRPC stubs are found as the
client package documents ($SHEARJAM_PROTO_PATH, else <repo>/build*/python).
"""

from __future__ import annotations

import math
import os
import sys
import time
from typing import Iterable, Sequence

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.abspath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, os.path.join(REPO, "client", "python"))

import numpy as np  # noqa: E402

import shearjam  # noqa: E402
from shearjam import Client  # noqa: E402
from shearjam.daemon import LocalDaemon  # noqa: E402
# The figures' label of a phase (0, π/4, 3π/8, ...), also the key of paper_numbers.json entries.
from shearjam.plot import theta_label as theta_name  # noqa: E402

TERMINAL = ("SUCCEEDED", "FAILED", "CANCELLED")


def log(*args) -> None:
    print(time.strftime("%H:%M:%S"), *args, file=sys.stderr, flush=True)


def add_daemon_args(p) -> None:
    p.add_argument("--server", help="a running daemon HOST:PORT (default: start a shearjamd on --db)")
    p.add_argument("--token", default=os.environ.get("SHEARJAM_TOKEN"), help="bearer token for --server")
    p.add_argument("--db", default="validation.db", help="database of the daemon started here")
    p.add_argument("--workers", type=int, default=2, help="concurrent jobs of the daemon started here")


def connect(args) -> tuple[Client, LocalDaemon | None]:
    if args.server:
        return Client(args.server, token=args.token, timeout=120), None
    d = LocalDaemon(args.db, extra_args=["--workers", str(args.workers)],
                    log=os.path.splitext(os.path.abspath(args.db))[0] + ".daemon.log", start_timeout=60)
    log(f"starting {d.binary} on {d.db} ({d.address}, --workers {args.workers})")
    d.start()
    return d.client(timeout=120), d


# A daemon that is restarted, or too busy to answer one poll, is no reason to end a campaign's
# driver: the jobs live in the daemon's database and go on.
TRANSIENT = ("UNAVAILABLE", "DEADLINE_EXCEEDED")


def poll_jobs(client: Client, ids: Sequence[int], what: str, patience: float = 3600.0,
              pause: float = 30.0) -> dict[int, dict]:
    """The jobs in ids as the daemon has them now; on a transient error, tries again every
    `pause` seconds for up to `patience` seconds before raising it."""
    first_failure = None
    while True:
        try:
            return {i: client.get_job(i) for i in ids}
        except shearjam.ShearjamError as e:
            if e.code not in TRANSIENT:
                raise
            now = time.monotonic()
            first_failure = first_failure or now
            if now - first_failure > patience:
                raise
            log(f"{what}: {e.code} from the daemon; trying again in {pause:.0f} s "
                f"(for {patience - (now - first_failure):.0f} s more)")
            time.sleep(pause)


def wait_jobs(client: Client, ids: Sequence[int], what: str, poll: float = 5.0,
              max_seconds: float = 0, retry_pause: float = 30.0) -> dict[int, dict]:
    """Polls until every job in ids is terminal (or max_seconds have passed, when > 0); logs a
    progress line now and then. Returns the jobs as last seen."""
    ids = list(dict.fromkeys(int(i) for i in ids))
    last_log = 0.0
    t0 = time.monotonic()
    while True:
        jobs = poll_jobs(client, ids, what, pause=retry_pause)
        left = [j for j in jobs.values() if j["state"] not in TERMINAL]
        if not left or time.monotonic() - last_log > 30:
            frac = np.mean([1.0 if j["state"] in TERMINAL else j["progress"]["fraction"] for j in jobs.values()])
            failed = sum(j["state"] != "SUCCEEDED" and j["state"] in TERMINAL for j in jobs.values())
            log(f"{what}: {100 * frac:5.1f}% of {len(ids)} jobs ({len(left)} unfinished, {failed} failed) "
                f"after {time.monotonic() - t0:.0f} s")
            last_log = time.monotonic()
        if not left:
            return jobs
        if max_seconds and time.monotonic() - t0 > max_seconds:
            log(f"{what}: stopped waiting after {max_seconds:.0f} s; {len(left)} jobs continue in the daemon")
            return jobs
        time.sleep(poll)


def oscillation_children(client: Client, sweep_ids: Iterable[int]) -> list[int]:
    out = []
    for s in sweep_ids:
        out += [k["id"] for k in client.list_jobs(parent_id=int(s), kinds=["OSCILLATION"])]
    return out


def fetch_loop(client: Client, job_id: int, tries: int = 3, timeout: float = 20.0) -> list[dict]:
    """The stored loop samples of a finished job (StreamLoop, replay_only). Each try has a deadline:
    a replay stream was seen to hang once after all samples were stored (reported as a daemon bug
    in docs/VALIDATION.md); a retry on a fresh call returned the samples at once."""
    for k in range(tries):
        # From the second try on, a fresh channel with its own subchannel (see LocalDaemon.start).
        c = client if k == 0 else Client(client.address, options=[("grpc.use_local_subchannel_pool", 1)])
        try:
            return list(c.stream_loop(job_id, replay_only=True, timeout=timeout))
        except shearjam.ShearjamError as e:
            log(f"StreamLoop(job {job_id}, replay_only) try {k + 1}/{tries}: {e.code} — retrying")
        finally:
            if c is not client:
                c.close()
    raise RuntimeError(f"StreamLoop of job {job_id} did not finish within {tries} tries of {timeout:g} s")


def wall_seconds(job: dict) -> float:
    """Wall time the daemon spent on a job (its own run; a deduplicated job reports the original's)."""
    if not job.get("started_unix_ms") or not job.get("finished_unix_ms"):
        return float("nan")
    return (job["finished_unix_ms"] - job["started_unix_ms"]) / 1000.0


def close(a: float, b: float, tol: float = 1e-9) -> bool:
    return abs(a - b) <= tol * max(1.0, abs(a), abs(b))


def mean_std(values: Iterable[float]) -> tuple[float, float, int]:
    """Mean, standard error of the mean and count of the finite values (nan when none)."""
    v = np.array([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if len(v) == 0:
        return float("nan"), float("nan"), 0
    if len(v) == 1:
        return float(v[0]), float("nan"), 1
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(len(v))), len(v)


def fmt_pm(m: float, e: float, n: int | None = None, digits: int = 4) -> str:
    if not np.isfinite(m):
        return "—"
    s = f"{m:.{digits}g}"
    if np.isfinite(e):
        s += f" ± {e:.2g}"
    if n is not None:
        s += f" (n={n})"
    return s


__all__ = ["shearjam", "Client", "LocalDaemon", "TERMINAL", "log", "add_daemon_args", "connect", "wait_jobs",
           "oscillation_children", "fetch_loop", "wall_seconds", "close", "mean_std", "fmt_pm", "theta_name", "REPO"]
