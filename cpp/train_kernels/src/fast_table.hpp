// The vectorised float32 kernels of one instruction set, as a table of function pointers: the same
// source (fast_kernels.hpp) is compiled once per instruction set (fast_avx512.cpp, fast_avx2.cpp,
// fast_portable.cpp) and dispatch.cpp picks a table at run time.
#pragma once

#include <cstdint>

#include "gaitcast/train_kernels.hpp"

namespace gaitcast::train_kernels {

// The Table I shapes these cover (dispatch.cpp checks them before calling):
//   conv1: P 5, K 6, F_in 1, F_out 16       conv2: P 5, K 5, F_in 16, F_out 16
//   up wide: S 5, M 9, 16 -> 16             up narrow: S 5, M 10, 16 -> 1        batch norm: 16 channels
struct FastKernels {
  using ConvFwd = void (*)(const float* x, const float* w, const float* bias, float* out, std::uint8_t* arg,
                           const ConvPoolShape& s, bool has_slope, float slope);
  using ConvBwd = void (*)(const float* x, const float* w, const float* out, const std::uint8_t* arg,
                           const float* g, float* dx, float* dw, float* db, const ConvPoolShape& s, bool has_slope,
                           float slope);
  using UpFwd = void (*)(const float* z, const float* box, const float* bias, float* out, const UpConvShape& s,
                         bool has_slope, float slope, float* scratch);
  using UpBwd = void (*)(const float* z, const float* box, const float* out, const float* g, float* dz, float* dbox,
                         float* db, const UpConvShape& s, bool has_slope, float slope, float* scratch);
  ConvFwd conv1_forward, conv2_forward;
  ConvBwd conv1_backward, conv2_backward;
  void (*bn_forward)(const float* x, const float* gamma, const float* beta, float* y, double* mean, double* invstd,
                     long rows, double eps);
  void (*bn_backward)(const float* x, const float* g, const float* gamma, const double* mean, const double* invstd,
                      float* dx, float* dgamma, float* dbeta, long rows);
  // scratch: at least up_scratch_floats(s) floats, owned by the caller (no allocation in here:
  // standard-library templates instantiated under different target flags could be merged by the linker)
  UpFwd up_wide_forward, up_narrow_forward;
  UpBwd up_wide_backward, up_narrow_backward;
};

inline long up_scratch_floats(const UpConvShape& s) { return s.l * 16 + 16; }

// Call only where path_supported(): each table's code runs that instruction set's instructions.
namespace portable { const FastKernels& kernels(); }
#if defined(__x86_64__)
namespace avx2 { const FastKernels& kernels(); }
namespace avx512 { const FastKernels& kernels(); }
#endif

}  // namespace gaitcast::train_kernels
