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
                             GAITCAST_LIST_DEPS="${GAITCAST_LIST_DEPS}"
                             # Real-time replay pace: 20x natively; under emulation the first hops
                             # take ~200 ms (translation, ORT's first Run), more than the 2 s queue
                             # holds at 20x, so there it replays at the recording's own pace.
                             GAITCAST_REPLAY_SPEED="$<IF:$<BOOL:${CMAKE_CROSSCOMPILING}>,1,20>")
endif()
