cmake_minimum_required(VERSION 3.18)
project(gaitcast VERSION 0.1.0 LANGUAGES C CXX)

# The C++ core builds on its own (cmake + ctest, no Python needed); pip adds the bindings.
option(GAITCAST_BUILD_TESTS "Build the GoogleTest suites and register them with ctest" ON)
option(GAITCAST_PYTHON "Build the pybind11 modules (set by pip / scikit-build-core)" OFF)
option(GAITCAST_WERROR "Treat compiler warnings as errors (CI)" OFF)
option(GAITCAST_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(GAITCAST_BUILD_EXAMPLES "Build the C++-only example programs" ON)
option(GAITCAST_BUILD_RT "Build gaitcast-rt, the board program without Python (docs/rt.md)" ON)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

add_library(gaitcast_warnings INTERFACE)
target_compile_options(gaitcast_warnings INTERFACE -Wall -Wextra $<$<BOOL:${GAITCAST_WERROR}>:-Werror>)
if(GAITCAST_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(GaitcastDependencies)

if(GAITCAST_BUILD_TESTS)
  enable_testing()
  gaitcast_find_gtest()
endif()

if(GAITCAST_PYTHON)
  # Found here, once, so that every subdirectory sees the imported Python3::Module target.
  # Development.Module must come with the interpreter: GaitcastDependencies may have found the
  # interpreter alone, and pybind11 would then lack python3_add_library.
  find_package(Python3 COMPONENTS Interpreter Development.Module REQUIRED)
  find_package(pybind11 CONFIG REQUIRED)
endif()

add_subdirectory(cpp)
add_subdirectory(firmware)
if(GAITCAST_BUILD_RT)
  add_subdirectory(cpp/rt)
endif()
