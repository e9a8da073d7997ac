#!/usr/bin/env bash
# Measures the speed targets of issue 12 in one run, side by side, and prints one line per target
# with its verdict (docs/BENCHMARKS.md quotes these). Builds nothing; about 6 minutes on an idle
# 2-core machine. Run it on an idle machine: two-thread figures beside other work say nothing.
#
#   tests/bench/issue12_targets.sh BUILD_DIR [OUT_DIR]
#
# 1. run_vs_lammps.sh BUILD_DIR 20000 3: dense jammed scene (stress every step) and light scene.
# 2. One thread, stress every step over the plain step: light N = 4000 and the dense scene, 10,000
#    steps, medians of 5 repetitions interleaved at random.
# 5. One to two threads at N = 4000 and 16,000 (10,000 steps, adaptive and the team forced on,
#    medians of 3 interleaved at random), and
#    the adaptive two threads beside a busy core (`yes`) against one thread beside it.
# 6. One thread, N = 1e3 ... 1.024e6 at the same 2000 steps each (the same strain history at every
#    size), medians of 3: largest over smallest.
# Targets 3, 4 and 7 are not speed runs (docs/BENCHMARKS.md has them).
# Raw outputs go to OUT_DIR (default: a new temporary folder), named by target.
set -euo pipefail

[[ $# -ge 1 && $# -le 2 ]] || { echo "usage: $0 BUILD_DIR [OUT_DIR]" >&2; exit 2; }
build=$1
out=${2:-$(mktemp -d)}
mkdir -p "$out"
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
bench=$build/tests/bench/bench_shear
[[ -x $bench ]] || { echo "missing $bench: build the target bench_shear in $build first" >&2; exit 1; }
echo "raw outputs in $out; $(nproc) cores; load average $(cut -d' ' -f1-3 /proc/loadavg)"

# The ns_per_particle_step of benchmark NAME (its name up to '/iterations', e.g.
# shear/N:4000/threads:2/steps:10000 or .../steps:10000/fixed) in FILE: the median row, or without
# repetitions the row itself.
ns() {
  local file=$1 name=$2 row
  row=$(grep -E "^$name/iterations" "$file" | grep '_median' || true)
  [[ -n $row ]] || row=$(grep -E "^$name/iterations" "$file" | head -1)
  sed -E 's/.*ns_per_particle_step=([0-9.]+).*/\1/' <<<"$row"
}
ratio() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.3f", a / b }'; }
verdict() { awk -v x="$1" -v op="$2" -v t="$3" 'BEGIN { ok = op == "<=" ? x <= t : x >= t; print ok ? "met" : "missed" }'; }

bash "$here/run_vs_lammps.sh" "$build" 20000 3 >"$out/t1_run_vs_lammps.txt" 2>&1
dense_x=$(grep -E '^speedup vs LAMMPS \(dense' "$out/t1_run_vs_lammps.txt" | sed 's/.*: //')
light_x=$(grep -E '^speedup vs LAMMPS \(1 thread' "$out/t1_run_vs_lammps.txt" | sed 's/.*: //')

"$bench" --sizes=4000 --stress_sizes=4000 --threads=1 --dense=step,stress --steps=10000 \
  --benchmark_repetitions=5 --benchmark_enable_random_interleaving=true >"$out/t2_stress.txt" 2>&1
light_plain=$(ns "$out/t2_stress.txt" 'shear/N:4000/threads:1/steps:10000')
light_stress=$(ns "$out/t2_stress.txt" 'shear_stress/N:4000/threads:1/steps:10000')
dense_plain=$(ns "$out/t2_stress.txt" 'dense_step/N:4000/threads:1/steps:10000')
dense_stress=$(ns "$out/t2_stress.txt" 'dense_stress/N:4000/threads:1/steps:10000')

"$bench" --sizes=4000,16000 --threads=1,2 --stress_sizes=none --dense=none --steps=10000 --fixed=both \
  --benchmark_repetitions=3 --benchmark_enable_random_interleaving=true >"$out/t5_threads.txt" 2>&1
yes >/dev/null &
hog=$!
trap 'kill $hog 2>/dev/null || true' EXIT
"$bench" --sizes=4000 --threads=1,2 --stress_sizes=none --dense=none --steps=10000 >"$out/t5_busy.txt" 2>&1
kill $hog
trap - EXIT

"$bench" --threads=1 --dense=none --stress_sizes=none --steps=2000 --max_particle_steps=3000000000 \
  --benchmark_repetitions=3 --benchmark_enable_random_interleaving=true >"$out/t6_sizes.txt" 2>&1

s2_light=$(ratio "$light_stress" "$light_plain")
s2_dense=$(ratio "$dense_stress" "$dense_plain")
# "Xx (one / two ns), verdict; team alone Yx" for N at 10,000 steps against the target MIN.
scaling() {
  local n=$1 min=$2 one two team x
  one=$(ns "$out/t5_threads.txt" "shear/N:$n/threads:1/steps:10000")
  two=$(ns "$out/t5_threads.txt" "shear/N:$n/threads:2/steps:10000")
  team=$(ns "$out/t5_threads.txt" "shear/N:$n/threads:2/steps:10000/fixed")
  x=$(ratio "$one" "$two")
  echo "${x}x ($one / $two ns), $(verdict "$x" '>=' "$min"); team alone $(ratio "$one" "$team")x"
}
busy_1=$(ns "$out/t5_busy.txt" 'shear/N:4000/threads:1/steps:10000')
busy_2=$(ns "$out/t5_busy.txt" 'shear/N:4000/threads:2/steps:10000')
busy=$(ratio "$busy_2" "$busy_1")
sizes=$(for n in 1000 4000 16000 64000 256000 1024000; do ns "$out/t6_sizes.txt" "shear/N:$n/threads:1/steps:2000"; done)
flat=$(awk 'NR == 1 { lo = hi = $1 } { lo = $1 < lo ? $1 : lo; hi = $1 > hi ? $1 : hi } END { printf "%.3f", hi / lo }' <<<"$sizes")

echo "target 1, dense jammed scene against LAMMPS (at least 4, aim 6): ${dense_x}x, $(verdict "$dense_x" '>=' 4) (aim $(verdict "$dense_x" '>=' 6)); light scene ${light_x}x"
echo "target 2, stress every step over the plain step, one thread (<= 1.10): light ${s2_light} (${light_stress} / ${light_plain} ns), $(verdict "$s2_light" '<=' 1.10); dense ${s2_dense} (${dense_stress} / ${dense_plain} ns), $(verdict "$s2_dense" '<=' 1.10)"
echo "target 5, 1 -> 2 threads, adaptive (>= 1.6 at N = 4000, >= 1.8 at 16,000): N = 4000 $(scaling 4000 1.6); N = 16,000 $(scaling 16000 1.8)"
echo "target 5, two threads beside a busy core over one thread beside it (<= 1, never slower): ${busy} ($busy_2 / $busy_1 ns), $(verdict "$busy" '<=' 1.0)"
echo "target 6, cost per particle-step from N = 1e3 to 1.024e6, largest over smallest (<= 1.3): ${flat} ($(tr '\n' ' ' <<<"$sizes")ns), $(verdict "$flat" '<=' 1.3)"
