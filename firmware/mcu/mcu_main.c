/* The vector tests on the microcontroller: output and result go to the host over semihosting. */
#include <stdio.h>

#include "gc_firmware.h"
#include "test_vectors.h"

int main(void) {
  /* The RAM a board gives the core: all its state is in these caller-owned structs. */
  printf("firmware core state: gc_fw_t %u bytes\n", (unsigned)sizeof(gc_fw_t));
  return gc_run_vector_tests() == 0 ? 0 : 1;
}
