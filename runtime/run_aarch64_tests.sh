#!/usr/bin/env bash
# Cross-builds the generated HCCI solver, the runtime and its unit tests for aarch64 (Cortex-A72) with
# runtime/toolchain-aarch64.cmake, runs the unit tests under qemu-aarch64, checks that the aarch64 build
# computes the same controls as the x86-64 build, and runs the aarch64 runtime (under qemu) against the
# x86-64 ECU simulator over UDP.
#
# Tolerance of the control comparison (docs/runtime.md, "Cross-architecture check"): both builds use
# -ffp-contract=off, so the compiled arithmetic is the same IEEE double sequence on both; what remains are
# glibc's libm (exp/tanh/log/pow... have FMA-specific x86-64 variants selected at run time that can differ in
# the last bit) and nothing else. Replaying the x86 measurements through the aarch64 observer + solver must
# agree within |a - b| <= 1e-9 + 1e-9 |b|; the closed loop (where the plant feeds differences back) is
# reported and must agree within 1e-6 + 1e-6 |b|.
#
# Environment: AARCH64_BUILD_DIR (default build-aarch64/ in the checkout), NMPCGEN (a host nmpcgen binary;
# default: build/generator/nmpcgen if present, else one is built), JOBS.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
W=${AARCH64_BUILD_DIR:-$ROOT/build-aarch64}  # inside the checkout: two checkouts never share a cache
JOBS=${JOBS:-$(nproc 2>/dev/null || echo 2)}
CYCLES=${CYCLES:-600}
mkdir -p "$W"
say() { echo "run_aarch64_tests: $*"; }

for tool in aarch64-linux-gnu-gcc aarch64-linux-gnu-g++ qemu-aarch64; do
  command -v "$tool" >/dev/null || { say "$tool not found: install crossbuild-essential-arm64 and qemu-user (.ci/install-deps)"; exit 1; }
done

# 1. host generator and the generated sources (shared by both builds)
. "$ROOT/runtime/host_generator.sh"
rm -rf "$W/gen"
"$GEN" generate "$ROOT/specs/hcci.json" -o "$W/gen" -q
TC=$ROOT/runtime/toolchain-aarch64.cmake

# 2. GoogleTest for aarch64 from Debian's googletest sources
if [ ! -f "$W/gtest/lib/cmake/GTest/GTestConfig.cmake" ]; then
  say "cross-building GoogleTest"
  cmake -S /usr/src/googletest -B "$W/gtest-build" -DCMAKE_TOOLCHAIN_FILE="$TC" -DCMAKE_BUILD_TYPE=Release \
        -DBUILD_GMOCK=OFF -DCMAKE_INSTALL_PREFIX="$W/gtest" >/dev/null
  cmake --build "$W/gtest-build" -j"$JOBS" >/dev/null
  cmake --install "$W/gtest-build" >/dev/null
fi

# 3. the aarch64 build (solver, runtime, ECU-side library, tests) and the x86-64 reference build
say "cross-building the runtime for aarch64 in $W/arm"
cmake -S "$ROOT/runtime" -B "$W/arm" -DCMAKE_TOOLCHAIN_FILE="$TC" -DCMAKE_BUILD_TYPE=Release \
      -DNMPCGEN_GENERATED_DIR="$W/gen" -DNMPCGEN_FP_CONTRACT_OFF=ON -DGTest_DIR="$W/gtest/lib/cmake/GTest" \
      -DNMPCGEN_RUNTIME_FUZZ=OFF >/dev/null
cmake --build "$W/arm" -j"$JOBS" >/dev/null
file "$W/arm/nmpc_runtime_hcci" | grep -q "ARM aarch64" || { say "not an aarch64 binary"; exit 1; }
say "building the x86-64 reference in $W/x86"
cmake -S "$ROOT/runtime" -B "$W/x86" -DCMAKE_BUILD_TYPE=Release -DNMPCGEN_GENERATED_DIR="$W/gen" \
      -DNMPCGEN_FP_CONTRACT_OFF=ON -DNMPCGEN_BUILD_TESTS=OFF >/dev/null
cmake --build "$W/x86" -j"$JOBS" --target rt_control_dump nmpc_ecu_sim >/dev/null

# 4. unit tests under qemu
say "unit tests under qemu-aarch64"
ctest --test-dir "$W/arm" -j"$JOBS" --output-on-failure --timeout 300 | tail -3

# 5. same controls as x86-64
QEMU=(qemu-aarch64 -L /usr/aarch64-linux-gnu)
"$W/x86/rt_control_dump" closed --cycles "$CYCLES" "$W/x86_closed.txt"
"${QEMU[@]}" "$W/arm/rt_control_dump" closed --cycles "$CYCLES" "$W/arm_closed.txt"
"${QEMU[@]}" "$W/arm/rt_control_dump" replay "$W/x86_closed.txt" "$W/arm_replay.txt"
say "replay of the x86-64 measurements on aarch64 (tolerance 1e-9 abs + 1e-9 rel):"
"$W/x86/rt_control_dump" compare "$W/arm_replay.txt" "$W/x86_closed.txt" 1e-9 1e-9
say "closed loop on aarch64 vs x86-64 (tolerance 1e-6 abs + 1e-6 rel):"
"$W/x86/rt_control_dump" compare "$W/arm_closed.txt" "$W/x86_closed.txt" 1e-6 1e-6

# 6. the aarch64 runtime over UDP (under qemu) with the x86-64 ECU simulator
say "aarch64 runtime under qemu <-> x86-64 ECU simulator, 300 cycles over UDP"
rm -f "$W/port"
"${QEMU[@]}" "$W/arm/nmpc_runtime_hcci" --bind 127.0.0.1 --port 0 --port-file "$W/port" --ecu 127.0.0.1 \
      --deadline-ms 2000 --quiet > "$W/arm_runtime.out" 2>&1 &
RT_PID=$!
for _ in $(seq 1 300); do [ -s "$W/port" ] && break; sleep 0.05; done
[ -s "$W/port" ] || { say "the aarch64 runtime did not start"; cat "$W/arm_runtime.out"; kill "$RT_PID" 2>/dev/null; exit 1; }
"$W/x86/nmpc_ecu_sim" --runtime "127.0.0.1:$(cat "$W/port")" --fast --cycles 300 --reply-timeout-ms 2000 \
      --summary "$W/udp_summary.json" --quiet
kill -TERM "$RT_PID"
wait "$RT_PID" || true
grep "nmpc_runtime: final" "$W/arm_runtime.out"
grep -q '"replies": 300,' "$W/udp_summary.json" || { say "not every cycle answered"; exit 1; }
grep -q '"fallbacks": 0,' "$W/udp_summary.json" || { say "fallbacks over UDP"; exit 1; }
say "all aarch64 checks passed"
