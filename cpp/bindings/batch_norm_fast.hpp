// AVX-512 fast path of batch_norm_kernels.hpp for float32 and 16 channels (one vector per row):
// the float rows are widened to double for the sums (two 8-lane halves), the per-row maps stay float.
#pragma once

#include <cmath>

#include "conv_pool_kernels.hpp"  // v16 helpers (conv_pool_fast.hpp)

namespace gaitcast::train {

typedef double v8d __attribute__((vector_size(64)));

#define GC_FAST __attribute__((target("avx512f,avx512vl,avx512bw,avx512dq,avx2,fma"), always_inline)) inline

GC_FAST v8d widen_lo(v16 v) { return __builtin_convertvector(__builtin_shufflevector(v, v, 0, 1, 2, 3, 4, 5, 6, 7), v8d); }
GC_FAST v8d widen_hi(v16 v) {
  return __builtin_convertvector(__builtin_shufflevector(v, v, 8, 9, 10, 11, 12, 13, 14, 15), v8d);
}
GC_FAST void put16(double* d, v8d lo, v8d hi) {
  for (int l = 0; l < 8; ++l) {
    d[l] = lo[l];
    d[8 + l] = hi[l];
  }
}

GC_FAST void batch_norm_forward_fast(const float* x, const float* gamma, const float* beta, float* y, double* mean,
                                     double* invstd, long rows, double eps) {
  const v16 x0 = vload(x);
  v8d s1l{}, s1h{}, s2l{}, s2h{};
  for (long r = 0; r < rows; ++r) {
    const v16 d = vload(x + r * 16) - x0;  // shifted by the first row against cancellation
    const v8d dl = widen_lo(d), dh = widen_hi(d);
    s1l += dl;
    s1h += dh;
    s2l += dl * dl;
    s2h += dh * dh;
  }
  double s1[16], s2[16];
  put16(s1, s1l, s1h);
  put16(s2, s2l, s2h);
  float sc[16], sh[16];
  for (int c = 0; c < 16; ++c) {
    const double m = s1[c] / double(rows), var = s2[c] / double(rows) - m * m;
    mean[c] = double(x[c]) + m;
    invstd[c] = 1.0 / std::sqrt((var > 0.0 ? var : 0.0) + eps);
    sc[c] = float(invstd[c] * double(gamma[c]));
    sh[c] = float(double(beta[c]) - mean[c] * invstd[c] * double(gamma[c]));
  }
  const v16 scale = vload(sc), shift = vload(sh);
  for (long r = 0; r < rows; ++r) vstore(y + r * 16, vload(x + r * 16) * scale + shift);
}

GC_FAST void batch_norm_backward_fast(const float* x, const float* g, const float* gamma, const double* mean,
                                      const double* invstd, float* dx, float* dgamma, float* dbeta, long rows) {
  float mf[16];
  for (int c = 0; c < 16; ++c) mf[c] = float(mean[c]);
  const v16 m = vload(mf);
  v8d sgl{}, sgh{}, sxl{}, sxh{};
  for (long r = 0; r < rows; ++r) {
    const v16 gv = vload(g + r * 16), xc = vload(x + r * 16) - m;
    const v8d gl = widen_lo(gv), gh = widen_hi(gv);
    sgl += gl;
    sgh += gh;
    sxl += gl * widen_lo(xc);
    sxh += gh * widen_hi(xc);
  }
  double sg[16], sgx[16];
  put16(sg, sgl, sgh);
  put16(sgx, sxl, sxh);
  float a[16], b[16], k[16];
  for (int c = 0; c < 16; ++c) {
    const double is = invstd[c], A = double(gamma[c]) * is, n = double(rows);
    dbeta[c] = float(sg[c]);
    dgamma[c] = float(sgx[c] * is);
    a[c] = float(A);
    b[c] = float(-A * is * is * sgx[c] / n);
    k[c] = float(-A * sg[c] / n);
  }
  if (!dx) return;
  const v16 av = vload(a), bv = vload(b), kv = vload(k);
  for (long r = 0; r < rows; ++r)
    vstore(dx + r * 16, vload(g + r * 16) * av + (vload(x + r * 16) - m) * bv + kv);
}

#undef GC_FAST

}  // namespace gaitcast::train
