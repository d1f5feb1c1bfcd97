#!/bin/sh
# The random-spec OCP suite (docs/formulation.md, "Globalisation"): for each seed FIRST..LAST a random
# network with an mpc section (tests/support/random_spec.cpp; horizon 1 + seed mod 8, two LSTM layers at
# every fifth seed), in double and in float, checked by `nmpcgen verify --ocp STATES`: every QP method in
# converged mode (50 SQP iterations) from STATES warmed-up and adversarial states, against the reference
# solver's multi-start (status, objective within 1 %, bounds and hard rows). Prints one line per spec
# and a total; exits 1 if any spec fails.
#   random_ocp_suite.sh NMPCGEN RANDOM_SPEC FIRST LAST [STATES]
set -u
nmpcgen=$1 random_spec=$2 first=$3 last=$4 states=${5:-4}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
failed=0 specs=0
seed=$first
while [ "$seed" -le "$last" ]; do
    horizon=$((1 + seed % 8))
    lstm=1
    [ $((seed % 5)) -eq 0 ] && lstm=2
    for precision in double float; do
        spec=$dir/ocp$seed$precision.json
        "$random_spec" --seed "$seed" --name "ocp$seed" --precision $precision --lstm $lstm --horizon $horizon --out "$spec" || exit 2
        out=$("$nmpcgen" verify "$spec" --ocp "$states" --seed "$seed" 2>&1)
        specs=$((specs + 1))
        if printf '%s\n' "$out" | grep -q "^verify: PASS"; then
            printf 'seed %s %s N=%s:%s\n' "$seed" $precision $horizon "$(printf '%s\n' "$out" | grep '^ocp:' | cut -d: -f2- | cut -d';' -f1-2)"
        else
            failed=$((failed + 1))
            printf 'seed %s %s N=%s: FAIL\n%s\n' "$seed" $precision $horizon "$out"
        fi
    done
    seed=$((seed + 1))
done
echo "random OCP suite: $specs specs, $failed failed"
[ "$failed" -eq 0 ]
