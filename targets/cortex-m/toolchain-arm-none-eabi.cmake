# CMake toolchain file: bare-metal Arm Cortex-M with Debian's gcc-arm-none-eabi and libnewlib-arm-none-eabi
# (docs/targets.md).
#
#   cmake -S targets/cortex-m -B build-m4 -DCMAKE_TOOLCHAIN_FILE=targets/cortex-m/toolchain-arm-none-eabi.cmake \
#         -DNMPCGEN_ARM_CPU=cortex-m4 -DNMPCGEN_GENERATED_DIR=<float output of `nmpcgen generate`> \
#         -DREPLAY_DATA=<file written by loop_record>
#
# NMPCGEN_ARM_CPU selects the core and its FPU, always with the hard-float ABI:
#   cortex-m4   ARMv7E-M, FPv4-SP-D16 (single precision only; double is software, libgcc's __aeabi_d*)
#   cortex-m7   ARMv7E-M, FPv5-D16 (single and double precision, as QEMU's mps2-an500 models it)
#   cortex-m33  ARMv8-M Mainline, FPv5-SP-D16 (single precision; not run here, QEMU's mps2-an505 image
#               would need a secure-state startup)
# Any other value stops the configuration. The generated sources need nothing but <math.h> and
# <string.h>, which newlib provides; the harness links no syscalls (no heap, no stdio).
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)
set(CMAKE_C_COMPILER arm-none-eabi-gcc)
set(CMAKE_ASM_COMPILER arm-none-eabi-gcc)
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)  # the compiler check links no startup code
set(CMAKE_TRY_COMPILE_PLATFORM_VARIABLES NMPCGEN_ARM_CPU)

set(NMPCGEN_ARM_CPU cortex-m4 CACHE STRING "Cortex-M core: cortex-m4, cortex-m7 or cortex-m33")
if(NMPCGEN_ARM_CPU STREQUAL "cortex-m4")
  set(nmpcgen_arm_fpu fpv4-sp-d16)
elseif(NMPCGEN_ARM_CPU STREQUAL "cortex-m7")
  set(nmpcgen_arm_fpu fpv5-d16)
elseif(NMPCGEN_ARM_CPU STREQUAL "cortex-m33")
  set(nmpcgen_arm_fpu fpv5-sp-d16)
else()
  message(FATAL_ERROR "toolchain-arm-none-eabi.cmake: NMPCGEN_ARM_CPU is \"${NMPCGEN_ARM_CPU}\"; "
                      "use cortex-m4, cortex-m7 or cortex-m33")
endif()
set(CMAKE_C_FLAGS_INIT "-mcpu=${NMPCGEN_ARM_CPU} -mthumb -mfpu=${nmpcgen_arm_fpu} -mfloat-abi=hard")
set(CMAKE_ASM_FLAGS_INIT "${CMAKE_C_FLAGS_INIT}")
set(CMAKE_EXE_LINKER_FLAGS_INIT "-nostartfiles")

set(CMAKE_FIND_ROOT_PATH /usr/lib/arm-none-eabi)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
