// The vectorised kernels compiled for portable (flags in CMakeLists.txt); see fast_kernels.hpp.
#define GC_TK_ISA portable
#include "fast_kernels.hpp"
