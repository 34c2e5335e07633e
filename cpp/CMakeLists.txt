add_library(gaitcast_core STATIC
  src/sos_cascade.cpp
  src/emg_preprocessor.cpp
  src/ort_session.cpp
  src/mask_slice.cpp
  src/safety.cpp
  src/sample_quality.cpp
  src/latency_histogram.cpp
  src/sha256.cpp
  src/bundle.cpp
  src/runtime.cpp
  src/fixed_period_loop.cpp
)
target_include_directories(gaitcast_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_options(gaitcast_core PRIVATE $<$<CONFIG:Release,RelWithDebInfo>:-O3>)
find_package(Threads REQUIRED)
target_link_libraries(gaitcast_core PUBLIC Eigen3::Eigen gaitcast_ort_headers ${CMAKE_DL_LIBS} Threads::Threads
                      PRIVATE gaitcast_warnings nlohmann_json::nlohmann_json)

if(GAITCAST_BUILD_TESTS)
  add_subdirectory(tests)
endif()

if(GAITCAST_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()

if(GAITCAST_PYTHON)
  pybind11_add_module(_core MODULE bindings/module.cpp bindings/dsp.cpp bindings/ort.cpp
                    bindings/runtime.cpp bindings/safety_quality.cpp bindings/train_kernels.cpp)
  target_link_libraries(_core PRIVATE gaitcast_core gaitcast_warnings)
  install(TARGETS _core DESTINATION gaitcast)
endif()
