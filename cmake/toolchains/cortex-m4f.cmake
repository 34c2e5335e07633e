# Bare-metal Cortex-M4F (hard-float FPv4-SP) with Debian's Arm GNU toolchain and newlib-nano:
#   sudo apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm
#   cmake -S firmware/mcu -B build/cortex-m4f -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/toolchains/cortex-m4f.cmake
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)
find_program(CMAKE_C_COMPILER arm-none-eabi-gcc)
if(NOT CMAKE_C_COMPILER)
  message(FATAL_ERROR "gaitcast: arm-none-eabi-gcc not found.\n"
                      "  Install it with:  sudo apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi")
endif()
find_program(CMAKE_SIZE arm-none-eabi-size REQUIRED)
# No host-style test link while configuring: a bare-metal program needs the project's start-up.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)

set(GAITCAST_MCU_FLAGS "-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16")
set(CMAKE_C_FLAGS_INIT "${GAITCAST_MCU_FLAGS} -ffunction-sections -fdata-sections")
set(CMAKE_EXE_LINKER_FLAGS_INIT "${GAITCAST_MCU_FLAGS} --specs=nano.specs -Wl,--gc-sections")

set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
