// The vectorised kernels compiled for avx512 (flags in CMakeLists.txt); see fast_kernels.hpp.
#define GC_TK_ISA avx512
#include "fast_kernels.hpp"
