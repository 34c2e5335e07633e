function(gaitcast_cpp_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE gaitcast_core gaitcast_warnings GTest::gtest GTest::gtest_main)
  gtest_discover_tests(${name} PROPERTIES ENVIRONMENT "${GAITCAST_TEST_ENV}"
                       EXTRA_ARGS --gtest_color=no
                       WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} DISCOVERY_TIMEOUT 30)
endfunction()

gaitcast_cpp_test(test_dsp test_sos_cascade.cpp test_emg_preprocessor.cpp)
gaitcast_cpp_test(test_ort test_ort_session.cpp)
gaitcast_cpp_test(test_dsp_alloc test_dsp_alloc.cpp)
# GCC pairs the counting operator new with free() and warns; the pairing is deliberate there.
target_compile_options(test_dsp_alloc PRIVATE -Wno-mismatched-new-delete)
gaitcast_cpp_test(test_runtime_parts test_runtime_parts.cpp)
gaitcast_cpp_test(test_runtime test_runtime.cpp)
gaitcast_cpp_test(test_runtime_alloc test_runtime_alloc.cpp)
gaitcast_cpp_test(test_loop test_loop.cpp)
target_compile_options(test_runtime_alloc PRIVATE -Wno-mismatched-new-delete)
