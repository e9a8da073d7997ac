"""Installing (issue 16): the CMake install rules, the .deb, its maintainer scripts, the pip-installable
Python client and --version, each checked where it is cheap and without touching this machine's
system: installs go to a DESTDIR or a virtual environment under a temporary directory, the package
is read with dpkg-deb (never installed), and the maintainer scripts run against stand-ins of
adduser/getent/dpkg-statoverride/systemctl/install/chown that record their arguments.

ctest sets SHEARJAM_SOURCE_DIR, SHEARJAM_BUILD_DIR, SHEARJAM_VERSION (the release) and
SHEARJAM_ENGINE_VERSION (tests/install/CMakeLists.txt).
"""

from __future__ import annotations

import os
import re
import shutil
import stat
import subprocess
import sys

import pytest

SOURCE = os.environ["SHEARJAM_SOURCE_DIR"]
BUILD = os.environ["SHEARJAM_BUILD_DIR"]
VERSION = os.environ["SHEARJAM_VERSION"]
ENGINE = os.environ["SHEARJAM_ENGINE_VERSION"]
PROGRAMS = ("shearjamd", "shearjam", "shearjam-worker")
PYTHON_FILES = ["__init__.py", "client.py", "daemon.py", "errors.py", "plot.py",
                "v1/__init__.py", "v1/shearjam_pb2.py", "v1/shearjam_pb2_grpc.py", "v1/worker_pb2.py",
                "v1/worker_pb2_grpc.py"]


def expected_files(prefix: str) -> set[str]:
    """Every file an install with this prefix must put down, and nothing else."""
    p = prefix.lstrip("/")
    files = {f"{p}/bin/{x}" for x in PROGRAMS}
    files |= {f"{p}/lib/python3/dist-packages/shearjam/{f}" for f in PYTHON_FILES}
    files |= {f"{p}/lib/systemd/system/shearjamd.service", "etc/shearjam/shearjamd.env",
              f"{p}/share/shearjam/slurm/shearjam-worker.sbatch", f"{p}/share/doc/shearjam/README.md",
              f"{p}/share/doc/shearjam/examples/quick_sweep.py"}
    docs = os.path.join(SOURCE, "docs")
    for root, _, names in os.walk(docs):
        for n in names:
            files.add(f"{p}/share/doc/shearjam/docs/" + os.path.relpath(os.path.join(root, n), docs))
    return files


def tree(root: str) -> set[str]:
    return {os.path.relpath(os.path.join(d, n), root) for d, _, names in os.walk(root) for n in names}


def git_revision() -> str | None:
    r = subprocess.run(["git", "-C", SOURCE, "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True)
    return r.stdout.strip() if r.returncode == 0 else None


def clean_env(**extra) -> dict:
    """No path into the source or build tree: what is installed must stand on its own."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "SHEARJAM_PROTO_PATH", "SHEARJAMD", "SHEARJAM_SERVER")}
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """`cmake --install <build> --prefix /usr/local` into a DESTDIR."""
    dest = tmp_path_factory.mktemp("destdir")
    r = subprocess.run(["cmake", "--install", BUILD, "--prefix", "/usr/local"], capture_output=True, text=True,
                       env=dict(os.environ, DESTDIR=str(dest)))
    assert r.returncode == 0, r.stdout + r.stderr
    return str(dest)


def test_install_puts_down_exactly_the_promised_files(installed):
    got, want = tree(installed), expected_files("/usr/local")
    assert not want - got, f"missing: {sorted(want - got)}"
    assert not got - want, f"unexpected: {sorted(got - want)}"
    for x in PROGRAMS:
        assert os.access(os.path.join(installed, "usr/local/bin", x), os.X_OK), x
    env_file = os.path.join(installed, "etc/shearjam/shearjamd.env")
    assert stat.S_IMODE(os.stat(env_file).st_mode) == 0o640, "the env file may name secrets: 0640"


def test_installed_unit_starts_the_installed_daemon(installed):
    unit = open(os.path.join(installed, "usr/local/lib/systemd/system/shearjamd.service")).read()
    assert re.search(r"^ExecStart=/usr/local/bin/shearjamd \\$", unit, re.M), unit
    assert "EnvironmentFile=/etc/shearjam/shearjamd.env" in unit
    assert "User=shearjam" in unit and "StateDirectory=shearjam" in unit
    # Every ${VAR} the unit uses is set in the installed env file (an unset one would be an empty flag).
    env = open(os.path.join(installed, "etc/shearjam/shearjamd.env")).read()
    defined = set(re.findall(r"^([A-Z_]+)=", env, re.M))
    used = set(re.findall(r"\$\{?([A-Z_]+)\}?", unit.split("ExecStart=", 1)[1].split("\n# ", 1)[0]))
    assert used and used <= defined, f"unset in the env file: {sorted(used - defined)}"


@pytest.mark.parametrize("program", PROGRAMS)
def test_version_names_release_engine_and_revision(installed, program):
    r = subprocess.run([os.path.join(installed, "usr/local/bin", program), "--version"], capture_output=True,
                       text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    line = r.stdout.strip()
    rev = git_revision()
    m = re.fullmatch(rf"{re.escape(program)} {re.escape(VERSION)} \(engine {re.escape(ENGINE)}, git (\S+)\)", line)
    assert m, line
    if rev:  # built from a checkout: the revision of that checkout (dirty or not)
        assert m.group(1) in (rev, rev + "-dirty"), (line, rev)


def test_installed_python_package_finds_its_stubs_and_talks_to_the_installed_daemon(installed, tmp_path):
    site = os.path.join(installed, "usr/local/lib/python3/dist-packages")
    script = f"""
import os, shearjam
from shearjam.daemon import LocalDaemon
pkg = os.path.dirname(shearjam.__file__)
assert pkg == {os.path.join(site, 'shearjam')!r}, pkg
assert shearjam.STUBS_DIR == pkg, shearjam.STUBS_DIR  # its own v1/, not a build folder
with LocalDaemon("t.db", shearjamd={os.path.join(installed, 'usr/local/bin/shearjamd')!r}) as d:
    c = d.client()
    info = c.server_info()
    assert info["engine_version"] == {ENGINE!r}, info
    assert c.list_jobs() == []
print("ok")
"""
    r = subprocess.run(["/usr/bin/python3", "-c", script], cwd=tmp_path, capture_output=True, text=True,
                       timeout=120, env=clean_env(PYTHONPATH=site))
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stdout + r.stderr


@pytest.fixture(scope="module")
def deb(tmp_path_factory):
    out = tmp_path_factory.mktemp("cpack")
    r = subprocess.run(["cpack", "-G", "DEB", "--config", os.path.join(BUILD, "CPackConfig.cmake"), "-B", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    debs = [os.path.join(out, f) for f in os.listdir(out) if f.endswith(".deb")]
    assert len(debs) == 1, os.listdir(out)
    return debs[0]


def control_field(info: str, name: str) -> str:
    m = re.search(rf"^ {name}: (.*)$", info, re.M)
    assert m, f"no {name} in\n{info}"
    return m.group(1)


def test_deb_metadata_dependencies_and_scripts(deb):
    info = subprocess.run(["dpkg-deb", "-I", deb], capture_output=True, text=True, check=True).stdout
    assert control_field(info, "Package") == "shearjam"
    assert control_field(info, "Version") == VERSION
    depends = [d.strip().split(" ")[0] for d in control_field(info, "Depends").split(",")]
    # The libraries the binaries link (found by dpkg-shlibdeps), the Python client's modules, the
    # postinst's adduser.
    for pkg in ("libsqlite3-0", "libprotobuf32", "libspdlog1.10-fmt9", "python3", "python3-grpcio",
                "python3-protobuf", "python3-numpy", "adduser"):
        assert pkg in depends, (pkg, depends)
    assert any(d.startswith("libgrpc++") for d in depends), depends
    assert "python3-matplotlib" in control_field(info, "Recommends")
    for script in ("postinst", "prerm", "postrm"):
        assert re.search(rf"^ .* \* +{script} +#!/bin/sh$", info, re.M), f"{script} missing or not executable"
    control = subprocess.run(["dpkg-deb", "--ctrl-tarfile", deb], capture_output=True, check=True).stdout
    conffiles = subprocess.run(["tar", "-xO", "./conffiles"], input=control, capture_output=True, check=True).stdout
    assert conffiles.decode().split() == ["/etc/shearjam/shearjamd.env"]


def test_deb_holds_the_install_for_prefix_usr(deb, tmp_path):
    subprocess.run(["dpkg-deb", "-x", deb, str(tmp_path)], check=True)
    got, want = tree(str(tmp_path)), expected_files("/usr")
    assert got == want, f"missing: {sorted(want - got)}; unexpected: {sorted(got - want)}"
    unit = open(tmp_path / "usr/lib/systemd/system/shearjamd.service").read()
    assert re.search(r"^ExecStart=/usr/bin/shearjamd \\$", unit, re.M)
    listing = subprocess.run(["dpkg-deb", "-c", deb], capture_output=True, text=True, check=True).stdout
    assert re.search(r"^-rw-r----- root/root .* \./etc/shearjam/shearjamd\.env$", listing, re.M), listing


def run_script(name: str, args: list[str], tmp_path, user_exists: bool, overrides: bool) -> list[str]:
    """Runs deploy/debian/<name> with stand-ins that log their calls; returns the log's lines."""
    shims = tmp_path / "shims"
    shims.mkdir(exist_ok=True)
    log = tmp_path / "calls.log"
    log.write_text("")
    for tool, rc in (("adduser", 0), ("getent", 0 if user_exists else 2), ("systemctl", 0),
                     ("dpkg-statoverride", None), ("install", 0), ("chown", 0)):
        body = f'#!/bin/sh\necho "{tool} $*" >> "{log}"\n'
        if tool == "dpkg-statoverride":  # --list: 0 if an override exists, 1 if not
            body += f'[ "$1" = --list ] && exit {0 if overrides else 1}\nexit 0\n'
        else:
            body += f"exit {rc}\n"
        (shims / tool).write_text(body)
        (shims / tool).chmod(0o755)
    r = subprocess.run(["sh", "-e", os.path.join(SOURCE, "deploy", "debian", name), *args], capture_output=True,
                       text=True, env=dict(os.environ, PATH=f"{shims}:/usr/bin:/bin"))
    assert r.returncode == 0, r.stderr
    return [line for line in log.read_text().splitlines()]


def test_postinst_makes_the_system_user_once_and_keeps_the_env_file_private(tmp_path):
    calls = run_script("postinst", ["configure", ""], tmp_path, user_exists=False, overrides=False)
    adds = [c for c in calls if c.startswith("adduser ")]
    assert len(adds) == 1 and "--system" in adds[0] and "--group" in adds[0] and adds[0].endswith(" shearjam")
    assert "--home /var/lib/shearjam" in adds[0] and "--shell /usr/sbin/nologin" in adds[0]
    assert "dpkg-statoverride --update --add root shearjam 0640 /etc/shearjam/shearjamd.env" in calls
    assert "dpkg-statoverride --update --add root shearjam 0750 /etc/shearjam" in calls
    if not os.path.isdir("/var/lib/shearjam"):  # the state directory, before adduser names it as the home
        assert calls.index("install -d -m 0750 /var/lib/shearjam") < calls.index(adds[0])
        assert calls.index("chown shearjam:shearjam /var/lib/shearjam") > calls.index(adds[0])
    # An upgrade: the user and the overrides exist; nothing is added twice.
    calls = run_script("postinst", ["configure", "0.1.0"], tmp_path, user_exists=True, overrides=True)
    assert not [c for c in calls if c.startswith("adduser ") or "--add" in c], calls
    # Other actions (abort-upgrade ...) touch nothing.
    assert run_script("postinst", ["abort-upgrade", "0.1.0"], tmp_path, user_exists=False, overrides=False) == []


def test_postrm_purge_drops_the_overrides_and_keeps_the_data(tmp_path):
    calls = run_script("postrm", ["purge"], tmp_path, user_exists=True, overrides=True)
    assert "dpkg-statoverride --remove /etc/shearjam/shearjamd.env" in calls
    assert "dpkg-statoverride --remove /etc/shearjam" in calls
    assert not [c for c in calls if "deluser" in c or "/var/lib/shearjam" in c], calls
    assert run_script("postrm", ["upgrade", "0.1.0"], tmp_path, user_exists=True, overrides=True) == []
    assert run_script("prerm", ["upgrade", "0.1.0"], tmp_path, user_exists=True, overrides=True) == []


def test_pyproject_version_is_the_release():
    text = open(os.path.join(SOURCE, "client", "python", "pyproject.toml")).read()
    assert re.search(rf'^version = "{re.escape(VERSION)}"', text, re.M), "pyproject.toml's version != the release"


def test_pip_installs_a_client_that_needs_no_build_folder(tmp_path):
    """The documented command, in a venv with the system's site packages (Debian's grpcio, protobuf,
    numpy): pip builds the package offline with Debian's setuptools, protoc puts the stubs into it,
    and the installed client makes a call to a daemon with no path into the source or build tree."""
    # A copy of the two folders the build reads, so that setuptools' build/ and egg-info stay out of
    # the source tree.
    src = tmp_path / "src"
    shutil.copytree(os.path.join(SOURCE, "client", "python"), src / "client" / "python",
                    ignore=shutil.ignore_patterns("__pycache__", "build", "*.egg-info"))
    shutil.copytree(os.path.join(SOURCE, "proto"), src / "proto")
    venv = tmp_path / "venv"
    subprocess.run(["/usr/bin/python3", "-m", "venv", "--system-site-packages", str(venv)], check=True, timeout=120)
    py = str(venv / "bin" / "python")
    r = subprocess.run([py, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index",
                        "./client/python"], cwd=src, capture_output=True, text=True, timeout=300, env=clean_env())
    assert r.returncode == 0, r.stdout + r.stderr
    shutil.rmtree(src)  # nothing of the source may be needed from here on
    script = f"""
import os, sysconfig, shearjam
from shearjam.daemon import LocalDaemon
pkg = os.path.dirname(shearjam.__file__)
assert pkg == os.path.join(sysconfig.get_paths()["purelib"], "shearjam"), pkg
assert shearjam.STUBS_DIR == pkg, shearjam.STUBS_DIR
with LocalDaemon("t.db", shearjamd={os.path.join(BUILD, 'server', 'shearjamd')!r}) as d:
    info = d.client().server_info()
    assert info["engine_version"] == {ENGINE!r}, info
print("ok")
"""
    work = tmp_path / "work"
    work.mkdir()
    r = subprocess.run([py, "-c", script], cwd=work, capture_output=True, text=True, timeout=120, env=clean_env())
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stdout + r.stderr
