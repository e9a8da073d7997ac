"""Shared helpers of the reliability tests: start a real shearjamd process, raw stubs, checks."""
import argparse, os, signal, socket, sqlite3, subprocess, sys, time


def script_parser(doc):
    """The arguments of a reliability script run by ctest: the daemon, the generated stubs' folder."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("shearjamd")
    ap.add_argument("pydir")
    return ap


def parse_script_args(ap):
    """The parsed arguments, with the generated stubs importable (setup)."""
    a = ap.parse_args()
    setup(a.pydir)
    return a


def setup(pydir, client_dir=None):
    sys.path.insert(0, pydir)
    if client_dir:
        sys.path.insert(0, client_dir)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def check(cond, what):
    if not cond:
        raise SystemExit("FAILED: " + what)
    print("ok:", what, flush=True)


class Daemon:
    """A shearjamd process; `ready()` waits until it answers (with the given channel factory)."""

    def __init__(self, shearjamd, db, port, extra=(), log=None, listen_host="127.0.0.1", workers=1):
        self.port = port
        self.args = [shearjamd, "--listen", f"{listen_host}:{port}", "--db", db, "--workers", str(workers),
                     "--log-level", "info" if "--verbose" in extra else "warn", *[e for e in extra if e != "--verbose"]]
        self.log = log or subprocess.DEVNULL
        self.p = subprocess.Popen(self.args, stdout=self.log, stderr=subprocess.STDOUT)

    def ready(self, probe, timeout=20):
        import grpc
        end = time.time() + timeout
        # The port first: a gRPC probe that finds nothing sends its channel into reconnect backoff.
        while time.time() < end:
            if self.p.poll() is not None:
                raise SystemExit(f"shearjamd exited with {self.p.returncode}: {' '.join(self.args)}")
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.05)
        while time.time() < end:
            if self.p.poll() is not None:
                raise SystemExit(f"shearjamd exited with {self.p.returncode}: {' '.join(self.args)}")
            try:
                probe()
                return self
            except grpc.RpcError as e:
                if e.code() not in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED):
                    return self  # it answered (e.g. UNAUTHENTICATED): it is up
                time.sleep(0.05)
        raise SystemExit("shearjamd did not start")

    def kill(self):
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait()

    def stop(self, timeout=10):
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
            self.p.wait(timeout)
        return self.p.returncode

    def rss_kib(self):
        with open(f"/proc/{self.p.pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
        return 0


def job_count(db):
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=10)
    try:
        return con.execute("SELECT COUNT(*) FROM jobs").fetchone()[0]
    finally:
        con.close()
