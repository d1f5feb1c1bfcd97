#!/bin/sh
# The Octave MEX test (CTest octave_mex_closed_loop): generates specs/hcci.json with --mex, compiles the MEX
# source with gcc and clang under -std=c99 -Wall -Wextra -Wpedantic -Werror, builds the MEX through the
# generated CMakeLists.txt (mkoctfile), builds tests/bench/loop_driver.c with mkoctfile's own
# compiler and flags, and runs tests/bindings/test_octave_mex.m against the driver's controls.
#   octave_mex_test.sh NMPCGEN SOURCE_DIR WORK_DIR CYCLES
# Without Octave it exits 77 (CTest: skipped), unless CI is set: then the missing tool is a failure.
set -eu
nmpcgen=$1 src=$2 work=$3 cycles=$4
for tool in octave-cli mkoctfile; do
    if ! command -v "$tool" >/dev/null 2>&1; then
        echo "octave_mex_test: $tool not installed (Debian: octave, liboctave-dev)"
        case ${CI:-} in "" | false | 0) exit 77 ;; *) echo "octave_mex_test: CI is set, so this is a failure"; exit 1 ;; esac
    fi
done
rm -rf "$work"
mkdir -p "$work"
"$nmpcgen" generate "$src/specs/hcci.json" -o "$work/gen" --mex -q
# the MEX source under the strict warnings of the generated C, with gcc and clang
for compiler in gcc clang; do
    if command -v "$compiler" >/dev/null 2>&1; then
        # shellcheck disable=SC2046
        "$compiler" -std=c99 -Wall -Wextra -Wpedantic -Werror $(mkoctfile -p INCFLAGS) -fsyntax-only "$work/gen/hcci_mex.c"
    fi
done
cmake -S "$work/gen" -B "$work/build" >"$work/cmake.log" 2>&1 || { cat "$work/cmake.log"; exit 1; }
cmake --build "$work/build" --target hcci_mex >>"$work/cmake.log" 2>&1 || { cat "$work/cmake.log"; exit 1; }
# the C driver with the flags mkoctfile compiles the MEX sources with (same compiler, same code generation)
# shellcheck disable=SC2046
$(mkoctfile -p CC) $(mkoctfile -p CPPFLAGS) $(mkoctfile -p CPICFLAG) $(mkoctfile -p XTRA_CFLAGS) $(mkoctfile -p CFLAGS) \
    -I"$work/gen" "$src/tests/bench/loop_driver.c" "$work/gen/hcci_model.c" "$work/gen/hcci_qp.c" \
    "$work/gen/hcci_solver.c" -lm -o "$work/loop_driver"
LOOP_DRIVER_CONTROLS="$work/c_sqp.txt" "$work/loop_driver" "$cycles" 0
LOOP_DRIVER_CONTROLS="$work/c_rti.txt" "$work/loop_driver" "$cycles" 1
cd "$src/tests/bindings"
exec octave-cli --no-gui --norc --quiet --no-history \
    --eval "test_octave_mex('$work/build', '$work/c_sqp.txt', '$work/c_rti.txt', $cycles)"
