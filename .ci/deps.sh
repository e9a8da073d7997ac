#!/usr/bin/env bash
# Installs every Debian 12 package that building and running shearjam needs; with --test also
# what the test suite's peers need (Slurm + MUNGE for the cluster test, LAMMPS for interop) and the
# install test's Python packaging tools.
# Idempotent; needs root (or sudo). Used by the README's two commands and by .ci/run.
set -euo pipefail
pkgs=(
  build-essential cmake ninja-build pkg-config git
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev
  libeigen3-dev libsqlite3-dev sqlite3 libspdlog-dev libcli11-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libcpp-httplib-dev  # shearjamd --http
  python3-grpcio python3-protobuf python3-numpy python3-matplotlib python3-pytest
  file  # cpack -G DEB finds the ELF files for dpkg-shlibdeps with it (docs/DEPLOY.md)
)
if [ "${1:-}" = "--test" ]; then
  # venv, pip, setuptools, wheel: the install test builds the pip-installable client offline
  # chromium: the dashboard's browser tests (label browser)
  pkgs+=(slurm-wlm munge lammps python3-venv python3-pip python3-setuptools python3-wheel chromium)
fi
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
fi
