// The vectorised float32 kernels for the Table I shapes, written once with GCC vector extensions
// (no intrinsics): one 16-lane `v16` holds the 16 filters, the 16 input features or the 16 channels.
// The compiler lowers each v16 operation to what the translation unit's target has: one zmm op
// (AVX-512), two ymm ops (AVX2+FMA), four xmm ops (SSE2) or four q-register ops (NEON). Same
// contracts and results (up to summation order and FMA rounding) as generic_kernels.hpp.
//
// Include once per translation unit, with GC_TK_ISA naming the instruction set. Everything but
// kernels() has internal linkage, so the copies compiled with different target flags never meet.
#pragma once

#ifndef GC_TK_ISA
#error "define GC_TK_ISA (the namespace of this instruction set's kernels) before including fast_kernels.hpp"
#endif

#include <cmath>
#include <cstdint>
#include <cstring>

#include "fast_table.hpp"
#include "generic_kernels.hpp"  // with GC_TK_ISA set: compiled here, for this instruction set

// v16 values passed between always-inlined helpers never cross an ABI boundary.
#pragma GCC diagnostic ignored "-Wpsabi"

namespace gaitcast::train_kernels::GC_TK_ISA {
namespace {

// Native vectors of the target: 16 lanes (AVX-512), 8 (AVX2) or 4 (SSE2, NEON). v16 is 16 floats
// as 16 / kLanes native vectors, so every operation below stays a register operation (GCC lowers
// a plain 64-byte vector type poorly where the target's vectors are narrower).
#if defined(__AVX512F__)
constexpr int kLanes = 16;
#elif defined(__AVX2__)
constexpr int kLanes = 8;
#else
constexpr int kLanes = 4;
#endif
constexpr int kParts = 16 / kLanes;
typedef float vf __attribute__((vector_size(4 * kLanes)));
typedef int vi __attribute__((vector_size(4 * kLanes)));

// How many v16 values the target holds in registers: 32 zmm; 16 ymm / 2; 16 xmm (SSE2) or 32 q
// (NEON) / 4. Blocking below uses it so that accumulators do not spill.
#if defined(__AVX512F__)
constexpr int kVecRegs = 32;
#elif defined(__AVX2__) || defined(__aarch64__)
constexpr int kVecRegs = 8;
#else
constexpr int kVecRegs = 4;
#endif

#define GC_FAST __attribute__((always_inline)) inline

struct v16 {
  vf p[kParts];
};
struct vi16 {
  vi p[kParts];
};
#define GC_V16_OP(op)                                                      \
  GC_FAST v16 operator op(v16 a, v16 b) {                                  \
    for (int q = 0; q < kParts; ++q) a.p[q] = a.p[q] op b.p[q];            \
    return a;                                                              \
  }                                                                        \
  GC_FAST v16 operator op(v16 a, float b) {                                \
    for (int q = 0; q < kParts; ++q) a.p[q] = a.p[q] op b;                 \
    return a;                                                              \
  }                                                                        \
  GC_FAST v16 operator op(float b, v16 a) {                                \
    for (int q = 0; q < kParts; ++q) a.p[q] = b op a.p[q];                 \
    return a;                                                              \
  }                                                                        \
  GC_FAST v16& operator op##=(v16& a, v16 b) { return a = a op b; }
GC_V16_OP(+)
GC_V16_OP(-)
GC_V16_OP(*)
#undef GC_V16_OP
#define GC_V16_CMP(op)                                                     \
  GC_FAST vi16 operator op(v16 a, v16 b) {                                 \
    vi16 m;                                                                \
    for (int q = 0; q < kParts; ++q) m.p[q] = a.p[q] op b.p[q];            \
    return m;                                                              \
  }
GC_V16_CMP(>)
GC_V16_CMP(!=)
#undef GC_V16_CMP
GC_FAST vi16 operator|(vi16 a, vi16 b) {
  for (int q = 0; q < kParts; ++q) a.p[q] = a.p[q] | b.p[q];
  return a;
}
GC_FAST vi16 operator==(vi16 a, vi16 b) {
  vi16 m;
  for (int q = 0; q < kParts; ++q) m.p[q] = a.p[q] == b.p[q];
  return m;
}
// m ? a : b lane by lane (m from a comparison: all bits set or clear).
GC_FAST v16 select(vi16 m, v16 a, v16 b) {
  for (int q = 0; q < kParts; ++q) a.p[q] = m.p[q] ? a.p[q] : b.p[q];
  return a;
}
GC_FAST vi16 select(vi16 m, vi16 a, vi16 b) {
  for (int q = 0; q < kParts; ++q) a.p[q] = m.p[q] ? a.p[q] : b.p[q];
  return a;
}

// Unaligned native loads and stores, part by part (a memcpy of the whole struct goes through the
// stack on AVX2).
typedef float vfu __attribute__((vector_size(4 * kLanes), aligned(4), may_alias));
GC_FAST v16 vload(const float* p) {
  v16 v;
  for (int q = 0; q < kParts; ++q) v.p[q] = *reinterpret_cast<const vfu*>(p + q * kLanes);
  return v;
}
GC_FAST void vstore(float* p, v16 v) {
  for (int q = 0; q < kParts; ++q) *reinterpret_cast<vfu*>(p + q * kLanes) = v.p[q];
}
GC_FAST v16 splat(float s) { return v16{} + s; }
GC_FAST vi16 splati(int s) {
  vi16 v;
  for (int q = 0; q < kParts; ++q) v.p[q] = vi{} + s;
  return v;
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
// The max's phase (0..P-1) as 16 bytes, and back.
GC_FAST void store_phase(std::uint8_t* p, vi16 idx) {
  int t[16];
  std::memcpy(t, &idx, sizeof t);
  for (int l = 0; l < 16; ++l) p[l] = static_cast<std::uint8_t>(t[l]);
}
GC_FAST vi16 load_phase(const std::uint8_t* p) {
  int t[16];
  for (int l = 0; l < 16; ++l) t[l] = p[l];
  vi16 v;
  std::memcpy(&v, t, sizeof v);
  return v;
}
GC_FAST v16 leaky(v16 y, bool has_slope, float slope) { return has_slope ? select(y > v16{}, y, y * slope) : y; }
// Gradient of LeakyReLU at one output row, read from the sign of the output.
GC_FAST v16 leaky_grad(const float* g, const float* out, bool has_slope, float slope) {
  const v16 gv = vload(g);
  return has_slope ? select(vload(out) > v16{}, gv, gv * slope) : gv;
}

// ---- conv + max-pool ------------------------------------------------------------------------------

// NB consecutive pooled outputs of one row: P * NB independent accumulator chains.
template <int P, int K, int FI, int NB>
GC_FAST void forward_block(const float* xw, const v16* W, v16 B, float* on, std::uint8_t* an, bool has_slope,
                           float slope) {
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
    v16 best = acc[b][0];
    vi16 idx = vi16{};
    for (int r = 1; r < P; ++r) {
      const v16 v = acc[b][r];
      const vi16 take = (v > best) | (v != v);
      best = select(take, v, best);
      idx = select(take, splati(r), idx);
    }
    vstore(on + b * 16, leaky(best + B, has_slope, slope));
    store_phase(an + b * 16, idx);
  }
}

// Forward, 16 filters; wide inputs take two pooled outputs per step where registers allow.
template <int P, int K, int FI>
void conv_pool_forward(const float* x, const float* w, const float* bias, float* out, std::uint8_t* arg,
                       const ConvPoolShape& s, bool has_slope, float slope) {
  constexpr int JB = (FI > 1 && kVecRegs >= 2 * P + 2) ? 2 : 1;
  v16 W[K * FI];
  for (int k = 0; k < K; ++k)
    for (int i = 0; i < FI; ++i) W[k * FI + i] = gather16([&](int o) { return w[(o * FI + i) * K + k]; });
  const v16 B = vload(bias);
  for (long n = 0; n < s.n; ++n) {
    const float* xn = x + n * s.t * FI;
    float* on = out + n * s.j * 16;
    std::uint8_t* an = arg + n * s.j * 16;
    long j = 0;
    for (; j + JB <= s.j; j += JB)
      forward_block<P, K, FI, JB>(xn + j * P * FI, W, B, on + j * 16, an + j * 16, has_slope, slope);
    for (; j < s.j; ++j) forward_block<P, K, FI, 1>(xn + j * P * FI, W, B, on + j * 16, an + j * 16, has_slope, slope);
  }
}

// Backward for one input feature (FI = 1), vectorised over the filters, one native vector (kLanes
// filters) at a time and in two passes per row, so each pass's accumulators stay in registers on
// every target: dw (K accumulators), then dx, whose positions finish in order: after pooled output
// j the window's first P positions get no more contributions, the other M - P are carried to the
// next j, so each dx sample is one horizontal sum per filter group.
GC_FAST float hsum_part(vf a) {
  float t[kLanes];
  std::memcpy(t, &a, sizeof t);
  for (int w = kLanes / 2; w > 0; w /= 2)
    for (int l = 0; l < w; ++l) t[l] += t[l + w];
  return t[0];
}
GC_FAST vf part_grad(const float* g, const float* out, bool has_slope, float slope) {
  const vf gv = *reinterpret_cast<const vfu*>(g);
  return has_slope ? (*reinterpret_cast<const vfu*>(out) > vf{} ? gv : gv * slope) : gv;
}
GC_FAST vi part_phase(const std::uint8_t* p) {
  vi a;
  for (int l = 0; l < kLanes; ++l) a[l] = p[l];
  return a;
}

// Filters per group: one native vector where that keeps the accumulators in registers (AVX2,
// AVX-512), all 16 at once on 4-lane targets, where per-vector passes cost more in horizontal sums.
constexpr int kNarrowGroup = kLanes >= 8 ? 1 : kParts;

template <int P, int K>
void conv_pool_backward_narrow(const float* x, const float* w, const float* out, const std::uint8_t* arg,
                               const float* g, float* dx, float* dw, float* db, const ConvPoolShape& s,
                               bool has_slope, float slope) {
  constexpr int M = P + K - 1, C = M - P, G = kNarrowGroup;
  vf W[kParts][K], dW[kParts][K], dB[kParts];
  for (int q = 0; q < kParts; ++q) {
    for (int k = 0; k < K; ++k) {
      for (int l = 0; l < kLanes; ++l) W[q][k][l] = w[(q * kLanes + l) * K + k];
      dW[q][k] = vf{};
    }
    dB[q] = vf{};
  }
  for (long n = 0; n < s.n; ++n) {
    const float* xn = x + n * s.t;
    float* dxn = dx ? dx + n * s.t : nullptr;
    if (dxn) std::memset(dxn, 0, sizeof(float) * static_cast<std::size_t>(s.t));
    for (int q0 = 0; q0 < kParts; q0 += G) {
      const long base = n * s.j * 16 + q0 * kLanes;
      vf dWq[G][K], dBq[G];
      for (int u = 0; u < G; ++u) {
        for (int k = 0; k < K; ++k) dWq[u][k] = vf{};
        dBq[u] = vf{};
      }
      for (long j = 0; j < s.j; ++j) {  // pass 1: dw, db
        const float* xw = xn + j * P;
        for (int u = 0; u < G; ++u) {
          const long at = base + j * 16 + u * kLanes;
          const vf gv = part_grad(g + at, out + at, has_slope, slope);
          dBq[u] += gv;
          const vi a = part_phase(arg + at);
          for (int r = 0; r < P; ++r) {
            const vf gz = a == r ? gv : vf{};
            for (int k = 0; k < K; ++k) dWq[u][k] += gz * xw[r + k];
          }
        }
      }
      for (int u = 0; u < G; ++u) {
        for (int k = 0; k < K; ++k) dW[q0 + u][k] += dWq[u][k];
        dB[q0 + u] += dBq[u];
      }
      if (!dxn) continue;
      vf carry[C > 0 ? C : 1];
      for (int c = 0; c < C; ++c) carry[c] = vf{};
      for (long j = 0; j < s.j; ++j) {  // pass 2: dx (the group's filters summed before the lanes)
        vf tmp[M];
        for (int m = 0; m < M; ++m) tmp[m] = m < C ? carry[m] : vf{};
        for (int u = 0; u < G; ++u) {
          const long at = base + j * 16 + u * kLanes;
          const vf gv = part_grad(g + at, out + at, has_slope, slope);
          const vi a = part_phase(arg + at);
          for (int r = 0; r < P; ++r) {
            const vf gz = a == r ? gv : vf{};
            for (int k = 0; k < K; ++k) tmp[r + k] += gz * W[q0 + u][k];
          }
        }
        float* dxw = dxn + j * P;
        for (int m = 0; m < P; ++m) dxw[m] += hsum_part(tmp[m]);
        for (int c = 0; c < C; ++c) carry[c] = tmp[P + c];
      }
      long t = s.j * P;
      for (int c = 0; c < C && t < s.t; ++c, ++t) dxn[t] += hsum_part(carry[c]);
    }
  }
  for (int q = 0; q < kParts; ++q)
    for (int l = 0; l < kLanes; ++l) {
      db[q * kLanes + l] = dB[q][l];
      for (int k = 0; k < K; ++k) dw[(q * kLanes + l) * K + k] = dW[q][k][l];
    }
}

// Backward for 16 input features, vectorised over them. Only the saved phase of each filter gets a
// gradient, so dw and dx take one row of products per filter (K vectors each), added in memory (the
// window is in L1): 5x fewer multiply-adds than the dense P x K form, which also spills on AVX2.
template <int P, int K>
void conv_pool_backward_wide(const float* x, const float* w, const float* out, const std::uint8_t* arg,
                             const float* g, float* dx, float* dw, float* db, const ConvPoolShape& s, bool has_slope,
                             float slope) {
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
      const long at = (n * s.j + j) * 16;
      const v16 gv = leaky_grad(g + at, out + at, has_slope, slope);
      dB += gv;
      float gs[16];
      vstore(gs, gv);
      const std::uint8_t* ph = arg + at;
      const float* xw = xn + j * P * 16;
      for (int o = 0; o < 16; ++o) {
        const float* xr = xw + ph[o] * 16;
        for (int k = 0; k < K; ++k) dW[o * K + k] += gs[o] * vload(xr + k * 16);
      }
      if (!dxn) continue;
      float* dxw = dxn + j * P * 16;
      for (int o = 0; o < 16; ++o) {
        float* d = dxw + ph[o] * 16;
        for (int k = 0; k < K; ++k) vstore(d + k * 16, vload(d + k * 16) + gs[o] * W[o * K + k]);
      }
    }
  }
  vstore(db, dB);
  for (int o = 0; o < 16; ++o)
    for (int k = 0; k < K; ++k) scatter16(dW[o * K + k], [&](int i) -> float& { return dw[(o * 16 + i) * K + k]; });
}

// ---- batch norm: the generic loops at 16 channels (see kernels()) -----------------------------------

// ---- upsample + transposed conv ----------------------------------------------------------------------

// 16 -> 16 filters, vectorised over the output filters; positions finish in order (carry as in
// conv_pool_backward_narrow), so each output row is written once.
template <int S, int M>
void up_conv_forward_wide(const float* z, const float* box, const float* bias, float* out, const UpConvShape& s,
                          bool has_slope, float slope, float*) {
  constexpr int C = M - S;
  v16 W[M][16];  // [m][i], lanes over o
  for (int m = 0; m < M; ++m)
    for (int i = 0; i < 16; ++i) W[m][i] = gather16([&](int o) { return box[(i * 16 + o) * M + m]; });
  const v16 B = vload(bias);
  for (long n = 0; n < s.n; ++n) {
    const float* zn = z + n * s.j * 16;
    float* on = out + n * s.l * 16;
    v16 carry[C > 0 ? C : 1];
    for (int c = 0; c < C; ++c) carry[c] = v16{};
    for (long j = 0; j < s.j; ++j) {
      v16 tmp[M];
      for (int m = 0; m < M; ++m) tmp[m] = m < C ? carry[m] : v16{};
      for (int i = 0; i < 16; ++i) {
        const float zi = zn[j * 16 + i];
        for (int m = 0; m < M; ++m) tmp[m] += zi * W[m][i];
      }
      for (int m = 0; m < S; ++m) vstore(on + (j * S + m) * 16, leaky(tmp[m] + B, has_slope, slope));
      for (int c = 0; c < C; ++c) carry[c] = tmp[S + c];
    }
    for (int c = 0; c < C; ++c) vstore(on + (s.j * S + c) * 16, leaky(carry[c] + B, has_slope, slope));
  }
}

template <int S, int M>
void up_conv_backward_wide(const float* z, const float* box, const float* out, const float* g, float* dz,
                           float* dbox, float* db, const UpConvShape& s, bool has_slope, float slope, float* gv) {
  v16 Wo[M][16], dW[M][16];  // Wo: [m][o], lanes over i; dW: [m][i], lanes over o
  for (int m = 0; m < M; ++m)
    for (int o = 0; o < 16; ++o) {
      Wo[m][o] = gather16([&](int i) { return box[(i * 16 + o) * M + m]; });
      dW[m][o] = v16{};
    }
  v16 dB{};
  for (long n = 0; n < s.n; ++n) {
    const float* zn = z + n * s.j * 16;
    const long row = n * s.l * 16;
    for (long t = 0; t < s.l; ++t) {
      const v16 v = leaky_grad(g + row + t * 16, out + row + t * 16, has_slope, slope);
      vstore(gv + t * 16, v);
      dB += v;
    }
    for (long j = 0; j < s.j; ++j) {
      const float* gj = gv + j * S * 16;
      v16 acc[4] = {v16{}, v16{}, v16{}, v16{}};  // independent chains
      for (int m = 0; m < M; ++m) {
        const v16 gm = vload(gj + m * 16);
        for (int o = 0; o < 16; ++o) acc[o & 3] += gj[m * 16 + o] * Wo[m][o];
        for (int i = 0; i < 16; ++i) dW[m][i] += zn[j * 16 + i] * gm;
      }
      if (dz) vstore(dz + (n * s.j + j) * 16, (acc[0] + acc[1]) + (acc[2] + acc[3]));
    }
  }
  for (int m = 0; m < M; ++m)
    for (int i = 0; i < 16; ++i) scatter16(dW[m][i], [&](int o) -> float& { return dbox[(i * 16 + o) * M + m]; });
  vstore(db, dB);
}

// 16 -> 1 filter, M <= 16: lanes over the kernel taps m; each input step adds one vector to the
// output row at S * j (overlapping adds through a padded row buffer).
template <int S, int M>
void up_conv_forward_narrow(const float* z, const float* box, const float* bias, float* out, const UpConvShape& s,
                            bool has_slope, float slope, float* row) {
  static_assert(M <= 16, "kernel taps must fit one vector");
  v16 W[16];  // [i], lanes over m (zero past M)
  for (int i = 0; i < 16; ++i) W[i] = gather16([&](int m) { return m < M ? box[i * M + m] : 0.0f; });
  const float b = bias[0];
  for (long n = 0; n < s.n; ++n) {
    const float* zn = z + n * s.j * 16;
    std::memset(row, 0, sizeof(float) * static_cast<std::size_t>(s.l + 16));
    for (long j = 0; j < s.j; ++j) {
      v16 a0{}, a1{};
      for (int i = 0; i < 16; i += 2) {
        a0 += zn[j * 16 + i] * W[i];
        a1 += zn[j * 16 + i + 1] * W[i + 1];
      }
      vstore(row + j * S, vload(row + j * S) + (a0 + a1));
    }
    float* on = out + n * s.l;
    for (long t = 0; t < s.l; ++t) {
      const float y = row[t] + b;
      on[t] = has_slope ? (y > 0.0f ? y : y * slope) : y;
    }
  }
}

template <int S, int M>
void up_conv_backward_narrow(const float* z, const float* box, const float* out, const float* g, float* dz,
                             float* dbox, float* db, const UpConvShape& s, bool has_slope, float slope, float* gv) {
  v16 Wm[M], dW[M];  // [m], lanes over i
  for (int m = 0; m < M; ++m) {
    Wm[m] = gather16([&](int i) { return box[i * M + m]; });
    dW[m] = v16{};
  }
  double dbacc = 0.0;
  for (long n = 0; n < s.n; ++n) {
    const float* gn = g + n * s.l;
    const float* on = out + n * s.l;
    float rowsum = 0.0f;
    for (long t = 0; t < s.l; ++t) {
      const float v = has_slope && !(on[t] > 0.0f) ? gn[t] * slope : gn[t];
      gv[t] = v;
      rowsum += v;
    }
    dbacc += rowsum;
    for (long j = 0; j < s.j; ++j) {
      const v16 zj = vload(z + (n * s.j + j) * 16);
      v16 a0{}, a1{};
      for (int m = 0; m < M; ++m) {
        const float gm = gv[j * S + m];
        (m & 1 ? a1 : a0) += gm * Wm[m];
        dW[m] += gm * zj;
      }
      if (dz) vstore(dz + (n * s.j + j) * 16, a0 + a1);
    }
  }
  for (int m = 0; m < M; ++m) scatter16(dW[m], [&](int i) -> float& { return dbox[i * M + m]; });
  db[0] = float(dbacc);
}

#undef GC_FAST

}  // namespace

// The explicit-vector kernels, and batch norm as the generic loops at 16 channels compiled for this
// instruction set: memory-bound, and the compiler's vectorised loops measured as fast as explicit
// vectors (bench_train_kernels; docs/model.md).
const FastKernels& kernels() {
  static const FastKernels table{
      conv_pool_forward<5, 6, 1>,
      conv_pool_forward<5, 5, 16>,
      conv_pool_backward_narrow<5, 6>,
      conv_pool_backward_wide<5, 5>,
      [](const float* x, const float* ga, const float* be, float* y, double* m, double* is, long r, double e) {
        batch_norm_forward<float, 16>(x, ga, be, y, m, is, r, 16, e);
      },
      [](const float* x, const float* g, const float* ga, const double* m, const double* is, float* dx, float* dg,
         float* db, long r) { batch_norm_backward<float, 16>(x, g, ga, m, is, dx, dg, db, r, 16); },
      up_conv_forward_wide<5, 9>,
      up_conv_forward_narrow<5, 10>,
      up_conv_backward_wide<5, 9>,
      up_conv_backward_narrow<5, 10>,
  };
  return table;
}

}  // namespace gaitcast::train_kernels::GC_TK_ISA
