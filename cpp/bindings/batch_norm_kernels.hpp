// Training-mode batch norm over the rows of a channels-last (R, C) buffer: statistics in one pass
// (double accumulators, shifted by the first row against cancellation), normalisation in a second;
// backward in two passes (the two sums, then the input gradient as one affine map per channel).
// Why C++: torch's native batch norm on (B*C*239, 16) took ~45 ms forward and ~70 ms backward of
// a ~0.9 s training step; these loops are memory-bound and ~2x faster.
#pragma once

#include <cmath>
#include <cstddef>

namespace gaitcast::train {

constexpr int kMaxChannels = 1024;

// y = (x - mean) * invstd * gamma + beta with the batch's mean and biased variance; writes mean
// and invstd (C doubles each) for backward and for the running statistics.
template <class T, int C_>
inline void batch_norm_forward(const T* x, const T* gamma, const T* beta, T* y, double* mean, double* invstd,
                               long rows, int c_rt, double eps) {
  const int C = C_ ? C_ : c_rt;
  constexpr int CM = C_ ? C_ : kMaxChannels;
  double s1[CM], s2[CM], x0[CM];
  for (int c = 0; c < C; ++c) {
    s1[c] = s2[c] = 0.0;
    x0[c] = rows > 0 ? double(x[c]) : 0.0;
  }
  for (long r = 0; r < rows; ++r) {
    const T* xr = x + r * C;
    for (int c = 0; c < C; ++c) {
      const double d = double(xr[c]) - x0[c];
      s1[c] += d;
      s2[c] += d * d;
    }
  }
  T scale[CM], shift[CM];
  for (int c = 0; c < C; ++c) {
    const double m = s1[c] / double(rows);
    const double var = s2[c] / double(rows) - m * m;
    mean[c] = x0[c] + m;
    invstd[c] = 1.0 / std::sqrt((var > 0.0 ? var : 0.0) + eps);
    scale[c] = T(invstd[c] * double(gamma[c]));
    shift[c] = T(double(beta[c]) - mean[c] * invstd[c] * double(gamma[c]));
  }
  for (long r = 0; r < rows; ++r) {
    const T* xr = x + r * C;
    T* yr = y + r * C;
    for (int c = 0; c < C; ++c) yr[c] = xr[c] * scale[c] + shift[c];
  }
}

// dx = gamma * invstd * (g - mean(g) - xhat * mean(g * xhat)), dgamma = sum(g * xhat), dbeta = sum(g);
// dx may be null (no input gradient wanted).
template <class T, int C_>
inline void batch_norm_backward(const T* x, const T* g, const T* gamma, const double* mean, const double* invstd,
                                T* dx, T* dgamma, T* dbeta, long rows, int c_rt) {
  const int C = C_ ? C_ : c_rt;
  constexpr int CM = C_ ? C_ : kMaxChannels;
  double sg[CM], sgx[CM];
  T m[CM];
  for (int c = 0; c < C; ++c) {
    sg[c] = sgx[c] = 0.0;
    m[c] = T(mean[c]);
  }
  for (long r = 0; r < rows; ++r) {
    const T* xr = x + r * C;
    const T* gr = g + r * C;
    for (int c = 0; c < C; ++c) {
      sg[c] += double(gr[c]);
      sgx[c] += double(gr[c]) * double(xr[c] - m[c]);
    }
  }
  T a[CM], b[CM], k[CM];
  for (int c = 0; c < C; ++c) {
    const double is = invstd[c], gm = double(gamma[c]), n = double(rows);
    dbeta[c] = T(sg[c]);
    dgamma[c] = T(sgx[c] * is);
    // dx = g * A + (x - mean) * B + K  with  A = gamma * invstd, B = -A * invstd^2 * sgx / n,
    // K = -A * sg / n (the same float mean as the first pass, so its rounding cancels)
    const double A = gm * is;
    a[c] = T(A);
    b[c] = T(-A * is * is * sgx[c] / n);
    k[c] = T(-A * sg[c] / n);
  }
  if (!dx) return;
  for (long r = 0; r < rows; ++r) {
    const T* xr = x + r * C;
    const T* gr = g + r * C;
    T* dr = dx + r * C;
    for (int c = 0; c < C; ++c) dr[c] = gr[c] * a[c] + (xr[c] - m[c]) * b[c] + k[c];
  }
}

}  // namespace gaitcast::train
