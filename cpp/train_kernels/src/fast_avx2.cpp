// The vectorised kernels compiled for avx2 (flags in CMakeLists.txt); see fast_kernels.hpp.
#define GC_TK_ISA avx2
#include "fast_kernels.hpp"
