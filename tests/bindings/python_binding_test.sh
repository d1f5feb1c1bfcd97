#!/bin/sh
# The Python binding test (CTest python_binding_closed_loop): generates specs/hcci.json with --python,
# builds the module through the generated CMakeLists.txt (Release, as the C closed loop it is compared
# with; its C++ source under -Wall -Wextra -Wpedantic -Werror, and clang++ checks it too) and runs
# tests/bindings/test_python_binding.py.
#   python_binding_test.sh NMPCGEN SOURCE_DIR WORK_DIR PLANT_MODULE_DIR HCCI_CLOSED_LOOP C_COMPILER CXX_COMPILER
# Without pybind11 (then the plant module is not built: PLANT_MODULE_DIR is "") it exits 77 (CTest:
# skipped), unless CI is set: then the missing tool is a failure.
set -eu
nmpcgen=$1 src=$2 work=$3 plant=$4 closed_loop=$5 cc=$6 cxx=$7
python=/usr/bin/python3
if [ -z "$plant" ] || ! [ -x "$python" ]; then
    echo "python_binding_test: pybind11 (pybind11-dev, python3-pybind11) or $python not installed at configure time"
    case ${CI:-} in "" | false | 0) exit 77 ;; *) echo "python_binding_test: CI is set, so this is a failure"; exit 1 ;; esac
fi
rm -rf "$work"
mkdir -p "$work"
"$nmpcgen" generate "$src/specs/hcci.json" -o "$work/gen" --python -q
# the module's source under the strict warnings: clang++ here (syntax only), the build's C++ compiler below
if command -v clang++ >/dev/null 2>&1; then
    clang++ -std=c++11 -Wall -Wextra -Wpedantic -Werror -fsyntax-only \
        -I"$($python -c 'import sysconfig; print(sysconfig.get_paths()["include"])')" "$work/gen/hcci_python.cpp"
fi
# CMAKE_CXX_FLAGS reach only the module's C++ source; the solver's C keeps the Release flags of the C loop
cmake -S "$work/gen" -B "$work/build" -DCMAKE_BUILD_TYPE=Release -DPython3_EXECUTABLE=$python \
    -DCMAKE_C_COMPILER="$cc" -DCMAKE_CXX_COMPILER="$cxx" "-DCMAKE_CXX_FLAGS=-Wall -Wextra -Wpedantic -Werror" \
    >"$work/cmake.log" 2>&1 || { cat "$work/cmake.log"; exit 1; }
cmake --build "$work/build" --target hcci_python >>"$work/cmake.log" 2>&1 || { cat "$work/cmake.log"; exit 1; }
exec "$python" "$src/tests/bindings/test_python_binding.py" "$work/build" "$plant" "$closed_loop" "$work/run"
