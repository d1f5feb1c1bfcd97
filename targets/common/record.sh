# Sourced by run_cortex_m_tests.sh and run_powerpc_tests.sh: generates the HCCI solver in float (the
# spec with "precision": "float" and the validator's float QP tolerance) and double (specs/hcci.json)
# into $W/gen-<precision>, records the x86-64 closed loop of each ($CYCLES cycles, loop_record.c) as
# $W/replay_data-<precision>.c, replays that on x86-64 into $W/x86-<precision>.txt (which must reproduce
# the loop bit for bit) and builds $W/loop_compare. Needs ROOT, W, GEN, CYCLES, say() and fail().
C=$ROOT/targets/common
python3 - "$ROOT/specs/hcci.json" "$W/hcci_float.json" <<'PY'
import json, sys
spec = json.load(open(sys.argv[1]))
spec["precision"] = "float"
spec["mpc"]["solver"]["qp"].pop("tolerance", None)  # 1e-8 is below float's reach (docs/spec.md)
json.dump(spec, open(sys.argv[2], "w"), indent=1)
PY
HOSTCC=(cc -O2 -std=c99 -ffp-contract=off -Wall -Wextra -Wpedantic -Werror -Wdouble-promotion)
"${HOSTCC[@]}" "$C/loop_compare.c" -lm -o "$W/loop_compare"
for prec in float double; do
  spec=$ROOT/specs/hcci.json
  [ $prec = float ] && spec=$W/hcci_float.json
  rm -rf "$W/gen-$prec"
  "$GEN" generate "$spec" -o "$W/gen-$prec" -q
  g=$W/gen-$prec
  "${HOSTCC[@]}" -I"$g" -I"$C" "$C/loop_record.c" "$g/hcci_model.c" "$g/hcci_qp.c" "$g/hcci_solver.c" -lm \
      -o "$W/loop_record-$prec"
  "$W/loop_record-$prec" "$CYCLES" "$W/replay_data-$prec.c" > "$W/loop-$prec.txt"
  "${HOSTCC[@]}" -I"$g" -I"$C" "$C/replay.c" "$C/replay_hosted.c" "$W/replay_data-$prec.c" "$g/hcci_model.c" \
      "$g/hcci_qp.c" "$g/hcci_solver.c" -lm -o "$W/replay-x86-$prec"
  "$W/replay-x86-$prec" > "$W/x86-$prec.txt" || fail "x86-64 $prec replay: a cycle returned NAN_DETECTED"
  cmp -s <(grep '^cycle' "$W/loop-$prec.txt") <(grep '^cycle' "$W/x86-$prec.txt") ||
    fail "the x86-64 $prec replay does not reproduce the recorded loop"
  say "x86-64 $prec: $CYCLES cycles recorded, replay identical; $(grep '^summary' "$W/x86-$prec.txt")"
done

# compare_replay NAME PRECISION TOLERANCE OUTPUT: every control within the tolerance, every status equal
compare_replay() {
  "$W/loop_compare" "$W/x86-$2.txt" "$4" "$3" "$3" || fail "$1: controls differ from the x86-64 $2 build"
  [ "$(grep '^cycle' "$W/x86-$2.txt" | awk '{print $4}')" = "$(grep '^cycle' "$4" | awk '{print $4}')" ] ||
    fail "$1: statuses differ from the x86-64 $2 build"
}
