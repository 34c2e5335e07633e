add_library(gaitcast_core STATIC
  src/sos_cascade.cpp
  src/emg_preprocessor.cpp
  src/ort_session.cpp
)
target_include_directories(gaitcast_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_options(gaitcast_core PRIVATE $<$<CONFIG:Release,RelWithDebInfo>:-O3>)
target_link_libraries(gaitcast_core PUBLIC Eigen3::Eigen gaitcast_ort_headers ${CMAKE_DL_LIBS}
                      PRIVATE gaitcast_warnings)

if(GAITCAST_BUILD_TESTS)
  add_subdirectory(tests)
endif()

if(GAITCAST_PYTHON)
  # Development.Module must be found together with the interpreter: GaitcastDependencies may have
  # found the interpreter alone, and pybind11 then lacks python3_add_library.
  find_package(Python3 COMPONENTS Interpreter Development.Module REQUIRED)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core MODULE bindings/module.cpp bindings/dsp.cpp bindings/ort.cpp)
  target_link_libraries(_core PRIVATE gaitcast_core gaitcast_warnings)
  install(TARGETS _core DESTINATION gaitcast)
endif()
