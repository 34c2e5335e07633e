// AVX-512 fast paths of conv_pool_kernels.hpp for float32 and 16 output filters (Table I): one
// 16-lane vector (GCC vector extension, the same type as __m512) holds the 16 filters or the 16
// input features. Same contracts and results (up to summation order) as the generic loops; the
// caller checks the CPU (train_kernels.cpp) and falls back to those otherwise.
#pragma once

#include <immintrin.h>

#include <cstdint>
#include <cstring>

// Vectors are passed by value between always-inlined helpers, so GCC's ABI note for 64-byte vectors
// does not apply. Not popped: GCC checks at the point of instantiation, in the including file (only
// train_kernels.cpp includes this).
#pragma GCC diagnostic ignored "-Wpsabi"

namespace gaitcast::train {

typedef float v16 __attribute__((vector_size(64)));

#define GC_FAST __attribute__((target("avx512f,avx512vl,avx512bw,avx512dq,avx2,fma"), always_inline)) inline

GC_FAST v16 vload(const float* p) { return (v16)_mm512_loadu_ps(p); }
GC_FAST void vstore(float* p, v16 v) { _mm512_storeu_ps(p, (__m512)v); }
GC_FAST v16 splat(float s) { return (v16)_mm512_set1_ps(s); }
typedef float v8 __attribute__((vector_size(32)));
typedef float v4 __attribute__((vector_size(16)));
// Horizontal sum as a halving tree (not _mm512_reduce_add_ps: GCC 12's version trips
// -Wmaybe-uninitialized under -Werror).
GC_FAST float hsum(v16 v) {
  const v8 a = __builtin_shufflevector(v, v, 0, 1, 2, 3, 4, 5, 6, 7) +
               __builtin_shufflevector(v, v, 8, 9, 10, 11, 12, 13, 14, 15);
  const v4 b = __builtin_shufflevector(a, a, 0, 1, 2, 3) + __builtin_shufflevector(a, a, 4, 5, 6, 7);
  return (b[0] + b[2]) + (b[1] + b[3]);
}
// Weight layout changes (once per call), through a plain array.
template <class F>
GC_FAST v16 gather16(F at) {
  float t[16];
  for (int l = 0; l < 16; ++l) t[l] = at(l);
  return vload(t);
}
template <class F>
GC_FAST void scatter16(v16 v, F at) {
  float t[16];
  vstore(t, v);
  for (int l = 0; l < 16; ++l) at(l) = t[l];
}
// The max's phase (0..P-1, held as float lanes) as 16 bytes, and back.
GC_FAST void store_phase(std::uint8_t* p, v16 idx) {
  _mm_storeu_si128(reinterpret_cast<__m128i*>(p), _mm512_maskz_cvtepi32_epi8(0xFFFF, _mm512_maskz_cvttps_epi32(0xFFFF, (__m512)idx)));
}
GC_FAST v16 load_phase(const std::uint8_t* p) {
  return (v16)_mm512_maskz_cvtepi32_ps(0xFFFF, _mm512_maskz_cvtepu8_epi32(0xFFFF, _mm_loadu_si128(reinterpret_cast<const __m128i*>(p))));
}

// NB consecutive pooled outputs of one row: 5 * NB independent accumulator chains.
template <int P, int K, int FI, int NB>
GC_FAST void forward_block(const float* xw, const v16* W, v16 B, float* on, std::uint8_t* an,
                             bool has_slope, float slope) {
  v16 acc[NB][P];
  for (int b = 0; b < NB; ++b)
    for (int r = 0; r < P; ++r) acc[b][r] = v16{};
  for (int k = 0; k < K; ++k)
    for (int i = 0; i < FI; ++i) {
      const v16 wv = W[k * FI + i];
      for (int b = 0; b < NB; ++b)
        for (int r = 0; r < P; ++r) acc[b][r] += xw[(b * P + r + k) * FI + i] * wv;
    }
  for (int b = 0; b < NB; ++b) {
    v16 best = acc[b][0], idx = v16{};
    for (int r = 1; r < P; ++r) {
      const v16 v = acc[b][r];
      const auto take = (v > best) | (v != v);
      best = take ? v : best;
      idx = take ? splat(float(r)) : idx;
    }
    v16 y = best + B;
    if (has_slope) y = y > v16{} ? y : y * slope;
    vstore(on + b * 16, y);
    store_phase(an + b * 16, idx);
  }
}

// Forward, 16 filters (wide inputs take two pooled outputs per step for enough independent chains).
template <int P, int K, int FI>
GC_FAST void conv_pool_forward_fast(const float* x, const float* w, const float* bias, float* out, std::uint8_t* arg,
                                      const ConvPoolShape& s, bool has_slope, float slope) {
  constexpr int JB = FI > 1 ? 2 : 1;
  v16 W[K * FI];
  for (int k = 0; k < K; ++k)
    for (int i = 0; i < FI; ++i)
      W[k * FI + i] = gather16([&](int o) { return w[(o * FI + i) * K + k]; });
  const v16 B = vload(bias);
  for (long n = 0; n < s.n; ++n) {
    const float* xn = x + n * s.t * FI;
    float* on = out + n * s.j * 16;
    std::uint8_t* an = arg + n * s.j * 16;
    long j = 0;
    for (; j + JB <= s.j; j += JB)
      forward_block<P, K, FI, JB>(xn + j * P * FI, W, B, on + j * 16, an + j * 16, has_slope, slope);
    for (; j < s.j; ++j)
      forward_block<P, K, FI, 1>(xn + j * P * FI, W, B, on + j * 16, an + j * 16, has_slope, slope);
  }
}

// Gradient of LeakyReLU(max + bias) at one pooled output, its sum into db, and its phase.
GC_FAST v16 pooled_grad(const float* g, const float* out, bool has_slope, float slope) {
  v16 gv = vload(g);
  if (has_slope) gv = vload(out) > v16{} ? gv : gv * slope;
  return gv;
}

// Backward for one input feature (FI = 1), vectorised over the 16 filters. dx positions finish in
// order: after pooled output j the window's first P positions get no more contributions, the other
// M - P are carried to the next j, so each dx sample is one horizontal sum.
template <int P, int K>
GC_FAST void conv_pool_backward_narrow_fast(const float* x, const float* w, const float* out, const std::uint8_t* arg,
                                              const float* g, float* dx, float* dw, float* db, const ConvPoolShape& s,
                                              bool has_slope, float slope) {
  constexpr int M = P + K - 1, C = M - P;
  v16 W[K], dW[K];
  for (int k = 0; k < K; ++k) {
    W[k] = gather16([&](int o) { return w[o * K + k]; });
    dW[k] = v16{};
  }
  v16 dB = v16{};
  for (long n = 0; n < s.n; ++n) {
    const float* xn = x + n * s.t;
    float* dxn = dx ? dx + n * s.t : nullptr;
    v16 carry[C > 0 ? C : 1];
    for (int c = 0; c < C; ++c) carry[c] = v16{};
    for (long j = 0; j < s.j; ++j) {
      const std::size_t at = static_cast<std::size_t>(n * s.j + j) * 16;
      const v16 gv = pooled_grad(g + at, out + at, has_slope, slope);
      dB += gv;
      const v16 a = load_phase(arg + at);
      v16 gz[P];
      for (int r = 0; r < P; ++r) gz[r] = a == splat(float(r)) ? gv : v16{};
      const float* xw = xn + j * P;
      for (int k = 0; k < K; ++k)
        for (int r = 0; r < P; ++r) dW[k] += gz[r] * xw[r + k];
      if (!dxn) continue;
      v16 tmp[M];
      for (int m = 0; m < M; ++m) tmp[m] = m < C ? carry[m] : v16{};
      for (int r = 0; r < P; ++r)
        for (int k = 0; k < K; ++k) tmp[r + k] += gz[r] * W[k];
      float* dxw = dxn + j * P;
      for (int m = 0; m < P; ++m) dxw[m] = hsum(tmp[m]);
      for (int c = 0; c < C; ++c) carry[c] = tmp[P + c];
    }
    if (!dxn) continue;
    long t = s.j * P;
    for (int c = 0; c < C && t < s.t; ++c, ++t) dxn[t] = hsum(carry[c]);
    for (; t < s.t; ++t) dxn[t] = 0.0f;
  }
  vstore(db, dB);
  for (int k = 0; k < K; ++k) scatter16(dW[k], [&](int o) -> float& { return dw[o * K + k]; });
}

// Backward for 16 input features, vectorised over them: dw from the saved phase only (one row of
// products per filter), dx over the whole window in registers.
template <int P, int K>
GC_FAST void conv_pool_backward_wide_fast(const float* x, const float* w, const float* out, const std::uint8_t* arg,
                                            const float* g, float* dx, float* dw, float* db, const ConvPoolShape& s,
                                            bool has_slope, float slope) {
  constexpr int M = P + K - 1;
  v16 W[16 * K], dW[16 * K];  // [o][k], lanes over i
  for (int o = 0; o < 16; ++o)
    for (int k = 0; k < K; ++k) {
      W[o * K + k] = gather16([&](int i) { return w[(o * 16 + i) * K + k]; });
      dW[o * K + k] = v16{};
    }
  v16 dB = v16{};
  for (long n = 0; n < s.n; ++n) {
    const float* xn = x + n * s.t * 16;
    float* dxn = dx ? dx + n * s.t * 16 : nullptr;
    if (dxn) std::memset(dxn, 0, sizeof(float) * static_cast<std::size_t>(s.t) * 16);
    for (long j = 0; j < s.j; ++j) {
      const std::size_t at = static_cast<std::size_t>(n * s.j + j) * 16;
      const v16 gv = pooled_grad(g + at, out + at, has_slope, slope);
      dB += gv;
      const std::uint8_t* ph = arg + at;
      const float* xw = xn + j * P * 16;
      for (int o = 0; o < 16; ++o) {
        const float* xr = xw + ph[o] * 16;
        for (int k = 0; k < K; ++k) dW[o * K + k] += gv[o] * vload(xr + k * 16);
      }
      if (!dxn) continue;
      v16 acc[M];
      for (int m = 0; m < M; ++m) acc[m] = v16{};
      for (int o = 0; o < 16; ++o)
        for (int r = 0; r < P; ++r) {
          const float gr = ph[o] == r ? gv[o] : 0.0f;
          for (int k = 0; k < K; ++k) acc[r + k] += gr * W[o * K + k];
        }
      float* dxw = dxn + j * P * 16;
      for (int m = 0; m < M; ++m) vstore(dxw + m * 16, vload(dxw + m * 16) + acc[m]);
    }
  }
  vstore(db, dB);
  for (int o = 0; o < 16; ++o)
    for (int k = 0; k < K; ++k) scatter16(dW[o * K + k], [&](int i) -> float& { return dw[(o * 16 + i) * K + k]; });
}

#undef GC_FAST

}  // namespace gaitcast::train
