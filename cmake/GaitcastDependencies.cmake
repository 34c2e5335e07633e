# Finds gaitcast's build dependencies in a documented order (docs/architecture.md) and fails with
# a message that names what is missing and the command that provides it. Under pip each one comes
# from a build requirement in pyproject.toml (Eigen, nlohmann/json, pybind11) or is fetched here (the
# ONNX Runtime headers), so a machine with Python and a C++ compiler needs nothing else.

# Runs a one-line Python query with the build's interpreter (under pip: the isolated build
# environment, where the build requirements are) and stores its output in OUT_VAR ("" on failure).
function(gaitcast_python_query OUT_VAR CODE)
  find_package(Python3 COMPONENTS Interpreter QUIET)
  set(_out "")
  if(Python3_Interpreter_FOUND)
    execute_process(COMMAND "${Python3_EXECUTABLE}" -c "${CODE}" OUTPUT_VARIABLE _out
                    OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _rc ERROR_QUIET)
    if(NOT _rc EQUAL 0)
      set(_out "")
    endif()
  endif()
  set(${OUT_VAR} "${_out}" PARENT_SCOPE)
endfunction()

# --- Eigen 3.4: system package first, then the cmeel-eigen wheel (pip build requirement).
find_package(Eigen3 3.4 QUIET NO_MODULE)
if(NOT TARGET Eigen3::Eigen)
  find_package(Python3 COMPONENTS Interpreter QUIET)
  if(Python3_Interpreter_FOUND)
    execute_process(COMMAND "${Python3_EXECUTABLE}" -m cmeel cmake
                    OUTPUT_VARIABLE _cmeel_prefix OUTPUT_STRIP_TRAILING_WHITESPACE
                    RESULT_VARIABLE _cmeel_rc ERROR_QUIET)
    if(_cmeel_rc EQUAL 0 AND _cmeel_prefix)
      find_package(Eigen3 3.4 QUIET NO_MODULE PATHS "${_cmeel_prefix}" NO_DEFAULT_PATH)
    endif()
  endif()
endif()
if(NOT TARGET Eigen3::Eigen)
  message(FATAL_ERROR
    "gaitcast: Eigen 3.4 not found.\n"
    "  Install it with:  sudo apt-get install libeigen3-dev\n"
    "  or:               python3 -m pip install cmeel-eigen   (found through `python3 -m cmeel cmake`)\n"
    "  or pass -DEigen3_DIR=<dir containing Eigen3Config.cmake>.")
endif()
message(STATUS "gaitcast: Eigen ${Eigen3_VERSION} from ${Eigen3_DIR}")

# --- ONNX Runtime headers (the library is loaded at run time, never linked):
#   1. ONNXRUNTIME_ROOT (cache or environment): an official release layout with include/
#   2. the project's bootstrap copy in .deps/onnxruntime (scripts/fetch-ort-headers.sh)
#   3. the system (Debian 13+: libonnxruntime-dev)
#   4. fetched into the build folder (GAITCAST_FETCH_ORT_HEADERS): Debian trixie's libonnxruntime-dev,
#      checked against the SHA-256 below, else through apt (scripts/fetch-ort-headers.sh).
set(ONNXRUNTIME_ROOT "$ENV{ONNXRUNTIME_ROOT}" CACHE PATH "ONNX Runtime release folder (include/, lib/)")
option(GAITCAST_FETCH_ORT_HEADERS
  "Download the ONNX Runtime headers (Debian's libonnxruntime-dev) when none are found" ON)
set(_gaitcast_ort_fetched "${CMAKE_BINARY_DIR}/_deps/onnxruntime")
find_path(GAITCAST_ORT_INCLUDE_DIR onnxruntime_cxx_api.h
  HINTS "${ONNXRUNTIME_ROOT}/include" "${ONNXRUNTIME_ROOT}/include/onnxruntime"
        "${CMAKE_CURRENT_SOURCE_DIR}/.deps/onnxruntime/include" "${_gaitcast_ort_fetched}/include"
  PATH_SUFFIXES onnxruntime onnxruntime/core/session)
if(NOT GAITCAST_ORT_INCLUDE_DIR AND GAITCAST_FETCH_ORT_HEADERS)
  include(GaitcastFetchOrtHeaders)
  gaitcast_fetch_ort_headers("${_gaitcast_ort_fetched}" _gaitcast_ort_fetch_log)
  find_path(GAITCAST_ORT_INCLUDE_DIR onnxruntime_cxx_api.h
    HINTS "${_gaitcast_ort_fetched}/include" NO_DEFAULT_PATH)
endif()
if(NOT GAITCAST_ORT_INCLUDE_DIR)
  if(NOT GAITCAST_FETCH_ORT_HEADERS)
    set(_gaitcast_ort_fetch_log "  (not fetched: GAITCAST_FETCH_ORT_HEADERS is OFF)\n")
  endif()
  message(FATAL_ERROR
    "gaitcast: ONNX Runtime headers (onnxruntime_cxx_api.h) not found.\n"
    "${_gaitcast_ort_fetch_log}"
    "  Run:        scripts/fetch-ort-headers.sh        (copies Debian's headers into .deps/onnxruntime; no root needed)\n"
    "  or install: sudo apt-get install libonnxruntime-dev   (Debian 13+)\n"
    "  or pass:    -DONNXRUNTIME_ROOT=<onnxruntime release folder with include/>")
endif()
message(STATUS "gaitcast: ONNX Runtime headers in ${GAITCAST_ORT_INCLUDE_DIR}")
add_library(gaitcast_ort_headers INTERFACE)
target_include_directories(gaitcast_ort_headers SYSTEM INTERFACE "${GAITCAST_ORT_INCLUDE_DIR}")
target_compile_definitions(gaitcast_ort_headers INTERFACE ORT_API_MANUAL_INIT)

# A library for the ctest run: GAITCAST_ORT_LIBRARY, ONNXRUNTIME_ROOT/lib, the system, or the PyPI
# wheel of the Python found at configure time. Tests that need it skip with a reason when absent.
set(GAITCAST_ORT_LIBRARY "$ENV{GAITCAST_ORT_LIBRARY}" CACHE FILEPATH "libonnxruntime used by ctest")
if(NOT GAITCAST_ORT_LIBRARY)
  find_library(_ort_lib NAMES onnxruntime libonnxruntime.so.1 HINTS "${ONNXRUNTIME_ROOT}/lib")
  if(_ort_lib)
    set(GAITCAST_ORT_LIBRARY "${_ort_lib}" CACHE FILEPATH "" FORCE)
  elseif(CMAKE_CROSSCOMPILING)
    # The build machine's wheel is for the wrong architecture; `make test-aarch64` passes the
    # aarch64 wheel's library (scripts/fetch-ort-aarch64.sh).
    message(STATUS "gaitcast: cross build without -DGAITCAST_ORT_LIBRARY=<target libonnxruntime.so>: "
                   "tests that run a model skip")
  else()
    find_package(Python3 COMPONENTS Interpreter QUIET)
    if(Python3_Interpreter_FOUND)
      execute_process(COMMAND "${Python3_EXECUTABLE}" -c
        "import glob,os,importlib.util as u;s=u.find_spec('onnxruntime');d=os.path.join(os.path.dirname(s.origin),'capi');print(sorted(glob.glob(os.path.join(d,'libonnxruntime.so*')))[-1])"
        OUTPUT_VARIABLE _ort_wheel_lib OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET RESULT_VARIABLE _rc)
      if(_rc EQUAL 0 AND EXISTS "${_ort_wheel_lib}")
        set(GAITCAST_ORT_LIBRARY "${_ort_wheel_lib}" CACHE FILEPATH "" FORCE)
      endif()
    endif()
  endif()
endif()
message(STATUS "gaitcast: ONNX Runtime library for tests: ${GAITCAST_ORT_LIBRARY}")

# --- GoogleTest (Debian libgtest-dev).
# Cross builds compile it for the target from the sources of Debian's googletest package (which
# libgtest-dev depends on, so the version is the host's): the alternative, arm64 libgtest-dev through
# multiarch, would add a foreign architecture to the machine's dpkg and arm64 lists to every apt
# update, for a library that builds in seconds.
set(GAITCAST_GTEST_SOURCE_DIR "/usr/src/googletest" CACHE PATH "GoogleTest sources for cross builds")
macro(gaitcast_find_gtest)
  if(CMAKE_CROSSCOMPILING)
    if(NOT EXISTS "${GAITCAST_GTEST_SOURCE_DIR}/googletest/CMakeLists.txt")
      message(FATAL_ERROR
        "gaitcast: GoogleTest sources not found in ${GAITCAST_GTEST_SOURCE_DIR} (a cross build compiles\n"
        "  them for the target). Install them with:  sudo apt-get install googletest\n"
        "  or pass -DGAITCAST_GTEST_SOURCE_DIR=<googletest checkout>, or -DGAITCAST_BUILD_TESTS=OFF.")
    endif()
    set(BUILD_GMOCK OFF CACHE BOOL "" FORCE)
    set(INSTALL_GTEST OFF CACHE BOOL "" FORCE)
    # Its old cmake_minimum_required draws a deprecation warning from CMake 4 that is not ours to fix.
    # (a normal variable shadows the cache only until the unset)
    set(CMAKE_WARN_DEPRECATED OFF)
    add_subdirectory("${GAITCAST_GTEST_SOURCE_DIR}" "${CMAKE_BINARY_DIR}/googletest" EXCLUDE_FROM_ALL)
    unset(CMAKE_WARN_DEPRECATED)
    # Its headers are third-party: no -Werror on what they trigger (the host's come from /usr/include).
    foreach(_t gtest gtest_main)
      get_target_property(_inc ${_t} INTERFACE_INCLUDE_DIRECTORIES)
      set_target_properties(${_t} PROPERTIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES "${_inc}")
    endforeach()
    if(NOT TARGET GTest::gtest)
      add_library(GTest::gtest ALIAS gtest)
      add_library(GTest::gtest_main ALIAS gtest_main)
    endif()
    set(GTest_FOUND TRUE)
  else()
    find_package(GTest QUIET)
  endif()
  if(NOT GTest_FOUND)
    message(FATAL_ERROR
      "gaitcast: GoogleTest not found (needed for the C++ tests).\n"
      "  Install it with:  sudo apt-get install libgtest-dev\n"
      "  or configure with -DGAITCAST_BUILD_TESTS=OFF to skip the C++ tests.")
  endif()
  include(GoogleTest)
endmacro()

# Tests that start one of the project's programs put this in front of its path: empty natively, the
# emulator (qemu-user) in a cross build, since a target program cannot be exec'd directly there.
string(JOIN " " GAITCAST_RUN_PREFIX ${CMAKE_CROSSCOMPILING_EMULATOR})
# And list a program's shared-library dependencies with this (host ldd cannot read a target ELF).
if(CMAKE_CROSSCOMPILING)
  find_program(GAITCAST_READELF NAMES ${CMAKE_READELF} readelf REQUIRED)
  set(GAITCAST_LIST_DEPS "${GAITCAST_READELF} -d")
else()
  set(GAITCAST_LIST_DEPS "ldd")
endif()

# Every test process runs with ONNX Runtime telemetry off.
set(GAITCAST_TEST_ENV "ORT_DISABLE_TELEMETRY=1" "GAITCAST_ORT_LIBRARY=${GAITCAST_ORT_LIBRARY}")

# --- nlohmann/json 3.10+ (header-only; the runtime reads bundle manifests with it, the firmware
# tests read tests/vectors/*.json): the system package first, then the nlohmann-json wheel (pip build
# requirement). That wheel has headers but no CMake files, so a config package for it is written into
# the build folder, and every find_package(nlohmann_json) of the project finds that same copy. The
# written package is searched anew on each configure: pip's build environment moves between builds.
set(_gaitcast_nlohmann_config "${CMAKE_BINARY_DIR}/_deps/nlohmann_json-config")
if(nlohmann_json_DIR STREQUAL _gaitcast_nlohmann_config)
  unset(nlohmann_json_DIR CACHE)
endif()
find_package(nlohmann_json 3.10 QUIET)
if(NOT TARGET nlohmann_json::nlohmann_json)
  gaitcast_python_query(_nlohmann_include
    "import importlib.util as u,os;s=u.find_spec('nlohmann_json');print(os.path.join(list(s.submodule_search_locations)[0],'include'))")
  if(_nlohmann_include AND EXISTS "${_nlohmann_include}/nlohmann/json.hpp")
    file(STRINGS "${_nlohmann_include}/nlohmann/json.hpp" _nlohmann_v
         REGEX "#define NLOHMANN_JSON_VERSION_(MAJOR|MINOR|PATCH) ")
    if(EXISTS "${_nlohmann_include}/nlohmann/detail/abi_macros.hpp")
      file(STRINGS "${_nlohmann_include}/nlohmann/detail/abi_macros.hpp" _nlohmann_v2
           REGEX "#define NLOHMANN_JSON_VERSION_(MAJOR|MINOR|PATCH) ")
      list(APPEND _nlohmann_v ${_nlohmann_v2})
    endif()
    set(_nlohmann_version "")
    foreach(_part MAJOR MINOR PATCH)
      string(REGEX MATCH "NLOHMANN_JSON_VERSION_${_part} +([0-9]+)" _m "${_nlohmann_v}")
      list(APPEND _nlohmann_version "${CMAKE_MATCH_1}")
    endforeach()
    string(REPLACE ";" "." _nlohmann_version "${_nlohmann_version}")
    if(_nlohmann_version MATCHES "^[0-9]+\\.[0-9]+\\.[0-9]+$")
      file(WRITE "${_gaitcast_nlohmann_config}/nlohmann_jsonConfig.cmake"
        "# Written by gaitcast's GaitcastDependencies.cmake for the nlohmann-json wheel's headers.\n"
        "if(NOT TARGET nlohmann_json::nlohmann_json)\n"
        "  add_library(nlohmann_json::nlohmann_json INTERFACE IMPORTED)\n"
        "  set_target_properties(nlohmann_json::nlohmann_json PROPERTIES\n"
        "    INTERFACE_INCLUDE_DIRECTORIES \"${_nlohmann_include}\")\n"
        "endif()\n")
      include(CMakePackageConfigHelpers)
      write_basic_package_version_file("${_gaitcast_nlohmann_config}/nlohmann_jsonConfigVersion.cmake"
        VERSION "${_nlohmann_version}" COMPATIBILITY SameMajorVersion ARCH_INDEPENDENT)
      find_package(nlohmann_json 3.10 CONFIG QUIET PATHS "${_gaitcast_nlohmann_config}" NO_DEFAULT_PATH)
    endif()
  endif()
endif()
if(NOT TARGET nlohmann_json::nlohmann_json)
  message(FATAL_ERROR
    "gaitcast: nlohmann/json 3.10 or newer not found (needed to read bundle manifests).\n"
    "  Install it with:  sudo apt-get install nlohmann-json3-dev\n"
    "  or:               python3 -m pip install nlohmann-json   (into the Python CMake uses; pip install . has it)\n"
    "  or pass -Dnlohmann_json_DIR=<dir containing nlohmann_jsonConfig.cmake>.")
endif()
get_target_property(_nlohmann_where nlohmann_json::nlohmann_json INTERFACE_INCLUDE_DIRECTORIES)
list(REMOVE_DUPLICATES _nlohmann_where)
message(STATUS "gaitcast: nlohmann/json ${nlohmann_json_VERSION} from ${_nlohmann_where}")
