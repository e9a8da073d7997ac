"""Cost saved by extending preparations in a bisection (docs/MODEL.md §11): N = 128, seed 1,
dphi = 1e-3, targets 0.78 and 0.86; phi_th at gamma0_I = 0.01, theta = 0, omega = 0.1, 1 + 2 cycles,
resolution 1e-3. For each preparation the bisection made: the steps it ran (its state's step
minus the step of the state it continued from, from the daemon log) against the steps of the same
spec compressed from the placement (force_rerun), and both wall times (noisy on a shared machine).
Run: SHEARJAMD=build/server/shearjamd SHEARJAM_PROTO_PATH=build/python /usr/bin/python3 \
    tests/bench/bisect_extension_cost.py $(mktemp -d)/m.db
"""
import os
import re
import sys
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "client", "python"))
from shearjam.daemon import LocalDaemon
db = sys.argv[1]
d = LocalDaemon(db, extra_args=["--workers", "1"])
d.start()
c = d.client(timeout=60)
osc = dict(omega=0.1, cycles_initial=1, cycles_probe=2, samples_per_cycle=0)
p = c.submit_preparation(128, [0.78, 0.86], seed=1, dphi=1e-3)
p = c.wait(p["id"], timeout=3000)
print("source prep", p["id"], "wall s", (p["finished_unix_ms"] - p["started_unix_ms"]) / 1e3)
resp = None
for _ in range(40):
    resp = c.bisect(p["id"], "PHI_TH", 0.78, 0.86, gamma0_initial=0.01, resolution=1e-3, timeout=3000, **osc)
    if resp["done"]:
        break
print("phi_th", resp["value"], "probes", resp["probes_needed"], "extensions", resp["preparations"])
def step_of(ref):
    t = c.get_state(ref, lammps=True)["lammps_data"].split("\n", 1)[0]
    return int(re.search(r"step = (\d+)", t).group(1))
log = d.log_tail(100000)
rows = []
for e in resp["preparations"]:
    j = c.get_job(e)
    phi = j["prepared"][0]["phi"]
    m = re.search(r"job %d: continues preparation job (\d+) from its state at phi = ([0-9.]+)" % e, log)
    src_step = step_of({"prepared": {"job_id": int(m.group(1)), "phi": float(m.group(2))}}) if m else 0
    end_step = step_of({"prepared": {"job_id": e, "phi": phi}})
    fresh = c.submit(j["spec"], force_rerun=True)
    fresh = c.wait(fresh["id"], timeout=3000)
    fs = step_of({"prepared": {"job_id": fresh["id"], "phi": phi}})
    rows.append((phi, m.group(2) if m else "-", end_step - src_step, fs,
                 (j["finished_unix_ms"] - j["started_unix_ms"]) / 1e3, (fresh["finished_unix_ms"] - fresh["started_unix_ms"]) / 1e3))
print("phi  from_phi  steps_extended  steps_fresh  wall_ext_s  wall_fresh_s")
for r in rows:
    print(*r)
print("total", sum(r[2] for r in rows), sum(r[3] for r in rows), sum(r[4] for r in rows), sum(r[5] for r in rows))
d.stop()
