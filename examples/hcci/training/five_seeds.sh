#!/bin/bash
# Train the HCCI network with five seeds, run the closed loop with each and print the table of
# docs/hcci.md (section 3).
#
#   examples/hcci/training/five_seeds.sh BUILD OUT [SEEDS]
#
# BUILD: a configured build tree of this checkout; OUT: a folder for the data, the networks
# (spec_seedK.json, report_seedK.json, train_seedK.log) and the closed-loop results (netK/mmS/,
# committed/mmS/ for specs/hcci.json), table.md at the end; SEEDS: training seeds (default
# "0 1 2 3 4"). Resumable: a seed whose spec and report exist is not trained again, a network whose
# results exist is not run again, the data are collected only if OUT/hcci.csv is missing (delete OUT
# to start over). Each training is one thread under nice with no time guard, so every run completes
# its 750 epochs; environment: JOBS=2 trains two seeds at once, EPOCHS=N shortens the schedule (a
# quick check of the pipeline, not the table). BUILD is reconfigured with
# -DHCCI_CLOSED_LOOP_SPEC=<each network> to build hcci_closed_loop, and set back to specs/hcci.json
# at the end.
set -euo pipefail
[ $# -ge 2 ] || { sed -n 2,16p "$0"; exit 2; }
SRC=$(cd "$(dirname "$0")/../../.." && pwd)
BUILD=$(cd "$1" && pwd); mkdir -p "$2"; OUT=$(cd "$2" && pwd)
SEEDS=${3:-0 1 2 3 4}
JOBS=${JOBS:-1}
EPOCHS=${EPOCHS:-750}
PY=/usr/bin/python3
LABEL="simulated HCCI plant data (examples/hcci/plant: hcci_collect_data --cycles 65000 --seed 0)"

nice cmake --build "$BUILD" -j2 --target hcci_collect_data nmpcgen > "$OUT/build_tools.log"
[ -f "$OUT/hcci.csv" ] || "$BUILD/examples/hcci/plant/hcci_collect_data" --cycles 65000 --seed 0 --out "$OUT/hcci.csv" > /dev/null

train_one() {
  OMP_NUM_THREADS=1 nice -n 10 $PY "$SRC/examples/hcci/training/train.py" --data "$OUT/hcci.csv" \
    --out "$OUT/spec_seed$1.json" --report "$OUT/report_seed$1.json" --seed "$1" --threads 1 \
    --epochs "$EPOCHS" --max-minutes 0 --nmpcgen "$BUILD/generator/nmpcgen" --data-label "$LABEL" > "$OUT/train_seed$1.log" 2>&1
}
running=0
for k in $SEEDS; do
  [ -f "$OUT/spec_seed$k.json" ] && [ -f "$OUT/report_seed$k.json" ] && continue
  echo "training seed $k (log: $OUT/train_seed$k.log)"
  train_one "$k" &
  running=$((running + 1))
  if [ "$running" -ge "$JOBS" ]; then wait -n; running=$((running - 1)); fi
done
wait

restore() { cmake -S "$SRC" -B "$BUILD" -DHCCI_CLOSED_LOOP_SPEC="$SRC/specs/hcci.json" > /dev/null; }
trap restore EXIT
evaluate() {  # SPEC REPORT DIR: the 16 mismatch cases at plant seeds 1-3
  [ -f "$3/mm3/mismatch_summary.json" ] && return 0
  echo "closed loop: $1"
  cmake -S "$SRC" -B "$BUILD" -DHCCI_CLOSED_LOOP_SPEC="$1" > /dev/null
  nice cmake --build "$BUILD" -j2 --target hcci_closed_loop > "$OUT/build_closed_loop.log"
  for s in 1 2 3; do
    nice "$BUILD/examples/hcci/hcci_closed_loop" --all-mismatch --seed "$s" --training-report "$2" \
      --out "$3/mm$s" > "$3.mm$s.txt" 2>> "$OUT/closed_loop_stderr.log"
  done
}
for k in $SEEDS; do evaluate "$OUT/spec_seed$k.json" "$OUT/report_seed$k.json" "$OUT/net$k"; done
evaluate "$SRC/specs/hcci.json" "$SRC/examples/hcci/training/training_report.json" "$OUT/committed"
$PY "$SRC/examples/hcci/training/seed_table.py" "$OUT" --seeds "$(echo $SEEDS | tr ' ' ,)" \
  --committed-dir "$OUT/committed" | tee "$OUT/table.md"
