"""Fixtures of the client tests: a real shearjamd on a free loopback port with a temporary database.

ctest sets SHEARJAMD (the daemon binary), SHEARJAM_PROTO_PATH (<build>/python, the generated
stubs) and PYTHONPATH (client/python). Run by hand:
    SHEARJAMD=build/server/shearjamd SHEARJAM_PROTO_PATH=build/python PYTHONPATH=client/python \
        /usr/bin/python3 -m pytest -q tests/client/python
"""

import os
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.abspath(os.path.join(HERE, "..", "..", "..", "client", "python")))

# Small, fast jobs (SPEC §10: steps per cycle = 2 pi / (omega dt)); N and omega are reported with results.
SMALL = dict(dphi=1e-3)
OSC = dict(omega=0.1, cycles_initial=2, cycles_probe=1, samples_per_cycle=32)


@pytest.fixture(scope="session")
def daemon(tmp_path_factory):
    from shearjam.daemon import LocalDaemon
    db = tmp_path_factory.mktemp("daemon") / "test.db"
    d = LocalDaemon(str(db), extra_args=["--workers", "2"])
    d.start()
    yield d
    rc = d.stop()
    assert rc == 0, f"shearjamd exited with {rc} on SIGTERM; log:\n{d.log_tail()}"


@pytest.fixture(scope="session")
def client(daemon):
    c = daemon.client(timeout=20)
    yield c
    c.close()


@pytest.fixture(scope="session")
def sweep(client):
    """One small sweep shared by the query and plot tests: 2 phi x 2 gamma0_I x 2 theta, N = 64."""
    import math
    job = client.submit_sweep(64, phis=[0.80, 0.84], gamma0_initials=[0.02, 0.2], thetas=[0.0, math.pi / 2],
                              seed=7, **SMALL, **OSC)
    done = client.wait(job["id"], timeout=90)
    return done
