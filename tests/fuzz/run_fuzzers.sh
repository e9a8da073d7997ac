#!/usr/bin/env bash
# Builds the libFuzzer targets with ASan + UBSan (clang++, build dir build-fuzz), writes the seed
# corpus, and runs each target for RUNS executions (default 100000), one target at a time, each in
# one process (libFuzzer's default: one job, one worker; an explicit -jobs=1 would only move the
# run into a child process logging to ./fuzz-0.log). The machine is shared: nothing in parallel. Prints executions, wall time and the outcome per target and
# exits non-zero if any target crashed; libFuzzer then leaves crash-* files in the artifact dir.
# Usage: tests/fuzz/run_fuzzers.sh [RUNS] [TARGET...]     (targets: state lammps spec json_spec)
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/../.." && pwd)
build=${SHEARJAM_FUZZ_BUILD:-$root/build-fuzz}
runs=${1:-100000}
shift || true
targets=("$@")
[[ ${#targets[@]} -gt 0 ]] || targets=(state lammps spec json_spec)

mkdir -p "$build"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=Debug \
  -DSHEARJAM_FUZZ=ON -DSHEARJAM_BUILD_BENCH=OFF >"$build/configure.log" 2>&1 ||
  { cat "$build/configure.log"; exit 1; }
cmake --build "$build" --target fuzz_all -j"${SHEARJAM_FUZZ_BUILD_JOBS:-2}"

corpus=$build/fuzz-corpus
"$here/make_corpus.sh" "$build" "$corpus/seeds"
artifacts=$build/fuzz-artifacts
mkdir -p "$artifacts"

# Detect leaks too; abort (not just report) on the first UBSan finding.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:symbolize=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}

status=0
summary=()
for t in "${targets[@]}"; do
  exe=$build/tests/fuzz/fuzz_$t
  [[ -x $exe ]] || { echo "run_fuzzers.sh: $exe was not built" >&2; exit 1; }
  work=$corpus/work_$t       # the corpus libFuzzer grows (kept between runs)
  mkdir -p "$work" "$artifacts/$t"
  dict=()
  [[ -f $here/$t.dict ]] && dict=(-dict="$here/$t.dict")
  seeds=("$corpus/seeds/$t")
  [[ -d $here/regressions/$t ]] && seeds+=("$here/regressions/$t")
  log=$build/fuzz_$t.log
  echo "== fuzz_$t: $runs runs"
  start=$(date +%s.%N)
  set +e
  "$exe" -runs="$runs" -max_len="${SHEARJAM_FUZZ_MAX_LEN:-4096}" -timeout=10 -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix="$artifacts/$t/" "${dict[@]}" "$work" "${seeds[@]}" >"$log" 2>&1
  rc=$?
  set -e
  end=$(date +%s.%N)
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n1)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -n1 | cut -d' ' -f2)
  secs=$(awk -v a="$start" -v b="$end" 'BEGIN { printf "%.1f", b - a }')
  if [[ $rc -eq 0 ]]; then outcome="no crash"; else outcome="CRASH (rc $rc, see $log)"; status=1; tail -n 40 "$log"; fi
  line=$(printf 'fuzz_%-10s executions %-8s time %7s s  coverage %-5s %s' "$t" "${execs:-?}" "$secs" "${cov:-?}" "$outcome")
  echo "$line"
  summary+=("$line")
done
echo
echo "== summary (runs=$runs, ASan+UBSan, one process per target, one target at a time)"
printf '%s\n' "${summary[@]}"
exit $status
