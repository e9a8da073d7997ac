#!/bin/bash
# The .deb installed, run and removed on a live system (issue 16; docs/DEPLOY.md, "The package,
# installed live"). NOT part of ctest: it installs system-wide. Run as root on a throwaway machine
# or container:  tests/install/live_install.sh build/shearjam_0.1.0_amd64.deb
# It leaves what purge keeps by design: the `shearjam` user and /var/lib/shearjam with the database
# (delete by hand: deluser --system shearjam; rm -rf /var/lib/shearjam).
set -u
DEB=$1
free_port() { /usr/bin/python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
step() { echo; echo "### $*"; }
step "before"; id shearjam 2>&1; ls -d /etc/shearjam /var/lib/shearjam 2>&1; ls /usr/bin/shearjam* 2>&1
step "dpkg -i"; dpkg -i "$DEB"; echo "rc=$?"; dpkg-query -W -f='${Package} ${Version} ${Status}\n' shearjam
step "user"; getent passwd shearjam; getent group shearjam
step "files"; stat -c '%A %U:%G %n' /etc/shearjam /etc/shearjam/shearjamd.env /usr/bin/shearjamd /usr/bin/shearjam \
  /usr/bin/shearjam-worker /usr/lib/systemd/system/shearjamd.service /usr/lib/python3/dist-packages/shearjam/__init__.py \
  /usr/lib/python3/dist-packages/shearjam/v1/shearjam_pb2.py /usr/share/shearjam/slurm/shearjam-worker.sbatch \
  /usr/share/doc/shearjam/README.md /usr/share/doc/shearjam/docs/DEPLOY.md 2>&1
dpkg-statoverride --list | grep shearjam
grep -n '^ExecStart=' -A1 /usr/lib/systemd/system/shearjamd.service
step "--version"; /usr/bin/shearjamd --version; echo "rc=$?"; /usr/bin/shearjam --version; echo "rc=$?"; /usr/bin/shearjam-worker --version; echo "rc=$?"
step "systemd"; ps -p 1 -o pid=,comm=; systemctl is-system-running 2>&1; systemctl status shearjamd 2>&1 | head -3
step "start by hand as shearjam with the installed environment file"
PORT=$(free_port); HTTP=$(free_port)
ls -ld /var/lib/shearjam   # made by postinst (the unit's StateDirectory=, made by hand where no systemd runs)
LOG=$(mktemp); chmod 0644 "$LOG"
# The unit's ExecStart with its User=, Group= and UMask= (setpriv execs: $DPID is shearjamd itself, as systemd's main process), its variables from the env file read as the shearjam user (so its 0640
# root:shearjam mode is exercised). SHEARJAMD_LISTEN is overridden with a free port: 50051 is the
# CLI's default address and other people's CLIs on this shared machine would reach this daemon.
cd /var/lib/shearjam
setpriv --reuid=shearjam --regid=shearjam --init-groups /bin/sh -c 'umask 0027; set -a; . /etc/shearjam/shearjamd.env; set +a
  SHEARJAMD_LISTEN=127.0.0.1:'"$PORT"'; SHEARJAMD_EXTRA_ARGS="$SHEARJAMD_EXTRA_ARGS --http 127.0.0.1:'"$HTTP"'"
  exec /usr/bin/shearjamd --listen ${SHEARJAMD_LISTEN} --db ${SHEARJAMD_DB} --workers ${SHEARJAMD_WORKERS} \
    --threads-per-job ${SHEARJAMD_THREADS_PER_JOB} --checkpoint-every-cycles ${SHEARJAMD_CHECKPOINT_EVERY_CYCLES} \
    --log-level ${SHEARJAMD_LOG_LEVEL} $SHEARJAMD_EXTRA_ARGS' >"$LOG" 2>&1 &
DPID=$!
cd /
for _ in $(seq 100); do /usr/bin/shearjam --server 127.0.0.1:$PORT --deadline 1 info >/dev/null 2>&1 && break; sleep 0.1; done
ps -o user=,pid=,args= -p $DPID
/usr/bin/shearjam --server 127.0.0.1:$PORT info
step "a tiny job with the installed CLI"
/usr/bin/shearjam --server 127.0.0.1:$PORT submit sweep --n 16 --phi 0.80,0.84 --gamma0 0.1 --dphi 1e-2 --omega 0.1 \
  --cycles-initial 1 --cycles-probe 1 --samples-per-cycle 8 --wait; echo "rc=$?"
/usr/bin/shearjam --server 127.0.0.1:$PORT list
step "the installed Python client (no PYTHONPATH, from /)"
env -u PYTHONPATH /usr/bin/python3 -c "import shearjam, sys; c = shearjam.Client('127.0.0.1:$PORT'); print(shearjam.__file__); print(len(c.list_jobs()), 'jobs;', c.server_info()['engine_version'])"
step "the dashboard of the installed daemon"
curl -s -o /dev/null -w '%{http_code} /\n' http://127.0.0.1:$HTTP/
curl -s http://127.0.0.1:$HTTP/api/jobs | head -c 120; echo
step "database"; ls -l /var/lib/shearjam
step "SIGTERM (as the unit's KillSignal)"
T0=$(date +%s%N); kill -TERM $DPID; wait $DPID; RC=$?; T1=$(date +%s%N)
echo "daemon exit $RC after $(( (T1 - T0) / 1000000 )) ms"; tail -3 "$LOG"
step "dpkg -r"; dpkg -r shearjam; echo "rc=$?"; dpkg-query -W -f='${Package} ${Status}\n' shearjam 2>&1
ls /usr/bin/shearjam* /usr/lib/systemd/system/shearjamd.service /usr/lib/python3/dist-packages/shearjam /usr/share/shearjam /usr/share/doc/shearjam 2>&1
ls -l /etc/shearjam 2>&1; dpkg-statoverride --list | grep shearjam
step "dpkg -P"; dpkg -P shearjam; echo "rc=$?"; dpkg-query -W shearjam 2>&1
ls -ld /etc/shearjam 2>&1; dpkg-statoverride --list | grep -c shearjam; getent passwd shearjam; ls -l /var/lib/shearjam
rm -f "$LOG"
