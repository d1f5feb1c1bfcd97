#!/usr/bin/env bash
# Bare-metal Cortex-M checks of the generated HCCI solver under QEMU (docs/targets.md):
#  1. the float variant of specs/hcci.json is generated and recorded: the x86-64 build runs the closed
#     loop (targets/common/loop_record.c) and writes the controller's inputs of every cycle to a C file;
#     the x86-64 replay of that file must reproduce the loop's controls bit for bit;
#  2. for the Cortex-M4F (QEMU mps2-an386) and the Cortex-M7 (mps2-an500) the solver, the replay and this
#     folder's startup code are built with cortex-m/toolchain-arm-none-eabi.cmake (hard-float ABI, -O2,
#     -Wdouble-promotion -Wfloat-conversion -Werror); the solver's objects and the image must reference no
#     double-precision routine (__aeabi_d*, sqrt, exp, ...), no heap (malloc, _sbrk) and no stdio;
#  3. the image runs under qemu-system-arm -icount shift=0 with semihosting output; every control must
#     agree with the x86-64 float build within FLOAT_TOL (|a - b| <= tol + tol |b|), every status must be
#     the same; prints the footprint (text, rodata, data/bss, the solver struct, the worst stack depth from
#     -fcallgraph-info and the measured high-water mark) and the instructions per cycle;
#  4. the double build on the same cores: on the M4F in software floating point (its FPU is single
#     precision), on the M7 in hardware, against the x86-64 double build within DOUBLE_TOL.
# Skipped (exit 0, with a message) when gcc-arm-none-eabi, libnewlib-arm-none-eabi or qemu-system-arm are
# absent. Environment: TARGETS_BUILD_DIR (default build-targets/ in the checkout), NMPCGEN (a host
# nmpcgen; default build/generator/nmpcgen if present, else one is built), CYCLES (default 200), JOBS.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
W=${TARGETS_BUILD_DIR:-$ROOT/build-targets}/cortex-m
JOBS=${JOBS:-$(nproc 2>/dev/null || echo 2)}
CYCLES=${CYCLES:-200}
FLOAT_TOL=1e-4   # float rounding (2^-24) through the QP's conditioning; the largest seen: docs/targets.md
DOUBLE_TOL=1e-9  # as the aarch64 replay (runtime/run_aarch64_tests.sh): the C libraries' exp differ
say() { echo "run_cortex_m_tests: $*"; }
fail() { say "FAILED: $*"; exit 1; }

for tool in arm-none-eabi-gcc arm-none-eabi-nm arm-none-eabi-size qemu-system-arm python3 cc; do
  command -v "$tool" >/dev/null || { say "SKIPPED: $tool not found (Debian: gcc-arm-none-eabi, qemu-system-arm; .ci/install-deps)"; exit 0; }
done
[ -f /usr/lib/arm-none-eabi/newlib/thumb/v7e-m+fp/hard/libm.a ] ||
  { say "SKIPPED: newlib's hard-float libm not found (Debian: libnewlib-arm-none-eabi; .ci/install-deps)"; exit 0; }
case $CYCLES in ''|*[!0-9]*) fail "CYCLES must be a positive integer, not \"$CYCLES\"" ;; esac
mkdir -p "$W"
. "$ROOT/runtime/host_generator.sh"

# ---- 1. generated folders and the x86-64 recordings (float and double) ----
. "$ROOT/targets/common/record.sh"

# ---- 2.-4. the images ----
run_image() { # name cpu board precision tolerance
  local name=$1 cpu=$2 board=$3 prec=$4 tol=$5 b=$W/$1 out=$W/$1.txt
  cmake -S "$ROOT/targets/cortex-m" -B "$b" -DCMAKE_TOOLCHAIN_FILE="$ROOT/targets/cortex-m/toolchain-arm-none-eabi.cmake" \
        -DNMPCGEN_ARM_CPU="$cpu" -DNMPCGEN_GENERATED_DIR="$W/gen-$prec" -DREPLAY_DATA="$W/replay_data-$prec.c" \
        -DTARGET_NAME="$name ($board)" >/dev/null
  cmake --build "$b" -j"$JOBS" >/dev/null || fail "$name: build"
  local elf=$b/replay_image.elf objs
  objs=$(find "$b/CMakeFiles/hcci_solver_objs.dir" -name '*.o' -o -name '*.obj' | sort)
  # no heap, no stdio, no system calls in the image; no double routine in a float build
  if arm-none-eabi-nm "$elf" | grep -E ' (malloc|free|calloc|realloc|_sbrk|printf|puts|fputs|fwrite|_write)$'; then
    fail "$name: the image links heap or stdio functions (above)"
  fi
  if [ "$prec" = float ]; then
    if arm-none-eabi-nm -u $objs "$elf" | grep -E '__aeabi_[dfl]*(d|2d)|__aeabi_d|\b(sqrt|exp|log|pow|tanh|fabs)$'; then
      fail "$name: double-precision routines in the float build (above)"
    fi
    if arm-none-eabi-nm "$elf" | grep -E ' T (__aeabi_d[a-z0-9]*|sqrt|exp|log|pow|tanh)$'; then
      fail "$name: double-precision routines linked into the float image (above)"
    fi
  fi
  rm -f "$out"
  timeout 600 qemu-system-arm -M "$board" -nographic -monitor none -serial none \
      -chardev file,id=sh0,path="$out" -semihosting-config enable=on,target=native,chardev=sh0 \
      -icount shift=0,align=off,sleep=off -kernel "$elf" || { cat "$out" 2>/dev/null | tail -5; fail "$name: the image failed under QEMU"; }
  # the calibration: a loop of 2000001 instructions must read 2000001/40 ticks (+- the tick reads)
  local cal
  cal=$(sed -n 's/^calibration: \([0-9]*\) instructions in \([0-9]*\) ticks$/\1 \2/p' "$out")
  [ -n "$cal" ] || fail "$name: no calibration line"
  set -- $cal
  [ $(( $2 * 40 - $1 )) -le 800 ] && [ $(( $1 - $2 * 40 )) -le 800 ] ||
    fail "$name: calibration: $1 instructions read as $2 ticks, not 40 instructions per tick"
  say "$name: $(grep '^summary' "$out")"
  compare_replay "$name" "$prec" "$tol" "$out"
  # footprint: the solver's three objects, the structs in the image, the stack
  local text rodata data bss solver model stack_bound stack_used stack_size
  read -r text rodata data bss < <(arm-none-eabi-size -A $objs | awk '
      $1 ~ /^\.text/ {t += $2} $1 ~ /^\.rodata/ {r += $2} $1 ~ /^\.data/ {d += $2} $1 ~ /^\.bss/ || $1 == "COMMON" {b += $2}
      END {print t + 0, r + 0, d + 0, b + 0}')
  solver=$(( 16#$(arm-none-eabi-nm -S "$elf" | awk '$4 == "solver" {print $2}') ))
  model=$(( 16#$(arm-none-eabi-nm -S "$elf" | awk '$4 == "observer" {print $2}') ))
  # the caller's clock of the time-bounded mode is the one indirect call: in nmpc_sqp.c's sqp(), or in now_us() where not inlined
  stack_bound=$(python3 "$C/stack_depth.py" --callback-in sqp,now_us hcci_solver_solve,hcci_model_observe,main $(find "$b" -name '*.ci') |
                tee "$W/$name.stack.txt" | sed -n 's/^stack_depth: main: \([0-9]*\) bytes.*/\1/p')
  [ -n "$stack_bound" ] || { cat "$W/$name.stack.txt"; fail "$name: no stack bound"; }
  read -r stack_used stack_size < <(sed -n 's/^stack used \([0-9]*\) bytes of \([0-9]*\)$/\1 \2/p' "$out")
  [ "$stack_used" -le "$stack_bound" ] || say "$name: note: measured stack $stack_used B above the static bound $stack_bound B (library frames)"
  local img_flash img_ram
  read -r img_flash img_ram < <(arm-none-eabi-size -A "$elf" | awk '
      $1 == ".text" || $1 == ".rodata" || $1 == ".ARM.exidx" || $1 == ".data" {f += $2}
      $1 == ".data" || $1 == ".bss" {r += $2} END {print f + 0, r + 0}')
  say "$name image (solver, replay, recorded data, newlib's libm): flash $img_flash B, RAM $img_ram B + stack $stack_size B"
  say "$name footprint: solver text $text B, rodata $rodata B, data $data B, bss $bss B; hcci_solver struct $solver B," \
      "hcci_model $model B; stack: static bound $stack_bound B (hcci_solver_solve: $(sed -n 's/^stack_depth: hcci_solver_solve: \([0-9]*\).*/\1/p' "$W/$name.stack.txt") B), measured $stack_used B;" \
      "RAM for the solver $(( data + bss + solver + model + stack_bound )) B of the board's 4194304 B (SSRAM2/3)"
  echo "$name $board $prec $text $rodata $data $bss $solver $model $stack_bound $stack_used $img_flash $(grep '^summary' "$out" | sed 's/.*instructions //')" >> "$W/footprint.txt"
}
rm -f "$W/footprint.txt"
run_image m4f-float cortex-m4 mps2-an386 float $FLOAT_TOL
run_image m7-float cortex-m7 mps2-an500 float $FLOAT_TOL
run_image m4f-double-softfp cortex-m4 mps2-an386 double $DOUBLE_TOL
run_image m7-double cortex-m7 mps2-an500 double $DOUBLE_TOL
say "footprint table (name board precision text rodata data bss solver_struct model_struct stack_bound stack_measured image_flash instructions-per-cycle): $W/footprint.txt"
cat "$W/footprint.txt"
say "all Cortex-M checks passed"
