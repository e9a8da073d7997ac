"""Fixtures of the dashboard tests: a real shearjamd with --http on free loopback ports and a
temporary database, one with a token and one without, and a small finished sweep on each.

ctest sets SHEARJAMD, SHEARJAM_PROTO_PATH, PYTHONPATH (client/python) and SHEARJAM_BUILD_DIR.
"""

import os
import subprocess
import sys
import time
import urllib.request

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.abspath(os.path.join(HERE, "..", "..", "client", "python")))

TOKEN = "dashboard-test-token-1234"


class HttpDaemon:
    def __init__(self, root, token: str | None, extra_args=()):
        from shearjam.daemon import free_port
        self.root = str(root)
        self.port = free_port()
        self.http_port = free_port()
        self.address = f"127.0.0.1:{self.port}"
        self.base = f"http://127.0.0.1:{self.http_port}"
        self.token = token
        args = [os.environ["SHEARJAMD"], "--listen", self.address, "--db", os.path.join(self.root, "d.db"),
                "--workers", "2", "--http", f"127.0.0.1:{self.http_port}", *extra_args]
        if token:
            path = os.path.join(self.root, "token")
            with open(path, "w") as f:
                f.write(token + "\n")
            os.chmod(path, 0o600)
            args += ["--token-file", path]
        self.log_path = os.path.join(self.root, "shearjamd.log")
        self.log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(args, stdout=self.log, stderr=subprocess.STDOUT)
        from shearjam.client import wait_for_server
        self.client = wait_for_server(self.address, timeout=30, token=token)
        deadline = time.monotonic() + 30
        while True:  # the HTTP port binds right after the gRPC one; wait for it, not a fixed time
            try:
                urllib.request.urlopen(self.base + "/login", timeout=2).read()
                break
            except OSError:
                assert self.proc.poll() is None, open(self.log_path).read()
                assert time.monotonic() < deadline, "the dashboard never answered"
                time.sleep(0.05)

    def small_sweep(self, seed: int):
        import math
        job = self.client.submit_sweep(64, phis=[0.80, 0.84], gamma0_initials=[0.01, 0.1], thetas=[0.0, math.pi / 2],
                                       dphi=1e-2, omega=0.1, cycles_initial=2, cycles_probe=1, samples_per_cycle=32,
                                       seed=seed)
        return self.client.wait(job["id"], timeout=300)

    def running_and_waiting(self, seed: int):
        """A long oscillation (1000 initial cycles: it runs until cancelled; cancel it when done) and a
        job queued behind it (depends_on), which stays QUEUED while a test looks at it."""
        prep = self.client.submit_preparation(64, [0.80], seed=seed, dphi=1e-2)
        running = self.client.submit_oscillation(preparation=(prep["id"], 0.80), gamma0_initial=0.1, omega=0.01,
                                                 cycles_initial=1000, cycles_probe=1)
        waiting = self.client.submit_oscillation(preparation=(prep["id"], 0.80), gamma0_initial=0.2, omega=0.01,
                                                 cycles_initial=1, cycles_probe=1, depends_on=[running["id"]])
        return running, waiting

    def stop(self) -> int:
        from shearjam.daemon import terminate
        self.client.close()
        rc = terminate(self.proc, 60)
        self.log.close()
        return rc


def daemon_with_sweep(tmp_path_factory, name: str, token: str | None, seed: int):
    d = HttpDaemon(tmp_path_factory.mktemp(name), token=token)
    d.sweep = d.small_sweep(seed=seed)
    yield d
    assert d.stop() == 0, open(d.log_path).read()[-3000:]


@pytest.fixture(scope="session")
def open_daemon(tmp_path_factory):
    yield from daemon_with_sweep(tmp_path_factory, "open", None, seed=5)


@pytest.fixture(scope="session")
def token_daemon(tmp_path_factory):
    yield from daemon_with_sweep(tmp_path_factory, "token", TOKEN, seed=6)
