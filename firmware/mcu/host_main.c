/* The vector tests as a host program: the same C file the MCU runs, against the host build. */
#include "test_vectors.h"

int main(void) { return gc_run_vector_tests() == 0 ? 0 : 1; }
