#ifndef GC_TEST_VECTORS_H
#define GC_TEST_VECTORS_H
/* Runs every shared vector against the firmware core; returns the number of failures. */
int gc_run_vector_tests(void);
#endif
