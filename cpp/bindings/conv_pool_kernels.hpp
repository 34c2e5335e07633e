// Training kernels for the Table I encoder: temporal conv (kernel K, no padding) + max-pool
// (kernel = stride = P) + bias + LeakyReLU, channels-last, forward and backward in one pass each.
//
// Why C++: done with torch ops the conv + pool pair is a narrow GEMM (K = 10 for the first conv)
// plus ~10 elementwise passes per cache-sized chunk; here each pooled output's P phases are
// accumulated in registers, the max and its phase index are taken on the spot and backward uses
// the saved phase index (no recomputation). Templates: P, K, FI, FO fixed at compile time give the
// unrolled, vectorised fast paths (0 = runtime size, the generic path); T = float or double.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <vector>

namespace gaitcast::train {

constexpr int kMaxPool = 16;
constexpr int kMaxKernel = 32;
constexpr int kMaxFeatures = 64;

struct ConvPoolShape {
  long n, t, j;   // rows, input length, pooled output length
  int fi, fo, k, p;
};

#define GC_INLINE __attribute__((always_inline)) inline

// out[n, j, o] = act(max_r sum_{k,i} x[n, p*j + r + k, i] * w[o, i, k] + bias[o]);
// arg[n, j, o] = the first r reaching the max (NaN propagates, as in torch's max_pool).
template <class T, int P_, int K_, int FI_, int FO_>
GC_INLINE void conv_pool_forward_generic(const T* x, const T* w, const T* bias, T* out, std::uint8_t* arg,
                                 const ConvPoolShape& s, bool has_slope, T slope) {
  constexpr int PM = P_ ? P_ : kMaxPool, FM = FO_ ? FO_ : kMaxFeatures;
  const int P = P_ ? P_ : s.p, K = K_ ? K_ : s.k, Fi = FI_ ? FI_ : s.fi, Fo = FO_ ? FO_ : s.fo;
  std::vector<T> wk(static_cast<std::size_t>(K) * Fi * Fo);  // [k][i][o]: contiguous over o
  for (int o = 0; o < Fo; ++o)
    for (int i = 0; i < Fi; ++i)
      for (int k = 0; k < K; ++k) wk[(static_cast<std::size_t>(k) * Fi + i) * Fo + o] = w[(o * Fi + i) * K + k];
  for (long n = 0; n < s.n; ++n) {
    const T* xn = x + n * s.t * Fi;
    for (long j = 0; j < s.j; ++j) {
      const T* xw = xn + j * P * Fi;
      T acc[PM][FM];
      for (int r = 0; r < P; ++r)
        for (int o = 0; o < Fo; ++o) acc[r][o] = T(0);
      for (int k = 0; k < K; ++k)
        for (int i = 0; i < Fi; ++i) {
          const T* wv = wk.data() + (static_cast<std::size_t>(k) * Fi + i) * Fo;
          for (int r = 0; r < P; ++r) {
            const T xv = xw[(r + k) * Fi + i];
            for (int o = 0; o < Fo; ++o) acc[r][o] += xv * wv[o];
          }
        }
      T best[FM], idx[FM];
      for (int o = 0; o < Fo; ++o) {
        best[o] = acc[0][o];
        idx[o] = T(0);
      }
      for (int r = 1; r < P; ++r)
        for (int o = 0; o < Fo; ++o) {
          const T v = acc[r][o];
          const bool take = v > best[o] || v != v;
          best[o] = take ? v : best[o];
          idx[o] = take ? T(r) : idx[o];
        }
      T* on = out + (n * s.j + j) * Fo;
      std::uint8_t* an = arg + (n * s.j + j) * Fo;
      for (int o = 0; o < Fo; ++o) {
        T y = best[o] + bias[o];
        if (has_slope) y = y > T(0) ? y : y * slope;
        on[o] = y;
        an[o] = static_cast<std::uint8_t>(idx[o]);
      }
    }
  }
}

// Backward of conv_pool_forward given g = dL/dout. dx (may be null) gets every input position
// (zero where no window reaches); dw, db are overwritten. `out` gives LeakyReLU's branch (it keeps
// the sign). Vectorised over the output filters: suits narrow inputs (FI = 1).
template <class T, int P_, int K_, int FI_, int FO_>
GC_INLINE void conv_pool_backward_narrow_generic(const T* x, const T* w, const T* out, const std::uint8_t* arg,
                                         const T* g, T* dx, T* dw, T* db, const ConvPoolShape& s,
                                         bool has_slope, T slope) {
  constexpr int PM = P_ ? P_ : kMaxPool, FM = FO_ ? FO_ : kMaxFeatures;
  constexpr int MM = (P_ && K_) ? P_ + K_ - 1 : kMaxPool + kMaxKernel - 1;
  const int P = P_ ? P_ : s.p, K = K_ ? K_ : s.k, Fi = FI_ ? FI_ : s.fi, Fo = FO_ ? FO_ : s.fo;
  const int M = P + K - 1;
  const std::size_t nw = static_cast<std::size_t>(K) * Fi * Fo;
  std::vector<T> wk(nw), dwk(nw, T(0));  // [k][i][o]
  for (int o = 0; o < Fo; ++o)
    for (int i = 0; i < Fi; ++i)
      for (int k = 0; k < K; ++k) wk[(static_cast<std::size_t>(k) * Fi + i) * Fo + o] = w[(o * Fi + i) * K + k];
  T dbacc[FM];
  for (int o = 0; o < Fo; ++o) dbacc[o] = T(0);
  for (long n = 0; n < s.n; ++n) {
    const T* xn = x + n * s.t * Fi;
    T* dxn = dx ? dx + n * s.t * Fi : nullptr;
    if (dxn)
      for (long t = 0; t < s.t * Fi; ++t) dxn[t] = T(0);
    for (long j = 0; j < s.j; ++j) {
      const std::size_t at = static_cast<std::size_t>(n * s.j + j) * Fo;
      T gz[PM][FM];
      for (int o = 0; o < Fo; ++o) {
        T gv = g[at + o];
        if (has_slope) gv = out[at + o] > T(0) ? gv : gv * slope;
        dbacc[o] += gv;
        const T a = T(arg[at + o]);
        for (int r = 0; r < P; ++r) gz[r][o] = a == T(r) ? gv : T(0);
      }
      const T* xw = xn + j * P * Fi;
      for (int k = 0; k < K; ++k)
        for (int i = 0; i < Fi; ++i) {
          T* dv = dwk.data() + (static_cast<std::size_t>(k) * Fi + i) * Fo;
          for (int r = 0; r < P; ++r) {
            const T xv = xw[(r + k) * Fi + i];
            for (int o = 0; o < Fo; ++o) dv[o] += gz[r][o] * xv;
          }
        }
      if (!dxn) continue;
      T* dxw = dxn + j * P * Fi;
      for (int i = 0; i < Fi; ++i) {
        T tmp[MM][FM];
        for (int m = 0; m < M; ++m)
          for (int o = 0; o < Fo; ++o) tmp[m][o] = T(0);
        for (int r = 0; r < P; ++r)
          for (int k = 0; k < K; ++k) {
            const T* wv = wk.data() + (static_cast<std::size_t>(k) * Fi + i) * Fo;
            for (int o = 0; o < Fo; ++o) tmp[r + k][o] += gz[r][o] * wv[o];
          }
        for (int m = 0; m < M; ++m) {
          T sum = T(0);
          for (int o = 0; o < Fo; ++o) sum += tmp[m][o];
          dxw[m * Fi + i] += sum;
        }
      }
    }
  }
  for (int o = 0; o < Fo; ++o) {
    db[o] = dbacc[o];
    for (int i = 0; i < Fi; ++i)
      for (int k = 0; k < K; ++k) dw[(o * Fi + i) * K + k] = dwk[(static_cast<std::size_t>(k) * Fi + i) * Fo + o];
  }
}

// Same contract, vectorised over the input features: suits wide inputs (FI = 16). dw uses the saved
// phase directly (one row of products per filter); dx accumulates the window in registers.
template <class T, int P_, int K_, int FI_, int FO_>
GC_INLINE void conv_pool_backward_wide_generic(const T* x, const T* w, const T* out, const std::uint8_t* arg,
                                       const T* g, T* dx, T* dw, T* db, const ConvPoolShape& s,
                                       bool has_slope, T slope) {
  constexpr int FIM = FI_ ? FI_ : kMaxFeatures, FM = FO_ ? FO_ : kMaxFeatures;
  constexpr int MM = (P_ && K_) ? P_ + K_ - 1 : kMaxPool + kMaxKernel - 1;
  const int P = P_ ? P_ : s.p, K = K_ ? K_ : s.k, Fi = FI_ ? FI_ : s.fi, Fo = FO_ ? FO_ : s.fo;
  const int M = P + K - 1;
  const std::size_t nw = static_cast<std::size_t>(K) * Fi * Fo;
  std::vector<T> wo(nw), dwo(nw, T(0));  // [o][k][i]: contiguous over i
  for (int o = 0; o < Fo; ++o)
    for (int i = 0; i < Fi; ++i)
      for (int k = 0; k < K; ++k) wo[(static_cast<std::size_t>(o) * K + k) * Fi + i] = w[(o * Fi + i) * K + k];
  T dbacc[FM];
  for (int o = 0; o < Fo; ++o) dbacc[o] = T(0);
  for (long n = 0; n < s.n; ++n) {
    const T* xn = x + n * s.t * Fi;
    T* dxn = dx ? dx + n * s.t * Fi : nullptr;
    if (dxn)
      for (long t = 0; t < s.t * Fi; ++t) dxn[t] = T(0);
    for (long j = 0; j < s.j; ++j) {
      const std::size_t at = static_cast<std::size_t>(n * s.j + j) * Fo;
      T gv[FM];
      int ph[FM];
      for (int o = 0; o < Fo; ++o) {
        T v = g[at + o];
        if (has_slope) v = out[at + o] > T(0) ? v : v * slope;
        gv[o] = v;
        dbacc[o] += v;
        ph[o] = arg[at + o];
      }
      const T* xw = xn + j * P * Fi;
      for (int o = 0; o < Fo; ++o) {
        const T* xr = xw + ph[o] * Fi;
        T* dv = dwo.data() + static_cast<std::size_t>(o) * K * Fi;
        const T go = gv[o];
        for (int k = 0; k < K; ++k)
          for (int i = 0; i < Fi; ++i) dv[k * Fi + i] += go * xr[k * Fi + i];
      }
      if (!dxn) continue;
      T acc[MM][FIM];
      for (int m = 0; m < M; ++m)
        for (int i = 0; i < Fi; ++i) acc[m][i] = T(0);
      for (int o = 0; o < Fo; ++o) {
        const T* wv = wo.data() + static_cast<std::size_t>(o) * K * Fi;
        for (int r = 0; r < P; ++r) {
          const T gr = ph[o] == r ? gv[o] : T(0);
          for (int k = 0; k < K; ++k)
            for (int i = 0; i < Fi; ++i) acc[r + k][i] += gr * wv[k * Fi + i];
        }
      }
      T* dxw = dxn + j * P * Fi;
      for (int m = 0; m < M; ++m)
        for (int i = 0; i < Fi; ++i) dxw[m * Fi + i] += acc[m][i];
    }
  }
  for (int o = 0; o < Fo; ++o) {
    db[o] = dbacc[o];
    for (int i = 0; i < Fi; ++i)
      for (int k = 0; k < K; ++k) dw[(o * Fi + i) * K + k] = dwo[(static_cast<std::size_t>(o) * K + k) * Fi + i];
  }
}

#undef GC_INLINE

}  // namespace gaitcast::train

#include "conv_pool_fast.hpp"
