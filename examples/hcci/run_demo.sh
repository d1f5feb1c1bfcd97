#!/usr/bin/env bash
# The HCCI demo: installs the Debian packages nmpcgen needs, configures and builds in build/ (Release),
# which generates the NMPC from specs/hcci.json, runs it in closed loop on the plant simulator for the
# paper's 650-cycle experiment into out/hcci, draws Fig. 3 and Fig. 4 and prints the summary table.
#
#   examples/hcci/run_demo.sh [hcci_closed_loop options, e.g. --mismatch ignition_slow or --mode rti]
#
# Runs on a fresh Debian 12 as root (or with sudo). Paths are relative to the repository root.
set -euo pipefail
"$(dirname "$0")/../../.ci/install-deps"
cd "$(dirname "$0")/../.."

jobs=$(nproc 2>/dev/null || echo 2)
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
# The closed loop and what it needs (generator, generated solver, plant); `cmake --build build` builds
# everything including the tests.
cmake --build build -j"$jobs" --target hcci_closed_loop

for a in "$@"; do
  if [ "$a" = "--all-mismatch" ]; then  # one run per plant case, one table; plot a case's folder yourself
    build/examples/hcci/hcci_closed_loop --out out/hcci "$@"
    echo "per-case results in out/hcci/<case>/; plot one with: /usr/bin/python3 examples/hcci/plot_closed_loop.py out/hcci/<case>"
    exit 0
  fi
done
# the run's table is printed once, at the end (errors still reach stderr)
build/examples/hcci/hcci_closed_loop --out out/hcci "$@" > /dev/null
/usr/bin/python3 examples/hcci/plot_closed_loop.py out/hcci

echo
cat out/hcci/summary_table.txt
echo "files: out/hcci/summary.json, out/hcci/cycles.csv, out/hcci/fig3_tracking.png, out/hcci/fig4_lstm_states.png"
