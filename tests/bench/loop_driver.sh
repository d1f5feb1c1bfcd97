#!/bin/sh
# Builds tests/bench/loop_driver.c against a variant of specs/hcci.json and runs it: a deterministic
# closed loop whose iteration counts (and, under valgrind --tool=callgrind, instruction counts) do not
# depend on the machine's noise. Needs a host build (BUILD, default ./build) for nmpcgen and the
# benchmark's spec_variant tool.
#   tests/bench/loop_driver.sh [--precision double|float] [--qp-method auto|riccati|condensed] \
#                              [--valgrind] [--seeds "S1 S2 ..."] CYCLES [RTI [QP_TOLERANCE [QP_WARM_START]]]
# LOOP_DRIVER_TRACE=1 prints a line every 25 cycles. --seeds runs the loop once per noise seed (one line
# each, starting "seed S:"); the default is one run with seed 1.
set -eu
root=$(cd "$(dirname "$0")/../.." && pwd)
build=${BUILD:-$root/build}
nmpcgen=$build/generator/nmpcgen
variant=$build/tests/bench/bench_spec_variant
for tool in "$nmpcgen" "$variant"; do
    [ -x "$tool" ] || { echo "loop_driver.sh: $tool not found: build the project first (cmake --build $build)" >&2; exit 2; }
done
args="" valgrind="" seeds=""
while [ $# -gt 0 ]; do
    case $1 in
        --precision|--qp-method) args="$args $1 $2"; shift 2 ;;
        --valgrind) valgrind="valgrind --tool=callgrind --callgrind-out-file=callgrind.loop_driver.out"; shift ;;
        --seeds) seeds=$2; shift 2 ;;
        *) break ;;
    esac
done
[ $# -ge 1 ] || { echo "loop_driver.sh: CYCLES missing (usage in the script's header)" >&2; exit 2; }
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
# shellcheck disable=SC2086
"$variant" --in "$root/specs/hcci.json" --out "$dir/spec.json" --name hcci $args
"$nmpcgen" generate "$dir/spec.json" -o "$dir/gen" -q
${CC:-cc} -O3 -DNDEBUG -std=c99 -I"$dir/gen" "$root/tests/bench/loop_driver.c" "$dir/gen/hcci_model.c" \
    "$dir/gen/hcci_qp.c" "$dir/gen/hcci_solver.c" -lm -o "$dir/loop_driver"
if [ -z "$seeds" ]; then
    $valgrind "$dir/loop_driver" "$@"
else
    for seed in $seeds; do
        printf 'seed %s: ' "$seed"
        LOOP_DRIVER_SEED=$seed $valgrind "$dir/loop_driver" "$@"
    done
fi
