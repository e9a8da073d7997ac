"""Starting a local `shearjamd` from Python: for scripts that need a daemon and tests.

    with LocalDaemon(db="shearjam.db") as d:
        c = d.client()
        ...

The daemon binary is found at $SHEARJAMD, else the newest <repo>/build*/server/shearjamd, else
`shearjamd` on PATH.
"""

from __future__ import annotations

import glob
import os
import shutil
import signal
import socket
import subprocess
import time
from typing import Sequence

from .errors import ServerUnavailable


def find_shearjamd() -> str:
    env = os.environ.get("SHEARJAMD")
    if env:
        if not os.access(env, os.X_OK):
            raise FileNotFoundError(f"$SHEARJAMD = {env} is not an executable file")
        return env
    repo = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
    built = [p for p in glob.glob(os.path.join(repo, "build*", "server", "shearjamd")) if os.access(p, os.X_OK)]
    if built:
        return max(built, key=os.path.getmtime)
    on_path = shutil.which("shearjamd")
    if on_path:
        return on_path
    raise FileNotFoundError("shearjamd not found: build it (`cmake --build build --target shearjamd`) "
                            "or set $SHEARJAMD to its path")


def free_port() -> int:
    """A TCP port on loopback that was free a moment ago (the daemon binds it right after)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def terminate(proc: subprocess.Popen, timeout: float) -> int:
    """SIGTERM (the daemon checkpoints running jobs), then SIGKILL after `timeout` seconds; the exit status."""
    proc.send_signal(signal.SIGTERM)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


class LocalDaemon:
    """A shearjamd child process on a loopback port and a database file.

    port: None picks a free one. extra_args: more daemon flags (e.g. ["--workers", "2"]).
    log: a file path for the daemon's output (default: <db>.log).
    """

    def __init__(self, db: str = "shearjam.db", *, port: int | None = None, shearjamd: str | None = None,
                 extra_args: Sequence[str] = (), log: str | None = None, start_timeout: float = 15.0):
        self.db = os.path.abspath(db)
        self.port = port or free_port()
        self.address = f"127.0.0.1:{self.port}"
        self.binary = shearjamd or find_shearjamd()
        self.extra_args = list(extra_args)
        self.log_path = log or self.db + ".log"
        self.start_timeout = start_timeout
        self.proc: subprocess.Popen | None = None

    def start(self) -> "LocalDaemon":
        from .client import Client  # needs the stubs; imported late so this module loads without them
        cmd = [self.binary, "--listen", self.address, "--db", self.db, *self.extra_args]
        self._log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + self.start_timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise ServerUnavailable(f"shearjamd exited with status {self.proc.returncode} at start; "
                                        f"see {self.log_path}: {self.log_tail()}")
            # A fresh channel per try, with its own subchannel: a refused connection otherwise leaves
            # the shared subchannel in gRPC's reconnect backoff, which adds seconds to every start.
            probe = Client(self.address, options=[("grpc.use_local_subchannel_pool", 1)])
            try:
                if probe.ping(timeout=0.5):
                    return self
            finally:
                probe.close()
            time.sleep(0.05)
        self.stop()
        raise ServerUnavailable(f"shearjamd did not answer at {self.address} within {self.start_timeout:g} s; "
                                f"see {self.log_path}")

    def log_tail(self, lines: int = 20) -> str:
        try:
            with open(self.log_path, "rb") as f:
                return b"\n".join(f.read().splitlines()[-lines:]).decode(errors="replace")
        except OSError:
            return ""

    def client(self, **kwargs):
        from .client import Client
        return Client(self.address, **kwargs)

    def stop(self, timeout: float = 10.0) -> int | None:
        """SIGTERM (the daemon checkpoints running jobs), then SIGKILL after `timeout` seconds."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            terminate(self.proc, timeout)
        rc = self.proc.returncode
        self.proc = None
        self._log.close()
        return rc

    def __enter__(self) -> "LocalDaemon":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
