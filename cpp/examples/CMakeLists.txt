# C++-only programs: the proof that a board without Python runs a bundle.
add_executable(gaitcast_replay replay.cpp)
target_link_libraries(gaitcast_replay PRIVATE gaitcast_core gaitcast_warnings)

if(GAITCAST_BUILD_TESTS)
  # Runs the program on the fixture recording and compares with the offline Python pipeline's output.
  gaitcast_cpp_test(test_replay_example ${CMAKE_CURRENT_SOURCE_DIR}/../tests/test_replay_example.cpp)
  add_dependencies(test_replay_example gaitcast_replay)
  # In a cross build the program runs under the emulator, and its dependencies are read with readelf.
  target_compile_definitions(test_replay_example PRIVATE
                             GAITCAST_REPLAY_EXE="$<TARGET_FILE:gaitcast_replay>"
                             GAITCAST_RUN_PREFIX="${GAITCAST_RUN_PREFIX}"
                             GAITCAST_LIST_DEPS="${GAITCAST_LIST_DEPS}")
endif()
