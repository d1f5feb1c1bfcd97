#!/usr/bin/env bash
# Every test of nmpcgen, as CI runs it: installs the Debian packages it needs, builds in build/ (Release),
# runs the CTest suite (unit, generated-code, HCCI example, runtime loopback and fault tests, bounded
# fuzzing, the Debian package and find_package(nmpcgen) against it), then the sanitizer build, the aarch64 build under qemu and the embedded targets (targets/: Cortex-M
# under qemu-system-arm, big-endian PowerPC under qemu-ppc) when their scripts exist.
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
for script in targets/run_cortex_m_tests.sh targets/run_powerpc_tests.sh; do
  if [ -x "$script" ]; then
    "$script"
  fi
done
echo "run_all: every test passed"
