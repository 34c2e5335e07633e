# gaitcast-rt: the board program without Python (docs/rt.md). The pure parts are a library of their
# own so that ctest covers them; the wire formats come from the firmware core (gaitcast_firmware).
add_library(gaitcast_rt_parts STATIC
  args.cpp raw_stream.cpp slcan.cpp recording.cpp session_log.cpp device_log.cpp steal.cpp)
target_include_directories(gaitcast_rt_parts PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(gaitcast_rt_parts PUBLIC nlohmann_json::nlohmann_json PRIVATE gaitcast_warnings)

# LSL: liblsl is loaded at run time (lsl_library.cpp, dlopen), so no build depends on it. Its
# loopback-only configuration is the Python package's file, embedded here byte for byte.
set(GAITCAST_LSL_CFG_FILE ${PROJECT_SOURCE_DIR}/python/gaitcast/online/lsl_loopback.cfg)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${GAITCAST_LSL_CFG_FILE})
file(READ ${GAITCAST_LSL_CFG_FILE} GAITCAST_LSL_LOOPBACK_CFG)
configure_file(lsl_loopback_cfg.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/lsl_loopback_cfg.hpp @ONLY)

add_executable(gaitcast-rt
  main.cpp open.cpp preflight.cpp session.cpp session_summary.cpp serial_port.cpp uart_link.cpp can_bus.cpp can_link.cpp
  replay_source.cpp raw_source.cpp lsl_library.cpp lsl_source.cpp steal_sampler.cpp)
target_include_directories(gaitcast-rt PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(gaitcast-rt PRIVATE gaitcast_rt_parts gaitcast_core gaitcast_firmware gaitcast_warnings ${CMAKE_DL_LIBS})

if(GAITCAST_BUILD_TESTS)
  add_executable(test_rt tests/test_args.cpp tests/test_slcan.cpp tests/test_raw_stream.cpp tests/test_session_log.cpp
    tests/test_steal.cpp)
  target_link_libraries(test_rt PRIVATE gaitcast_rt_parts gaitcast_warnings GTest::gtest GTest::gtest_main)
  gtest_discover_tests(test_rt PROPERTIES ENVIRONMENT "${GAITCAST_TEST_ENV}" EXTRA_ARGS --gtest_color=no
                       DISCOVERY_TIMEOUT 30)
endif()
