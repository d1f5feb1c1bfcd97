#!/usr/bin/env bash
# AddressSanitizer + UndefinedBehaviorSanitizer build of the runtime (solver, runtime, ECU-side library, ECU
# simulator, plant) with clang, in its own build directory, and its whole CTest suite there: unit tests and
# the loopback/fault tests (which then run the sanitized runtime and ECU simulator processes).
#
# Environment: SANITIZER_BUILD_DIR (default build-sanitize/ in the checkout), NMPCGEN_SANITIZE (default
# address,undefined), NMPCGEN (host nmpcgen; default build/generator/nmpcgen if present, else built), JOBS.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
W=${SANITIZER_BUILD_DIR:-$ROOT/build-sanitize}  # inside the checkout: two checkouts never share a cache
SAN=${NMPCGEN_SANITIZE:-address,undefined}
JOBS=${JOBS:-$(nproc 2>/dev/null || echo 2)}
say() { echo "run_sanitizer_tests: $*"; }
command -v clang >/dev/null && command -v clang++ >/dev/null || { say "clang not found (.ci/install-deps)"; exit 1; }
mkdir -p "$W"

. "$ROOT/runtime/host_generator.sh"

say "configuring $W/build with clang, -fsanitize=$SAN"
cmake -S "$ROOT/runtime" -B "$W/build" -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
      -DCMAKE_BUILD_TYPE=RelWithDebInfo -DNMPCGEN_EXECUTABLE="$GEN" -DNMPCGEN_SANITIZE="$SAN" \
      -DNMPCGEN_RUNTIME_FUZZ=OFF >/dev/null
cmake --build "$W/build" -j"$JOBS" >/dev/null
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:strict_string_checks=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
say "running the sanitized test suite"
ctest --test-dir "$W/build" -j"$JOBS" --output-on-failure --timeout 600
say "passed"
