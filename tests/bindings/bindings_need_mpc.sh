#!/bin/sh
# generate --python / --mex on a spec without an mpc section (specs/hcci.json without it): exit 1, the
# message naming the flag, nothing written (CTest generate_bindings_need_mpc).
#   bindings_need_mpc.sh NMPCGEN SOURCE_DIR WORK_DIR
set -u
nmpcgen=$1 src=$2 work=$3
rm -rf "$work"
mkdir -p "$work"
/usr/bin/python3 -c 'import json, sys; d = json.load(open(sys.argv[1])); d.pop("mpc"); json.dump(d, open(sys.argv[2], "w"))' \
    "$src/specs/hcci.json" "$work/model_only.json" || exit 1
for flag in --python --mex; do
    "$nmpcgen" generate "$work/model_only.json" -o "$work/out" $flag 2>"$work/err"
    rc=$?
    expected="$work/model_only.json: error: $flag: the bindings wrap the solver, and this spec has no \"mpc\" section"
    if [ $rc -ne 1 ] || [ -e "$work/out" ] || ! grep -qxF "$expected" "$work/err"; then
        echo "generate $flag: exit $rc, output folder $( [ -e "$work/out" ] && echo written || echo absent ), stderr:"
        cat "$work/err"
        exit 1
    fi
done
echo "PASS: --python and --mex refused a spec without mpc, nothing written"
