#!/usr/bin/env bash
# Big-endian PowerPC checks under qemu-ppc (docs/targets.md):
#  1. the generated HCCI solver, float and double, cross-built for powerpc-linux-gnu, replays the x86-64
#     recorded loop (targets/common): every control within FLOAT_TOL / DOUBLE_TOL of x86-64's, statuses
#     equal;
#  2. the protocol library (runtime/proto) packs byte-identical datagrams on big-endian and little-endian
#     hosts and unpacks them to the same values (powerpc/proto_dump.c, outputs compared with cmp);
#  3. the runtime and the ECU simulator cross-build with powerpc/toolchain-powerpc.cmake;
#  4. a big-endian ECU (powerpc/ecu_client.c on runtime/proto) under qemu-ppc and the x86-64 runtime talk
#     UDP over 127.0.0.1 for UDP_CYCLES cycles, the ECU's port pinned (--ecu 127.0.0.1:PORT): every cycle
#     must get a valid reply with no fallback and no solver failure.
# Skipped (exit 0, with a message) when crossbuild-essential-powerpc or qemu-user are absent.
# Environment: TARGETS_BUILD_DIR (default build-targets/ in the checkout), NMPCGEN (a host nmpcgen;
# default build/generator/nmpcgen if present, else one is built), CYCLES (replay, default 200),
# UDP_CYCLES (default 300), JOBS.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
W=${TARGETS_BUILD_DIR:-$ROOT/build-targets}/powerpc
JOBS=${JOBS:-$(nproc 2>/dev/null || echo 2)}
CYCLES=${CYCLES:-200}
UDP_CYCLES=${UDP_CYCLES:-300}
FLOAT_TOL=1e-4
DOUBLE_TOL=1e-9
say() { echo "run_powerpc_tests: $*"; }
fail() { say "FAILED: $*"; exit 1; }

for tool in powerpc-linux-gnu-gcc powerpc-linux-gnu-g++ qemu-ppc python3 cc; do
  command -v "$tool" >/dev/null || { say "SKIPPED: $tool not found (Debian: crossbuild-essential-powerpc, qemu-user; .ci/install-deps)"; exit 0; }
done
for v in CYCLES UDP_CYCLES; do
  case ${!v} in ''|*[!0-9]*) fail "$v must be a positive integer, not \"${!v}\"" ;; esac
done
mkdir -p "$W"
. "$ROOT/runtime/host_generator.sh"
. "$ROOT/targets/common/record.sh"
QEMU=(qemu-ppc -L /usr/powerpc-linux-gnu)
PPCCC=(powerpc-linux-gnu-gcc -O2 -std=c99 -ffp-contract=off -Wall -Wextra -Wpedantic -Werror)
P=$ROOT/runtime/proto

# ---- 1. the solver on big-endian ----
for prec in float double; do
  g=$W/gen-$prec
  tol=$FLOAT_TOL
  [ $prec = double ] && tol=$DOUBLE_TOL
  "${PPCCC[@]}" -Wdouble-promotion -I"$g" -I"$C" "$C/replay.c" "$C/replay_hosted.c" "$W/replay_data-$prec.c" \
      "$g/hcci_model.c" "$g/hcci_qp.c" "$g/hcci_solver.c" -lm -o "$W/replay-ppc-$prec"
  file "$W/replay-ppc-$prec" | grep -q "MSB.*PowerPC" || fail "not a big-endian PowerPC binary"
  "${QEMU[@]}" "$W/replay-ppc-$prec" > "$W/ppc-$prec.txt" || fail "PowerPC $prec replay: NAN_DETECTED"
  say "PowerPC $prec: $(grep '^summary' "$W/ppc-$prec.txt")"
  compare_replay "PowerPC $prec" $prec $tol "$W/ppc-$prec.txt"
done

# ---- 2. byte order of the protocol ----
cc -O2 -std=c99 -Wall -Wextra -Wpedantic -Werror -I"$P" "$ROOT/targets/powerpc/proto_dump.c" "$P/nmpc_proto.c" -lm \
   -o "$W/proto_dump-x86"
"${PPCCC[@]}" -I"$P" "$ROOT/targets/powerpc/proto_dump.c" "$P/nmpc_proto.c" -lm -o "$W/proto_dump-ppc"
"$W/proto_dump-x86" > "$W/proto-x86.txt" || fail "proto_dump on x86-64"
"${QEMU[@]}" "$W/proto_dump-ppc" > "$W/proto-ppc.txt" || fail "proto_dump on PowerPC: a datagram did not unpack"
cmp "$W/proto-x86.txt" "$W/proto-ppc.txt" || fail "datagrams built on PowerPC differ from x86-64's (diff $W/proto-*.txt)"
say "protocol: $(grep -c '^[a-z].* [0-9]*:$' "$W/proto-x86.txt") datagrams (requests and replies, f64 and f32) and their tags" \
    "byte-identical on big- and little-endian, unpacked to the same values"

# ---- 3. the runtime cross-builds ----
cmake -S "$ROOT/runtime" -B "$W/runtime-ppc" -DCMAKE_TOOLCHAIN_FILE="$ROOT/targets/powerpc/toolchain-powerpc.cmake" \
      -DCMAKE_BUILD_TYPE=Release -DNMPCGEN_GENERATED_DIR="$W/gen-double" -DNMPCGEN_BUILD_TESTS=OFF \
      -DNMPCGEN_FP_CONTRACT_OFF=ON >/dev/null
cmake --build "$W/runtime-ppc" -j"$JOBS" --target nmpc_runtime_hcci nmpc_ecu_sim >/dev/null || fail "runtime cross build"
file "$W/runtime-ppc/nmpc_runtime_hcci" | grep -q "MSB.*PowerPC" || fail "the runtime is not a big-endian binary"
say "runtime and ECU simulator cross-built for PowerPC"

# ---- 4. big-endian ECU <-> x86-64 runtime over UDP ----
cmake -S "$ROOT/runtime" -B "$W/runtime-x86" -DCMAKE_BUILD_TYPE=Release -DNMPCGEN_GENERATED_DIR="$W/gen-double" \
      -DNMPCGEN_BUILD_TESTS=OFF -DNMPCGEN_FP_CONTRACT_OFF=ON >/dev/null
cmake --build "$W/runtime-x86" -j"$JOBS" --target nmpc_runtime_hcci >/dev/null || fail "x86-64 runtime build"
g=$W/gen-double
"${PPCCC[@]}" -I"$g" -I"$P" "$ROOT/targets/powerpc/ecu_client.c" "$P/nmpc_proto.c" "$g/hcci_model.c" \
    "$g/hcci_qp.c" "$g/hcci_solver.c" -lm -o "$W/ecu_client-ppc"
ECU_PORT=$(python3 -c 'import socket; s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
rm -f "$W/port"
"$W/runtime-x86/nmpc_runtime_hcci" --bind 127.0.0.1 --port 0 --port-file "$W/port" --ecu "127.0.0.1:$ECU_PORT" \
    --deadline-ms 2000 --quiet > "$W/runtime.out" 2>&1 &
RT_PID=$!
for _ in $(seq 1 300); do [ -s "$W/port" ] && break; sleep 0.05; done
[ -s "$W/port" ] || { cat "$W/runtime.out"; kill "$RT_PID" 2>/dev/null; fail "the x86-64 runtime did not start"; }
rc=0
"${QEMU[@]}" "$W/ecu_client-ppc" 127.0.0.1 "$(cat "$W/port")" "$ECU_PORT" "$UDP_CYCLES" > "$W/ecu_client.out" || rc=$?
kill -TERM "$RT_PID"
wait "$RT_PID" || true
cat "$W/ecu_client.out"
grep -o "nmpc_runtime: final rx=[0-9]* accepted=[0-9]* replies=[0-9]* dropped=[0-9]*" "$W/runtime.out" || true
[ $rc -eq 0 ] || fail "the big-endian ECU got bad, missing or fallback replies"
grep -q "replies=$UDP_CYCLES dropped=0 " "$W/runtime.out" || fail "the runtime did not answer every request or dropped one"
say "all PowerPC checks passed"
