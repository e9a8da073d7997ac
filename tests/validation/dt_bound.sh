#!/usr/bin/env bash
# Which time steps a preparation survives (issue 11, "Accepted means runnable"): the paper's
# compression from the random placement, through the CLI's embedded daemon on a temporary
# database, for each DT and seed. Prints dt, seed, the job's end state and the first words of
# its message. Usage: tests/validation/dt_bound.sh CLI [N] [DTS] [SEEDS]
set -euo pipefail
cli=${1:?usage: dt_bound.sh path/to/shearjam [N] [DTS] [SEEDS]}
n=${2:-64}
dts=${3:-0.05,0.08,0.1,0.12,0.15,0.2}
seeds=${4:-1,2,3}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
echo "dt,seed,outcome,message"
for dt in ${dts//,/ }; do
  for seed in ${seeds//,/ }; do
    set +e
    out=$("$cli" --db "$dir/dt.db" submit --force prepare --n "$n" --phi 0.84 --dphi 1e-2 --seed "$seed" --dt "$dt" 2>&1)
    rc=$?
    set -e
    if [[ $rc -eq 0 ]]; then echo "$dt,$seed,SUCCEEDED,"; else
      msg=$(printf '%s\n' "$out" | grep -m1 -E 'outran|runaway|non-finite|out of range|FAILED' | cut -c1-160 | tr ',' ';')
      echo "$dt,$seed,FAILED (exit $rc),$msg"
    fi
  done
done
