// The generic loops: any shape, float or double. They define the kernels' results (the vectorised
// paths in fast_kernels.hpp match them up to summation order) and run every shape that has no
// vectorised path. dispatch.cpp compiles them at the target's baseline (namespace generic); the ISA
// files include them too, with compile-time shapes, inside their own internal-linkage namespace
// (GC_TK_ISA), where the compiler vectorises them for that instruction set.
//
// Why C++ at all: done with torch ops the conv + pool pair is a narrow GEMM plus ~10 elementwise
// passes, and the P-times larger pre-pool tensor is written and read back; here each pooled output's
// P phases are accumulated together, the max and its phase are taken on the spot and backward uses
// the saved phase (no recomputation). Templates: P, K, FI, FO fixed at compile time (0 = runtime).
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "gaitcast/train_kernels.hpp"

#ifdef GC_TK_ISA
namespace gaitcast::train_kernels::GC_TK_ISA {
namespace {
#else
namespace gaitcast::train_kernels::generic {
#endif

// A zeroed scratch array. Not std::vector: its members are templates that the linker may merge
// across translation units compiled for different instruction sets.
template <class T>
class Buffer {
 public:
  explicit Buffer(std::size_t n) : p_(new T[n]()) {}
  ~Buffer() { delete[] p_; }
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  T* data() { return p_; }
  T& operator[](std::size_t i) { return p_[i]; }

 private:
  T* p_;
};

#define GC_INLINE __attribute__((always_inline)) inline

// out[n, j, o] = act(max_r sum_{k,i} x[n, p*j + r + k, i] * w[o, i, k] + bias[o]);
// arg[n, j, o] = the first r reaching the max (NaN propagates, as in torch's max_pool).
template <class T, int P_, int K_, int FI_, int FO_>
GC_INLINE void conv_pool_forward_generic(const T* x, const T* w, const T* bias, T* out, std::uint8_t* arg,
                                 const ConvPoolShape& s, bool has_slope, T slope) {
  constexpr int PM = P_ ? P_ : kMaxPool, FM = FO_ ? FO_ : kMaxFeatures;
  const int P = P_ ? P_ : s.p, K = K_ ? K_ : s.k, Fi = FI_ ? FI_ : s.fi, Fo = FO_ ? FO_ : s.fo;
  Buffer<T> wk(static_cast<std::size_t>(K) * Fi * Fo);  // [k][i][o]: contiguous over o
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
  Buffer<T> wk(nw), dwk(nw);  // [k][i][o]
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
  Buffer<T> wo(nw), dwo(nw);  // [o][k][i]: contiguous over i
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


template <class T>
inline void up_conv_forward_generic(const T* z, const T* box, const T* bias, T* out, const UpConvShape& s,
                                    bool has_slope, T slope) {
  for (long n = 0; n < s.n; ++n) {
    T* on = out + n * s.l * s.fo;
    for (long t = 0; t < s.l; ++t)
      for (int o = 0; o < s.fo; ++o) on[t * s.fo + o] = T(0);
    for (long j = 0; j < s.j; ++j)
      for (int i = 0; i < s.fi; ++i) {
        const T zi = z[(n * s.j + j) * s.fi + i];
        for (int m = 0; m < s.m; ++m)
          for (int o = 0; o < s.fo; ++o) on[(j * s.s + m) * s.fo + o] += zi * box[(i * s.fo + o) * s.m + m];
      }
    for (long t = 0; t < s.l; ++t)
      for (int o = 0; o < s.fo; ++o) {
        T y = on[t * s.fo + o] + bias[o];
        if (has_slope) y = y > T(0) ? y : y * slope;
        on[t * s.fo + o] = y;
      }
  }
}

// dz (may be null), dbox and db are overwritten; LeakyReLU's branch is read from the sign of `out`.
template <class T>
inline void up_conv_backward_generic(const T* z, const T* box, const T* out, const T* g, T* dz, T* dbox, T* db,
                                     const UpConvShape& s, bool has_slope, T slope) {
  const std::size_t nrow = static_cast<std::size_t>(s.l) * s.fo, nbox = static_cast<std::size_t>(s.fi) * s.fo * s.m;
  Buffer<T> gv(nrow), dboxa(nbox), dba(s.fo);
  for (long n = 0; n < s.n; ++n) {
    const std::size_t row = static_cast<std::size_t>(n) * s.l * s.fo;
    for (std::size_t t = 0; t < nrow; ++t) {
      T v = g[row + t];
      if (has_slope) v = out[row + t] > T(0) ? v : v * slope;
      gv[t] = v;
      dba[t % s.fo] += v;
    }
    for (long j = 0; j < s.j; ++j)
      for (int i = 0; i < s.fi; ++i) {
        const T zi = z[(n * s.j + j) * s.fi + i];
        T acc = T(0);
        for (int m = 0; m < s.m; ++m)
          for (int o = 0; o < s.fo; ++o) {
            const T gm = gv[(j * s.s + m) * s.fo + o];
            acc += gm * box[(i * s.fo + o) * s.m + m];
            dboxa[(i * s.fo + o) * s.m + m] += zi * gm;
          }
        if (dz) dz[(n * s.j + j) * s.fi + i] = acc;
      }
  }
  std::memcpy(dbox, dboxa.data(), sizeof(T) * nbox);
  std::memcpy(db, dba.data(), sizeof(T) * s.fo);
}

#ifdef GC_TK_ISA
}  // namespace
#endif
}  // namespace gaitcast::train_kernels
