# Cross-build for 64-bit ARM Linux (Raspberry Pi 4/5, Jetson) with Debian's cross toolchain:
#   sudo apt-get install crossbuild-essential-arm64 qemu-user
#   cmake -S . -B build/aarch64 -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/toolchains/aarch64-linux-gnu.cmake
# Test programs run under qemu-user through scripts/qemu-aarch64-run.sh (ctest and gtest discovery
# use it as CMAKE_CROSSCOMPILING_EMULATOR). GoogleTest is built from Debian's /usr/src/googletest
# for the target (cmake/GaitcastDependencies.cmake says why).
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(GAITCAST_TARGET_TRIPLE aarch64-linux-gnu)

find_program(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
find_program(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
if(NOT CMAKE_C_COMPILER OR NOT CMAKE_CXX_COMPILER)
  message(FATAL_ERROR "gaitcast: aarch64 cross compiler not found.\n"
                      "  Install it with:  sudo apt-get install crossbuild-essential-arm64")
endif()

# Debian's multiarch cross libraries live in /usr/aarch64-linux-gnu. Header-only packages (Eigen,
# nlohmann/json) are architecture-independent and found in the host's /usr/share as well.
set(CMAKE_FIND_ROOT_PATH /usr/aarch64-linux-gnu)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE BOTH)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE BOTH)

get_filename_component(_gaitcast_root "${CMAKE_CURRENT_LIST_DIR}/../.." ABSOLUTE)
set(CMAKE_CROSSCOMPILING_EMULATOR "${_gaitcast_root}/scripts/qemu-aarch64-run.sh" CACHE FILEPATH
    "Runs aarch64 programs on the build machine (ctest, gtest discovery)")
