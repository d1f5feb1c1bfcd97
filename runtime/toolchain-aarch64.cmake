# CMake toolchain file: cross build for the Raspberry Pi 4 / 400 (Cortex-A72, aarch64 Linux) with Debian's
# crossbuild-essential-arm64 (aarch64-linux-gnu-gcc/g++ and the arm64 libc in /usr/aarch64-linux-gnu).
#
#   cmake -S runtime -B build-aarch64 -DCMAKE_TOOLCHAIN_FILE=runtime/toolchain-aarch64.cmake \
#         -DNMPCGEN_GENERATED_DIR=<output of `nmpcgen generate`> [-DGTest_DIR=<aarch64 GTest>/lib/cmake/GTest]
#
# The runtime is built standalone (runtime/CMakeLists.txt): the generator itself is a host tool and is not
# cross-built. With qemu-user installed, test programs run through CMAKE_CROSSCOMPILING_EMULATOR, so
# `ctest` in the cross build directory runs the aarch64 unit tests under qemu-aarch64.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)

set(NMPCGEN_CROSS_TRIPLE aarch64-linux-gnu CACHE STRING "Cross toolchain prefix")
set(CMAKE_C_COMPILER ${NMPCGEN_CROSS_TRIPLE}-gcc)
set(CMAKE_CXX_COMPILER ${NMPCGEN_CROSS_TRIPLE}-g++)

# Cortex-A72 (Pi 4, Pi 400, CM4): ARMv8-A with CRC, NEON; -mcpu sets both the ISA and the tuning.
set(CMAKE_C_FLAGS_INIT "-mcpu=cortex-a72")
set(CMAKE_CXX_FLAGS_INIT "-mcpu=cortex-a72")

set(CMAKE_FIND_ROOT_PATH /usr/${NMPCGEN_CROSS_TRIPLE})
set(CMAKE_LIBRARY_ARCHITECTURE ${NMPCGEN_CROSS_TRIPLE})
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)   # host tools (nmpcgen, qemu) run on the build machine
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)    # libraries only from the target's root
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE BOTH)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE BOTH)    # an aarch64 GTest given by GTest_DIR or CMAKE_PREFIX_PATH

find_program(NMPCGEN_QEMU_AARCH64 qemu-aarch64)
if(NMPCGEN_QEMU_AARCH64)
  set(CMAKE_CROSSCOMPILING_EMULATOR ${NMPCGEN_QEMU_AARCH64} -L /usr/${NMPCGEN_CROSS_TRIPLE})
endif()
