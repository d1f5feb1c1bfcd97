#!/usr/bin/env bash
# Every test of nmpcgen, as CI runs it: installs the Debian packages it needs, builds in build/ (Release),
# runs the CTest suite (unit, generated-code, HCCI example, runtime loopback and fault tests, bounded
# fuzzing), then the sanitizer build and the aarch64 build under qemu when their scripts exist.
set -euo pipefail
cd "$(dirname "$0")/.."
.ci/install-deps
jobs=$(nproc 2>/dev/null || echo 2)
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$jobs"
ctest --test-dir build -j"$jobs" --output-on-failure --timeout 900
if [ -x runtime/run_sanitizer_tests.sh ]; then
  runtime/run_sanitizer_tests.sh
fi
if [ -x runtime/run_aarch64_tests.sh ]; then
  runtime/run_aarch64_tests.sh
fi
echo "run_all: every test passed"
