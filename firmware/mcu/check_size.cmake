# Sums arm-none-eabi-size over the core's objects and fails the build past the budget.
execute_process(COMMAND ${SIZE} -t ${LIB} OUTPUT_VARIABLE out RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "gaitcast: ${SIZE} failed on ${LIB}")
endif()
# The "(TOTALS)" line: text data bss dec hex filename
string(REGEX MATCH "\n[ \t]*([0-9]+)[ \t]+([0-9]+)[ \t]+([0-9]+)[ \t]+[0-9]+[ \t]+[0-9a-f]+[ \t]+\\(TOTALS\\)" m "${out}")
if(NOT m)
  message(FATAL_ERROR "gaitcast: cannot read the totals of:\n${out}")
endif()
set(text ${CMAKE_MATCH_1})
set(data ${CMAKE_MATCH_2})
set(bss ${CMAKE_MATCH_3})
math(EXPR flash "${text} + ${data}")
math(EXPR ram "${data} + ${bss}")
set(line "firmware core on Cortex-M4F (-Os): flash ${flash} B (text ${text}, data ${data}) of ${FLASH_BUDGET} B budget; static RAM ${ram} B (data ${data}, bss ${bss}) of ${RAM_BUDGET} B budget")
file(WRITE ${REPORT} "${out}\n${line}\n")
message(STATUS "${line}")
if(flash GREATER FLASH_BUDGET OR ram GREATER RAM_BUDGET)
  message(FATAL_ERROR "gaitcast: the firmware core exceeds its budget (${line}).\n"
          "  Shrink the change, or raise GAITCAST_MCU_*_BUDGET in firmware/mcu/CMakeLists.txt and "
          "docs/protocol.md together, with the reason.")
endif()
