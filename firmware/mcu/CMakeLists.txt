# The firmware core (firmware/core, unchanged C99) for a Cortex-M4F, its flash/RAM budget, and its
# vector tests on QEMU's mps2-an386 board. A project of its own: the top-level one is C++ for Linux.
#   cmake -S firmware/mcu -B build/cortex-m4f -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/toolchains/cortex-m4f.cmake
#   cmake --build build/cortex-m4f && ctest --test-dir build/cortex-m4f --output-on-failure
cmake_minimum_required(VERSION 3.18)
project(gaitcast_firmware_mcu LANGUAGES C)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE MinSizeRel CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
get_filename_component(GAITCAST_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
set(CORE "${GAITCAST_ROOT}/firmware/core")

# Budget for the core alone (docs/protocol.md, "Firmware core on a microcontroller"): the build
# fails past it. Static RAM is the core's own data + bss: all run-time state is in structs the
# board owns (gc_fw_t, gc_mit_motor_t), budgeted separately by their sizeof.
set(GAITCAST_MCU_FLASH_BUDGET 8192 CACHE STRING "Core flash budget, bytes (text + data)")
set(GAITCAST_MCU_STATIC_RAM_BUDGET 0 CACHE STRING "Core static RAM budget, bytes (data + bss)")
set(GAITCAST_MCU_STATE_BUDGET 1024 CACHE STRING "Budget for sizeof(gc_fw_t), the board-owned state")

# What the actuator's MCU runs. gc_knee.c is the simulator's emulated joint, not firmware: it is
# compiled here with the same flags (so it stays MCU-clean) but is neither budgeted nor linked.
add_library(gc_core_mcu STATIC ${CORE}/gc_crc16.c ${CORE}/gc_frame.c ${CORE}/gc_firmware.c ${CORE}/gc_mit.c)
add_library(gc_knee_mcu OBJECT ${CORE}/gc_knee.c)
target_include_directories(gc_knee_mcu PRIVATE ${CORE})
target_compile_options(gc_knee_mcu PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wdouble-promotion -Werror -Wno-error=double-promotion)
target_include_directories(gc_core_mcu PUBLIC ${CORE})
# The host build's warnings, as errors: the files must compile clean for the MCU as they are.
# -Wdouble-promotion only warns: a float promoted to double is correct, but costs software double
# arithmetic on an M4F (single-precision FPU), which is worth seeing in the build log.
target_compile_options(gc_core_mcu PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wconversion
                       -Wdouble-promotion -Werror -Wno-error=double-promotion)

# State budget: a compile-time check (C99 has no static_assert: a negative array size fails).
file(WRITE "${CMAKE_CURRENT_BINARY_DIR}/state_budget.c"
  "#include \"gc_firmware.h\"\n"
  "typedef char gc_fw_t_exceeds_GAITCAST_MCU_STATE_BUDGET[(sizeof(gc_fw_t) <= ${GAITCAST_MCU_STATE_BUDGET}u) ? 1 : -1];\n"
  "const unsigned gc_state_bytes = (unsigned)sizeof(gc_fw_t);\n")
add_library(gc_state_budget OBJECT "${CMAKE_CURRENT_BINARY_DIR}/state_budget.c")
target_include_directories(gc_state_budget PRIVATE ${CORE})

add_custom_target(firmware_size ALL
  COMMAND ${CMAKE_COMMAND} -DSIZE=${CMAKE_SIZE} -DLIB=$<TARGET_FILE:gc_core_mcu>
          -DFLASH_BUDGET=${GAITCAST_MCU_FLASH_BUDGET} -DRAM_BUDGET=${GAITCAST_MCU_STATIC_RAM_BUDGET}
          -DREPORT=${CMAKE_CURRENT_BINARY_DIR}/size.txt -P ${CMAKE_CURRENT_SOURCE_DIR}/check_size.cmake
  DEPENDS gc_core_mcu gc_state_budget gc_knee_mcu VERBATIM)

# The shared vectors as a C header, regenerated whenever the JSON files or the converter change.
find_package(Python3 COMPONENTS Interpreter REQUIRED)
set(VEC_JSON "${GAITCAST_ROOT}/tests/vectors/uart.json" "${GAITCAST_ROOT}/tests/vectors/mit.json")
set(VEC_H "${CMAKE_CURRENT_BINARY_DIR}/generated/gc_vectors.h")
add_custom_command(OUTPUT ${VEC_H}
  COMMAND ${Python3_EXECUTABLE} ${GAITCAST_ROOT}/scripts/vectors_to_c.py ${GAITCAST_ROOT}/tests/vectors ${VEC_H}
  DEPENDS ${VEC_JSON} ${GAITCAST_ROOT}/scripts/vectors_to_c.py VERBATIM)

add_executable(test_vectors_mcu.elf mcu_main.c test_vectors.c startup_cm4.c ${VEC_H})
target_include_directories(test_vectors_mcu.elf PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(test_vectors_mcu.elf PRIVATE -Wall -Wextra -Werror)
target_link_libraries(test_vectors_mcu.elf PRIVATE gc_core_mcu m)
target_link_options(test_vectors_mcu.elf PRIVATE -nostartfiles --specs=rdimon.specs
                    -T${CMAKE_CURRENT_SOURCE_DIR}/cortex-m4f.ld -Wl,-Map=test_vectors_mcu.map)
set_target_properties(test_vectors_mcu.elf PROPERTIES LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cortex-m4f.ld)

enable_testing()
find_program(QEMU_SYSTEM_ARM qemu-system-arm)
if(NOT QEMU_SYSTEM_ARM)
  message(FATAL_ERROR "gaitcast: qemu-system-arm not found (runs the vector tests on an emulated "
                      "Cortex-M4F board).\n  Install it with:  sudo apt-get install qemu-system-arm")
endif()
# -icount: a deterministic instruction clock; the tests read no clock, but nothing depends on the host.
add_test(NAME firmware_vectors_mps2_an386
  COMMAND ${QEMU_SYSTEM_ARM} -machine mps2-an386 -cpu cortex-m4 -nographic -monitor none -serial none
          -semihosting-config enable=on,target=native -icount shift=0
          -kernel $<TARGET_FILE:test_vectors_mcu.elf>)
set_tests_properties(firmware_vectors_mps2_an386 PROPERTIES TIMEOUT 120
  PASS_REGULAR_EXPRESSION "[0-9]+ passed, 0 failed" FAIL_REGULAR_EXPRESSION "FAIL")
