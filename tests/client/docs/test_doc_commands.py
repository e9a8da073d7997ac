"""Every shell command in README.md and docs/CLIENTS.md runs as written (issue 11.4).

The commands are taken from the documents' ```sh fences (and the `$ command` lines of ```text
fences, whose printed output must match what the CLI prints), in document order, and run one by
one with bash in a temporary directory that stands for the repository root: `client/` links to the
source tree's, `build/` to the build folder this test belongs to, and `shearjam`, `shearjamd`,
`shearjam-worker` are on PATH as after an install. A chain `a && b` runs step by step and stops at
the first step that fails, as the shell would. A failure names the document and the line.

Only what must change is changed, each listed in SUBSTITUTIONS with its reason and printed when it
applies:
  * N becomes 64 (the documents' N = 256, 512, 1000 are for a demonstration or a real run);
  * the fixed port 127.0.0.1:50051 becomes a daemon that this test starts on a free loopback port
    with a fresh database (a test on a shared machine never takes a fixed port);
  * the example ids of "Following, querying" (12, a sweep; 14, an oscillation) become the ids of a
    job of that kind where the fresh database gives the written id to another kind of job;
  * `import config.data` gets a config.data: the LAMMPS file that the line before it wrote.
Commands that cannot run here are listed in SKIPPED with the reason, never dropped silently, and
every rule in either table must still match a command of the documents (a stale rule fails).

The main job (the block that calls `build/client/cli/shearjam`) runs as the documents promise, with
nothing listening: the CLI's embedded daemon on ./shearjam.db, then quick_sweep.py starting its own
shearjamd on the same file. $SHEARJAM_DEFAULT_SERVER points the CLI's and the Python client's probe
at a port where nothing listens instead of 127.0.0.1:50051, which another user's daemon may hold.
Every later block reaches the test's daemon through the same variable.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import socket
import subprocess
import sys
import time

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE = os.environ.get("SHEARJAM_SOURCE_DIR") or os.path.abspath(os.path.join(HERE, "..", "..", ".."))
BUILD = os.environ.get("SHEARJAM_BUILD_DIR") or os.path.join(SOURCE, "build")
DOCS = ["README.md", "docs/CLIENTS.md"]
SMALL_N = "64"
COMMAND_TIMEOUT = 600  # a hang detector for a loaded 2-core machine, not a speed criterion

# (regex on one step, reason). A step that matches is not run.
SKIPPED = [
    (r"^bash \.ci/deps\.sh\b", "installs Debian packages with apt-get (root and the network); .ci/run does it "
                               "before the build that runs this test"),
    (r"^cmake -S \. -B build\b", "configures the build folder that this test is part of"),
    (r"^cmake --build build\b", "builds the build folder that this test runs from (built before ctest runs)"),
    (r"^ctest\b", "runs the test suite, which contains this test"),
    (r"^/usr/bin/python3 -m pip install .*--break-system-packages", "installs into this machine's system Python; "
     "ctest `install` (tests/install/test_install.py) runs the same pip install in a temporary venv"),
]

# (regex on one step, shell run after it in the same shell, what it checks): a step whose effect is
# not its exit status.
CHECKS = [
    (r"^export PYTHONPATH=", '/usr/bin/python3 -c "import shearjam, shearjam.v1.shearjam_pb2; '
                             'from shearjam import Client; print(shearjam.STUBS_DIR)"',
     "with these variables /usr/bin/python3 imports the client and its generated stubs"),
]

# (regex, replacement, reason), applied to every step in this order; see the module docstring.
SUBSTITUTIONS = [
    (r"--n (?:256|512|1000)\b", f"--n {SMALL_N}", f"N = {SMALL_N}: a test size"),
    (r"(client/python/examples/quick_sweep\.py)$", rf"\1 --n {SMALL_N}",
     f"quick_sweep.py defaults to the README's N = 256; told N = {SMALL_N}, it submits the sweep the line "
     "before ran and finds it computed (dedup)"),
]


@dataclasses.dataclass
class Step:
    doc: str
    line: int      # 1-based line of the command in the document
    text: str      # the step as written
    block: int     # index of the fence in the document
    expected: str | None = None  # the printed output a ```text fence shows under `$ command`


def fences(path: str):
    """(language, line of the first content line, content lines) of every fenced block."""
    lines = open(path, encoding="utf-8").read().split("\n")
    i = 0
    while i < len(lines):
        m = re.match(r"^```(\w*)\s*$", lines[i])
        if not m:
            i += 1
            continue
        j = i + 1
        while j < len(lines) and lines[j].rstrip() != "```":
            j += 1
        assert j < len(lines), f"{path}:{i + 1}: fence never closed"
        yield m.group(1), i + 2, lines[i + 1:j]
        i = j + 1


def shell_commands(lines: list[str], first: int):
    """(line, command) of a sh block: comments and blank lines dropped, `\\` continuations joined,
    a here-document kept whole with its body."""
    i = 0
    while i < len(lines):
        line = lines[i]
        if not line.strip() or line.lstrip().startswith("#"):
            i += 1
            continue
        start, text = i, line
        while text.endswith("\\") and i + 1 < len(lines):
            i += 1
            text += "\n" + lines[i]
        here = re.search(r"<<-?\s*'?(\w+)'?", text)
        if here:
            while i + 1 < len(lines) and lines[i].strip() != here.group(1):
                i += 1
                text += "\n" + lines[i]
        yield first + start, text
        i += 1


def steps_of(doc: str) -> list[Step]:
    out: list[Step] = []
    for block, (lang, first, lines) in enumerate(fences(os.path.join(SOURCE, doc))):
        if lang in ("sh", "bash", "shell", "console"):
            for line, cmd in shell_commands(lines, first):
                parts = [cmd] if "<<" in cmd else re.split(r"\s+&&\s+", cmd)
                out += [Step(doc, line, p.strip(), block) for p in parts]
        elif lang == "text" and lines and lines[0].startswith("$ "):
            out.append(Step(doc, first, lines[0][2:], block, expected="\n".join(lines[1:]).rstrip()))
        elif lang not in ("text", "python", ""):
            raise AssertionError(f"{doc}:{first}: a ```{lang} fence: this test runs sh and checks python "
                                 "(tests/client/python/test_docs.py); teach it this language")
    return out


def skip_reason(step: Step) -> str | None:
    for pattern, reason in SKIPPED:
        if re.search(pattern, step.text):
            return reason
    return None


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_every_rule_matches_a_command():
    """A rule that matches nothing means a document changed under the test: drop or fix the rule."""
    steps = [s for doc in DOCS for s in steps_of(doc)]
    assert steps, "no commands found"
    for pattern, reason in SKIPPED:
        assert any(re.search(pattern, s.text) for s in steps), f"skip rule {pattern!r} ({reason}) matches nothing"
    for pattern, _, reason in SUBSTITUTIONS + CHECKS:
        assert any(re.search(pattern, s.text) for s in steps if not skip_reason(s)), \
            f"substitution {pattern!r} ({reason}) matches nothing"
    for doc in DOCS:
        text = open(os.path.join(SOURCE, doc), encoding="utf-8").read()
        assert "127.0.0.1:50051" in text, f"{doc}: the port substitution expects the default address"
    # The main job is in both documents, the rest of the CLI's tour too.
    for doc in DOCS:
        texts = [s.text for s in steps_of(doc)]
        assert any(t.startswith("build/client/cli/shearjam submit sweep") for t in texts), doc
        assert any(t.startswith("shearjam state --final 14 --lammps") for t in texts), doc


class Session:
    """One document's run: the temporary repository root, the test daemon, the id map."""

    def __init__(self, root, doc: str):
        self.root = str(root)
        self.doc = doc
        self.log_dir = os.path.join(self.root, "logs")
        os.makedirs(self.log_dir)
        os.symlink(os.path.join(SOURCE, "client"), os.path.join(self.root, "client"))
        os.symlink(BUILD, os.path.join(self.root, "build"))
        bindir = os.path.join(self.root, "bin")
        os.makedirs(bindir)
        for name, rel in (("shearjam", "client/cli/shearjam"), ("shearjamd", "server/shearjamd"),
                          ("shearjam-worker", "server/shearjam-worker")):
            if os.path.exists(os.path.join(BUILD, rel)):
                os.symlink(os.path.join(BUILD, rel), os.path.join(bindir, name))
        self.nothing_listens = f"127.0.0.1:{free_port()}"
        self.port = free_port()
        self.address = f"127.0.0.1:{self.port}"
        env = {k: v for k, v in os.environ.items()
               if k not in ("SHEARJAMD", "SHEARJAM_PROTO_PATH", "PYTHONPATH", "SHEARJAM_SERVER", "SHEARJAM_TOKEN")}
        env["PATH"] = bindir + os.pathsep + env.get("PATH", "/usr/bin:/bin")
        self.env = env
        ddir = os.path.join(self.root, "daemon")
        os.makedirs(ddir)
        self.daemon_log = open(os.path.join(ddir, "shearjamd.log"), "wb")
        self.daemon = subprocess.Popen(
            [os.path.join(BUILD, "server", "shearjamd"), "--listen", self.address,
             "--db", os.path.join(ddir, "shearjam.db"), "--workers", "2"],
            stdout=self.daemon_log, stderr=subprocess.STDOUT, env=env)
        sys.path.insert(0, os.path.join(SOURCE, "client", "python"))
        os.environ.setdefault("SHEARJAM_PROTO_PATH", os.path.join(BUILD, "python"))
        from shearjam.client import wait_for_server
        self.client = wait_for_server(self.address, timeout=30)
        self.id_map: dict[str, str] = {}
        self.report: list[str] = []

    def close(self) -> int:
        from shearjam.daemon import terminate
        self.client.close()
        rc = terminate(self.daemon, 60)
        self.daemon_log.close()
        return rc

    def job_of_kind(self, written: int, kind: str) -> int:
        """The written id if that job has the kind the document means, else the first job of that kind."""
        try:
            if self.client.get_job(written)["kind"] == kind:
                return written
        except Exception:  # NOT_FOUND: the fresh database has fewer jobs
            pass
        jobs = self.client.list_jobs(kinds=[kind])
        assert jobs, f"{self.doc}: no {kind} job to stand for the documents' job {written}"
        return jobs[0]["id"]

    def prepare(self, step: Step) -> tuple[str, dict, list[str]]:
        """(command to run, environment, substitutions applied)."""
        text, notes = step.text, []
        for pattern, repl, reason in SUBSTITUTIONS:
            new = re.sub(pattern, repl, text)
            if new != text:
                notes.append(reason)
                text = new
        for pattern, check, reason in CHECKS:
            if re.search(pattern, text):
                text += "\n" + check
                notes.append(f"then checked: {reason}")
        env = dict(self.env)
        if text.startswith("build/client/cli/shearjam") or "quick_sweep.py" in text:
            # The main job: nothing listening, so the embedded daemon (CLI) and a shearjamd that the
            # script starts on ./shearjam.db (Python) do the work, as the documents say.
            env["SHEARJAM_DEFAULT_SERVER"] = self.nothing_listens
        else:
            env["SHEARJAM_DEFAULT_SERVER"] = self.address
            if "127.0.0.1:50051" in text:
                text = text.replace("127.0.0.1:50051", self.address)
                notes.append(f"127.0.0.1:50051 -> the test daemon on {self.address}")
            words = text.split()
            if words[:1] == ["shearjam"]:
                for written, kind in (("12", "SWEEP"), ("14", "OSCILLATION")):
                    if written in words:
                        real = str(self.job_of_kind(int(written), kind))
                        if real != written:
                            text = re.sub(rf"(?<=\s){written}(?=\s|$)", real, text)
                            notes.append(f"job {written} (a {kind.lower()} in the documents) -> job {real}")
                if words[1:2] == ["import"] and "config.data" in words and \
                        not os.path.exists(os.path.join(self.root, "config.data")):
                    shutil.copy(os.path.join(self.root, "final.data"), os.path.join(self.root, "config.data"))
                    notes.append("config.data: a copy of final.data, the LAMMPS file the line before wrote")
        return text, env, notes

    def run(self, step: Step) -> None:
        where = f"{step.doc}:{step.line}"
        reason = skip_reason(step)
        if reason:
            self.report.append(f"SKIPPED {where}: {step.text.splitlines()[0]}  -- {reason}")
            return
        cmd, env, notes = self.prepare(step)
        log = os.path.join(self.log_dir, f"{os.path.basename(step.doc)}_{step.line}")
        began = time.monotonic()
        with open(log + ".out", "wb") as out, open(log + ".err", "wb") as err:
            try:
                r = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], cwd=self.root, env=env,
                                   stdout=out, stderr=err, timeout=COMMAND_TIMEOUT)
                rc = r.returncode
            except subprocess.TimeoutExpired:
                rc = "a timeout (%d s)" % COMMAND_TIMEOUT
        self.report.append(f"RAN     {where} ({time.monotonic() - began:.1f} s): {cmd.splitlines()[0]}" + "".join(f"\n          ({n})" for n in notes))
        stdout = open(log + ".out", encoding="utf-8", errors="replace").read()
        stderr = open(log + ".err", encoding="utf-8", errors="replace").read()
        if step.expected is not None:
            got = (stdout + stderr).rstrip()
            if got != step.expected:
                pytest.fail(f"{where}: `{cmd}` printed\n{got}\nbut the document shows\n{step.expected}")
            return
        if rc != 0:
            pytest.fail(f"{where}: `{cmd}` exited with {rc}" + (f" (written as `{step.text}`)" if cmd != step.text else "")
                        + f"\n--- stderr (last lines) ---\n{stderr[-3000:]}\n--- stdout (last lines) ---\n"
                        f"{stdout[-1500:]}\n--- daemon log: {self.daemon_log.name}")


def check_outputs(root: str) -> None:
    """What the commands promise to leave behind, read as a user would."""
    for name in ("loop", "moduli", "theta", "phase", "force_chains"):
        png = os.path.join(root, "plots", f"{name}.png")
        assert os.path.getsize(png) > 1000 and open(png, "rb").read(8) == b"\x89PNG\r\n\x1a\n", png
    loop = open(os.path.join(root, "loop.csv")).read().splitlines()
    assert loop[0] == "seq,cycle,t,gamma,shear_stress,pressure" and len(loop) > 100, loop[:3]
    g = open(os.path.join(root, "g.csv")).read().splitlines()
    assert len(g) > 1 and "storage_modulus" in g[0], g[:2]
    assert "atoms" in open(os.path.join(root, "final.data")).read()
    assert os.path.getsize(os.path.join(root, "state.bin")) > 64 * 8


@pytest.mark.parametrize("doc", DOCS)
def test_document_commands_run_as_written(doc, tmp_path):
    session = Session(tmp_path, doc)
    try:
        try:
            for step in steps_of(doc):
                session.run(step)
        finally:
            print(f"\n{doc}: commands in document order (logs in {session.log_dir})")
            print("\n".join(session.report))
        check_outputs(session.root)
    finally:
        rc = session.close()
    assert rc == 0, f"the test daemon exited with {rc} on SIGTERM"
