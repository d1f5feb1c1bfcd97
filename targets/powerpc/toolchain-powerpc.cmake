# CMake toolchain file: big-endian 32-bit PowerPC Linux with Debian's crossbuild-essential-powerpc
# (powerpc-linux-gnu-gcc/g++, the powerpc libc in /usr/powerpc-linux-gnu), run under qemu-ppc
# (docs/targets.md). The stand-in for the big-endian ECUs and rapid-prototyping units (PowerPC e200 in
# MPC5xxx parts, dSPACE units): the same byte order and the same hard-float IEEE arithmetic.
#
#   cmake -S runtime -B build-ppc -DCMAKE_TOOLCHAIN_FILE=targets/powerpc/toolchain-powerpc.cmake \
#         -DNMPCGEN_GENERATED_DIR=<output of `nmpcgen generate`> -DNMPCGEN_BUILD_TESTS=OFF
#
# With qemu-user installed, programs run through CMAKE_CROSSCOMPILING_EMULATOR.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR powerpc)

set(NMPCGEN_CROSS_TRIPLE powerpc-linux-gnu CACHE STRING "Cross toolchain prefix")
set(CMAKE_C_COMPILER ${NMPCGEN_CROSS_TRIPLE}-gcc)
set(CMAKE_CXX_COMPILER ${NMPCGEN_CROSS_TRIPLE}-g++)

set(CMAKE_FIND_ROOT_PATH /usr/${NMPCGEN_CROSS_TRIPLE})
set(CMAKE_LIBRARY_ARCHITECTURE ${NMPCGEN_CROSS_TRIPLE})
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)   # host tools (nmpcgen, qemu) run on the build machine
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)    # libraries only from the target's root (no host Nettle)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)

find_program(NMPCGEN_QEMU_PPC qemu-ppc)
if(NMPCGEN_QEMU_PPC)
  set(CMAKE_CROSSCOMPILING_EMULATOR ${NMPCGEN_QEMU_PPC} -L /usr/${NMPCGEN_CROSS_TRIPLE})
endif()
