# gaitcast_train_kernels: the fast layers' training kernels (include/gaitcast/train_kernels.hpp),
# separate from the runtime core. Only gaitcast.training uses them, through the pybind11 module
# gaitcast.training._kernels built below.
#
# The vectorised kernels (src/fast_kernels.hpp) are compiled once per instruction set; dispatch.cpp
# picks one at run time. Only the ISA files get ISA flags, so the rest runs on any CPU of the target.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  set(_tk_x86 ON)
else()
  set(_tk_x86 OFF)
endif()

set(_tk_sources src/dispatch.cpp src/fast_portable.cpp)
if(_tk_x86)
  list(APPEND _tk_sources src/fast_avx2.cpp src/fast_avx512.cpp)
  set_source_files_properties(src/fast_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
  set_source_files_properties(src/fast_avx512.cpp PROPERTIES
                              COMPILE_OPTIONS "-mavx512f;-mavx512vl;-mavx512bw;-mavx512dq;-mavx2;-mfma")
endif()
add_library(gaitcast_train_kernels STATIC ${_tk_sources})
target_include_directories(gaitcast_train_kernels PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# -ffp-contract=fast: a * b + c becomes one FMA where the target has it (AVX2, AVX-512, NEON).
# -Wno-psabi: 64-byte vectors pass between always-inlined helpers only, never across an ABI boundary.
target_compile_options(gaitcast_train_kernels PRIVATE $<$<CONFIG:Release,RelWithDebInfo>:-O3> -ffp-contract=fast
                       -Wno-psabi)
target_link_libraries(gaitcast_train_kernels PRIVATE gaitcast_warnings)

if(GAITCAST_BUILD_TESTS)
  add_executable(test_train_kernels tests/test_train_kernels.cpp)
  target_link_libraries(test_train_kernels PRIVATE gaitcast_train_kernels gaitcast_warnings GTest::gtest
                        GTest::gtest_main)
  gtest_discover_tests(test_train_kernels EXTRA_ARGS --gtest_color=no DISCOVERY_TIMEOUT 30)
endif()

if(GAITCAST_PYTHON)
  pybind11_add_module(_kernels MODULE bindings/module.cpp)
  target_link_libraries(_kernels PRIVATE gaitcast_train_kernels gaitcast_warnings)
  install(TARGETS _kernels DESTINATION gaitcast/training)
endif()

if(GAITCAST_BUILD_EXAMPLES)
  add_executable(bench_train_kernels bench/bench_train_kernels.cpp)
  target_link_libraries(bench_train_kernels PRIVATE gaitcast_train_kernels gaitcast_warnings)
endif()
