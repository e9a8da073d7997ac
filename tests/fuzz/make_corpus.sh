#!/usr/bin/env bash
# Writes the seed corpus of the fuzz targets into DIR/{state,lammps,spec,json_spec}/ with the
# project's own encoders (tests/fuzz/make_seeds.cc). Usage: make_corpus.sh BUILD_DIR [DIR]
# BUILD_DIR is a configured build (the fuzz one or a normal one); DIR defaults to BUILD_DIR/fuzz-corpus.
set -euo pipefail
build=${1:?usage: make_corpus.sh BUILD_DIR [DIR]}
dir=${2:-$build/fuzz-corpus}
cmake --build "$build" --target fuzz_make_seeds -j1 >/dev/null
gen=$(find "$build" -type f -name fuzz_make_seeds -perm -u+x | head -n1)
[[ -x $gen ]] || { echo "make_corpus.sh: fuzz_make_seeds not built in $build" >&2; exit 1; }
"$gen" "$dir"
for t in "$dir"/*/; do
  printf '%-10s %2d seeds, %6d bytes\n' "$(basename "$t")" "$(ls "$t" | wc -l)" "$(cat "$t"/* | wc -c)"
done
