#!/usr/bin/env bash
# Times our engine and LAMMPS on the SAME scene, side by side: the N = 4000, phi = 0.84 packing of
# tests/bench/scene.h (exported with dem::toLammpsData), oscillatory shear gamma0 = 0.01,
# omega = 0.01, dt = 0.05, the same number of steps, one thread / one MPI rank. Builds nothing.
#
#   tests/bench/run_vs_lammps.sh BUILD_DIR [STEPS=20000] [REPS=3]
#
# Each repetition runs ours (1 thread) then LAMMPS (1 rank) back to back, so that both see the
# same machine load; medians are reported. Then ours on 2 threads (scaling) and, once, LAMMPS on
# 2 ranks for context. With SHEARJAM_BENCH_ALL=1 it first runs bench_shear over all sizes
# (N = 1e3 ... 1.024e6, 1 and 2 threads; about 2 more minutes).
#
# Then the real workload on the dense jammed scene (scene.h: N = 4000, phi = 0.845, made by
# dem::prepare and cached in the build folder, P = 0.011, Z = 4.0): our OscillationRun (stress every
# step, G' per cycle, 256 samples per cycle; one initial and one probe cycle of gamma0 = 0.01 at
# omega = 0.01, 25,134 steps) against LAMMPS on its exported data file for as many steps of the same
# dt, writing the virial pxy every 10 steps with fix ave/time. REPS repetitions, ours then LAMMPS.
# The last two lines are, exactly:
#   speedup vs LAMMPS (dense jammed, stress every step, 1 thread, N=4000): X.XX
#   speedup vs LAMMPS (1 thread, N=4000): X.XX
set -euo pipefail

usage() { echo "usage: $0 BUILD_DIR [STEPS=20000] [REPS=3]" >&2; exit 2; }
[[ $# -ge 1 && $# -le 3 ]] || usage
build=$1
steps=${2:-20000}
reps=${3:-3}
[[ $steps =~ ^[1-9][0-9]*$ ]] || { echo "STEPS = '$steps' must be a positive integer" >&2; exit 2; }
[[ $reps =~ ^[1-9][0-9]*$ ]] || { echo "REPS = '$reps' must be a positive integer" >&2; exit 2; }
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
bench=$build/tests/bench/bench_shear
export_scene=$build/tests/bench/export_scene
for exe in "$bench" "$export_scene"; do
  [[ -x $exe ]] || { echo "missing $exe: build the targets bench_shear and export_scene in $build first" >&2; exit 1; }
done
command -v lmp >/dev/null || { echo "lmp not found: apt-get install lammps" >&2; exit 1; }
py=/usr/bin/python3

# Open MPI refuses to start as root without these; LAMMPS here has no OpenMP package.
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1
n=4000
g0=0.01
omega=0.01
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

echo "machine: $(nproc --all) cores, load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
facts=$("$export_scene" --n=$n --out="$work/scene.data" 2>"$work/export.err") || { cat "$work/export.err" >&2; exit 1; }
cat "$work/export.err"
echo "ours:   $facts"
dense_facts=$("$export_scene" --dense --out="$work/dense.data" 2>"$work/export.err") || { cat "$work/export.err" >&2; exit 1; }
cat "$work/export.err"
echo "ours (dense): $dense_facts"

# Our engine: one run of bench_shear; prints "wall_s cpu_s".
ours() {
  "$bench" --sizes=$n --threads="$1" --stress_sizes=none --dense=none --steps="$steps" --max_particle_steps=1000000000000 \
    --benchmark_format=json 2>"$work/bench.err" >"$work/bench.json" || { cat "$work/bench.err" >&2; exit 1; }
  "$py" -c '
import json, sys
b = json.load(sys.stdin)["benchmarks"][0]
scale = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[b["time_unit"]]
assert int(b["steps"]) == int(sys.argv[1]), "bench_shear ran %s steps" % b["steps"]
print(b["real_time"] * scale, b["cpu_time"] * scale)' "$steps" <"$work/bench.json"
}

# Our OscillationRun on the dense scene; prints "wall_s cpu_s steps dt".
ours_dense() {
  "$bench" --sizes=none --threads=1 --dense=oscillation --benchmark_format=json \
    2>"$work/bench.err" >"$work/bench.json" || { cat "$work/bench.err" >&2; exit 1; }
  "$py" -c '
import json, sys
b = json.load(sys.stdin)["benchmarks"][0]
scale = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[b["time_unit"]]
assert b["name"].startswith("dense_oscillation/"), b["name"]
print(b["real_time"] * scale, b["cpu_time"] * scale, int(b["steps"]), repr(b["dt"]))' <"$work/bench.json"
}

# LAMMPS: prints "loop_s cpu_s"; checks that it read the same scene (N, box, total mass, pressure at step 0).
#   lammps RANKS [DATA FACTS STEPS EXTRA_LMP_ARGS...]  (default: the light scene)
lammps() {
  local ranks=$1 log=$work/lammps_$1.log data=${2:-$work/scene.data} scene_facts=${3:-$facts} nsteps=${4:-$steps}
  shift $(( $# < 4 ? $# : 4 ))
  local cmd=(lmp -in "$here/shear.lmp" -var data "$data" -var steps "$nsteps" -var g0 $g0 -var w $omega "$@"
             -log "$log" -screen none)
  if [[ $ranks -gt 1 ]]; then cmd=(mpirun -np "$ranks" "${cmd[@]}"); fi
  "${cmd[@]}" >"$work/lammps.out" 2>&1 || { tail -20 "$work/lammps.out" "$log" >&2; exit 1; }
  "$py" - "$log" "$scene_facts" "$nsteps" <<'EOF'
import re, sys
log, facts, steps = open(sys.argv[1]).read(), sys.argv[2].split(), int(sys.argv[3])
ours = dict(zip(facts[0::2], map(float, facts[1::2])))
scene = re.search(r"^LAMMPS_SCENE N (\S+) L (\S+) mass (\S+)", log, re.M)
loop = re.search(r"^Loop time of (\S+) on (\d+) procs for (\d+) steps with (\d+) atoms", log, re.M)
cpu = re.search(r"^(\S+)% CPU use with", log, re.M)
rows = re.findall(r"^\s*0\s+(\S+)\s+(\S+)\s+(\S+)\s*$", log, re.M)
if not (scene and loop and rows and cpu):
    sys.exit("could not parse the LAMMPS log")
n, L, mass = float(scene.group(1)), float(scene.group(2)), float(scene.group(3))
p0 = float(rows[0][0])
problems = []
if n != ours["N"]: problems.append("N %g vs ours %g" % (n, ours["N"]))
if abs(L - ours["L"]) > 1e-12 * ours["L"]: problems.append("box %r vs ours %r" % (L, ours["L"]))
if abs(mass - ours["mass"]) > 1e-9 * ours["mass"]: problems.append("total mass %r vs ours %r" % (mass, ours["mass"]))
# Same positions and contact law => the same contact pressure at step 0 (a zero here would mean
# LAMMPS computes no forces at all, e.g. the read_restart cutoff trap in PEERS notes).
if abs(p0 - ours["pressure"]) > 1e-6 * abs(ours["pressure"]): problems.append("pressure %r vs ours %r" % (p0, ours["pressure"]))
if int(loop.group(3)) != steps: problems.append("%s steps" % loop.group(3))
if problems:
    sys.exit("LAMMPS did not run the same scene: " + "; ".join(problems))
# LAMMPS reports the CPU share of its loop per rank; times the ranks gives its CPU time.
print(loop.group(1), float(loop.group(1)) * float(cpu.group(1)) / 100 * int(loop.group(2)))
EOF
}

median() { printf '%s\n' "$@" | sort -g | awk '{a[NR]=$1} END {m=(NR%2)?a[(NR+1)/2]:(a[NR/2]+a[NR/2+1])/2; printf "%.6g", m}'; }
rate() { awk -v t="$1" -v n=$n -v s="$steps" 'BEGIN {printf "%.3g", n*s/t}'; }

if [[ ${SHEARJAM_BENCH_ALL:-0} == 1 ]]; then
  echo "bench_shear, all sizes (docs/BENCHMARKS.md):"
  "$bench" --benchmark_counters_tabular=true 2>&1 | grep -v '^\*\*\*WARNING'
fi

echo "scene: N=$n phi=0.84, gamma0=$g0 omega=$omega dt=0.05, $steps steps, $reps repetitions"
o1=(); c1=(); l1=(); lc1=()
for ((r = 1; r <= reps; ++r)); do
  read -r wall cpu < <(ours 1)
  read -r lw lc < <(lammps 1)
  o1+=("$wall"); c1+=("$cpu"); l1+=("$lw"); lc1+=("$lc")
  printf 'rep %d: ours 1 thread %.3f s (cpu %.3f s), LAMMPS 1 rank %.3f s (cpu %.3f s)\n' "$r" "$wall" "$cpu" "$lw" "$lc"
done
o2=()
for ((r = 1; r <= reps; ++r)); do
  read -r wall cpu < <(ours 2)
  o2+=("$wall")
  printf 'rep %d: ours 2 threads %.3f s\n' "$r" "$wall"
done
read -r l2 _ < <(lammps 2)

mo1=$(median "${o1[@]}"); mc1=$(median "${c1[@]}"); ml1=$(median "${l1[@]}"); mlc1=$(median "${lc1[@]}")
mo2=$(median "${o2[@]}")
echo "load average at end: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "median wall times (s): ours 1 thread $mo1, ours 2 threads $mo2, LAMMPS 1 rank $ml1, LAMMPS 2 ranks $l2 (single run)"
echo "particle-steps/s: ours 1 thread $(rate "$mo1"), ours 2 threads $(rate "$mo2"), LAMMPS 1 rank $(rate "$ml1"), LAMMPS 2 ranks $(rate "$l2")"
awk -v a="$mo1" -v b="$mo2" 'BEGIN {printf "ours 2-thread scaling (N=4000): %.2fx\n", a/b}'
awk -v a="$l2" -v b="$mo2" 'BEGIN {printf "speedup vs LAMMPS (2 threads vs 2 ranks, N=4000): %.2f\n", a/b}'
# On a busy machine wall times include waiting for a core; CPU times (ours: process CPU time of the
# run, LAMMPS: its reported CPU share of the loop) show what each would take on a core of its own.
awk -v a="$mlc1" -v b="$mc1" 'BEGIN {printf "speedup vs LAMMPS on CPU time (1 thread, N=4000): %.2f\n", a/b}'

# The dense jammed scene, the real workload (stress every step on our side).
od=(); ld=(); odc=(); ldc=()
for ((r = 1; r <= reps; ++r)); do
  read -r wall cpu dsteps ddt < <(ours_dense)
  read -r lw lc < <(lammps 1 "$work/dense.data" "$dense_facts" "$dsteps" -var dt "$ddt" -var pxy_every 10 -var pxy_file "$work/pxy.txt")
  [[ $(grep -c '^[0-9]' "$work/pxy.txt") -gt $((dsteps / 10)) ]] || { echo "LAMMPS wrote no pxy every 10 steps" >&2; exit 1; }
  od+=("$wall"); ld+=("$lw"); odc+=("$cpu"); ldc+=("$lc")
  printf 'dense rep %d: ours OscillationRun 1 thread %.3f s (cpu %.3f s, %d steps of dt %s), LAMMPS 1 rank %.3f s (cpu %.3f s)\n' \
    "$r" "$wall" "$cpu" "$dsteps" "$ddt" "$lw" "$lc"
done
mod=$(median "${od[@]}"); mld=$(median "${ld[@]}")
echo "dense median wall times (s): ours 1 thread $mod, LAMMPS 1 rank $mld; particle-steps/s: ours" \
  "$(awk -v t="$mod" -v s="$dsteps" 'BEGIN {printf "%.3g", 4000*s/t}'), LAMMPS $(awk -v t="$mld" -v s="$dsteps" 'BEGIN {printf "%.3g", 4000*s/t}')"
echo "load average at end of the dense runs: $(cut -d' ' -f1-3 /proc/loadavg)"
awk -v a="$(median "${ldc[@]}")" -v b="$(median "${odc[@]}")" \
  'BEGIN {printf "speedup vs LAMMPS on CPU time (dense jammed, stress every step, 1 thread, N=4000): %.2f\n", a/b}'
awk -v a="$mld" -v b="$mod" 'BEGIN {printf "speedup vs LAMMPS (dense jammed, stress every step, 1 thread, N=4000): %.2f\n", a/b}'
awk -v a="$ml1" -v b="$mo1" 'BEGIN {printf "speedup vs LAMMPS (1 thread, N=4000): %.2f\n", a/b}'
