# Portable firmware core (C99, no heap, no OS calls): the same files build into the ctest suites,
# into the simulator's pybind11 module, and into a microcontroller project.
add_library(gaitcast_firmware STATIC
  core/gc_crc16.c
  core/gc_frame.c
  core/gc_firmware.c
  core/gc_mit.c
  core/gc_knee.c
  core/gc_host.c
)
set_target_properties(gaitcast_firmware PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_include_directories(gaitcast_firmware PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/core)
target_link_libraries(gaitcast_firmware PRIVATE gaitcast_warnings)
# Strict ISO C99, so the files drop into a microcontroller toolchain unchanged.
target_compile_options(gaitcast_firmware PRIVATE -Wpedantic -Wshadow -Wconversion)
# -lm only where the C library keeps libm apart (roundf, floor).
find_library(GAITCAST_LIBM m)
if(GAITCAST_LIBM)
  target_link_libraries(gaitcast_firmware PUBLIC ${GAITCAST_LIBM})
endif()

if(GAITCAST_BUILD_TESTS)
  find_package(nlohmann_json 3 QUIET)
  if(NOT nlohmann_json_FOUND)
    message(FATAL_ERROR
      "gaitcast: nlohmann/json not found (the firmware tests read tests/vectors/*.json).\n"
      "  Install it with:  sudo apt-get install nlohmann-json3-dev\n"
      "  or configure with -DGAITCAST_BUILD_TESTS=OFF to skip the C++ tests.")
  endif()
  add_executable(test_firmware
    tests/test_frame.cpp tests/test_firmware.cpp tests/test_mit.cpp tests/test_knee.cpp
    tests/test_host.cpp)
  target_link_libraries(test_firmware PRIVATE gaitcast_firmware gaitcast_warnings
                        nlohmann_json::nlohmann_json GTest::gtest GTest::gtest_main)
  target_compile_definitions(test_firmware PRIVATE
                             GC_VECTORS_DIR="${PROJECT_SOURCE_DIR}/tests/vectors")
  gtest_discover_tests(test_firmware PROPERTIES ENVIRONMENT "${GAITCAST_TEST_ENV}"
                       EXTRA_ARGS --gtest_color=no DISCOVERY_TIMEOUT 30)
endif()

if(GAITCAST_PYTHON)
  set(PYBIND11_FINDPYTHON ON)
  pybind11_add_module(_firmware MODULE bindings.cpp)
  target_link_libraries(_firmware PRIVATE gaitcast_firmware gaitcast_warnings)
  install(TARGETS _firmware DESTINATION gaitcast_sim)
endif()
