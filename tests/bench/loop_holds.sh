#!/bin/sh
# Checks that a closed loop of tests/bench/loop_driver.sh holds its references for every noise seed:
#   tests/bench/loop_holds.sh MAX_RMSE MIN_SUCCESS SEEDS [loop_driver.sh options and arguments]
# Fails when a seed's settled IMEP RMSE (bar) exceeds MAX_RMSE or fewer than MIN_SUCCESS of its cycles
# end with status SUCCESS. Prints every seed's line and one verdict.
set -eu
[ $# -ge 4 ] || { echo "loop_holds.sh: usage: MAX_RMSE MIN_SUCCESS SEEDS LOOP_DRIVER_ARGS..." >&2; exit 2; }
max_rmse=$1 min_success=$2 seeds=$3
shift 3
out=$("$(dirname "$0")/loop_driver.sh" --seeds "$seeds" "$@")
printf '%s\n' "$out"
printf '%s\n' "$out" | awk -v max_rmse="$max_rmse" -v min_success="$min_success" -v want="$(echo $seeds | wc -w)" '
    /^seed / {
        ++n
        for (i = 1; i <= NF; ++i) {
            if ($i == "SUCCESS") ok = $(i + 1)
            if ($i == "RMSE") rmse = $(i + 1)
        }
        if (rmse + 0 > max_rmse + 0) { printf "loop_holds: %s settled IMEP RMSE %s bar > %s: the loop lost its reference\n", $2, rmse, max_rmse; bad = 1 }
        if (ok + 0 < min_success + 0) { printf "loop_holds: %s %s cycles with SUCCESS < %s\n", $2, ok, min_success; bad = 1 }
    }
    END {
        if (n != want) { printf "loop_holds: %d of %d seeds reported\n", n, want; bad = 1 }
        if (bad) exit 1
        printf "loop_holds: all %d seeds within RMSE %s bar and >= %s successes\n", n, max_rmse, min_success
    }'
