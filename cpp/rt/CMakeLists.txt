# gaitcast-rt: the board program without Python (docs/rt.md). The pure parts are a library of their
# own so that ctest covers them; the wire formats come from the firmware core (gaitcast_firmware).
add_library(gaitcast_rt_parts STATIC
  args.cpp raw_stream.cpp slcan.cpp recording.cpp session_log.cpp device_log.cpp)
target_include_directories(gaitcast_rt_parts PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(gaitcast_rt_parts PUBLIC nlohmann_json::nlohmann_json PRIVATE gaitcast_warnings)

add_executable(gaitcast-rt
  main.cpp open.cpp preflight.cpp session.cpp session_summary.cpp serial_port.cpp uart_link.cpp can_bus.cpp can_link.cpp
  replay_source.cpp raw_source.cpp)
target_link_libraries(gaitcast-rt PRIVATE gaitcast_rt_parts gaitcast_core gaitcast_firmware gaitcast_warnings)

# LSL: the inlet (an lsl_source.cpp behind GAITCAST_HAVE_LSL, linked where liblsl is found) is not
# written yet; without it `--source lsl:` says how to feed the samples instead (docs/rt.md).

if(GAITCAST_BUILD_TESTS)
  add_executable(test_rt tests/test_args.cpp tests/test_slcan.cpp tests/test_raw_stream.cpp tests/test_session_log.cpp)
  target_link_libraries(test_rt PRIVATE gaitcast_rt_parts gaitcast_warnings GTest::gtest GTest::gtest_main)
  gtest_discover_tests(test_rt PROPERTIES ENVIRONMENT "${GAITCAST_TEST_ENV}" EXTRA_ARGS --gtest_color=no
                       DISCOVERY_TIMEOUT 30)
endif()
