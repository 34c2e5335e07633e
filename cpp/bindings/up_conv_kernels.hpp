// Training kernels for the activation decoder: nearest upsampling by S + transposed conv (kernel K),
// written as one stride-S transposed conv with the box-summed kernel `box` (F_in, F_out, M = S + K - 1),
// + bias + LeakyReLU, channels-last. The caller builds `box` (differentiably) from the weight.
//   out[n, S*j + m, o] += z[n, j, i] * box[i, o, m],  out length L = (J - 1) * S + M.
// Generic loops for any shape (float or double); AVX-512 fast paths for the two Table I layers in
// float32 (16 -> 16 filters, and 16 -> 1) follow.
#pragma once

#include <cstddef>
#include <cstring>
#include <vector>

#include "conv_pool_kernels.hpp"  // v16 helpers (conv_pool_fast.hpp)

namespace gaitcast::train {

struct UpConvShape {
  long n, j, l;  // rows, input length, output length
  int fi, fo, m, s;
};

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
  std::vector<T> gv(static_cast<std::size_t>(s.l) * s.fo);
  std::vector<T> dboxa(static_cast<std::size_t>(s.fi) * s.fo * s.m, T(0)), dba(s.fo, T(0));
  for (long n = 0; n < s.n; ++n) {
    const std::size_t row = static_cast<std::size_t>(n) * s.l * s.fo;
    for (std::size_t t = 0; t < gv.size(); ++t) {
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
  std::memcpy(dbox, dboxa.data(), sizeof(T) * dboxa.size());
  std::memcpy(db, dba.data(), sizeof(T) * dba.size());
}

#define GC_FAST __attribute__((target("avx512f,avx512vl,avx512bw,avx512dq,avx2,fma"), always_inline)) inline

GC_FAST v16 leaky(v16 y, bool has_slope, float slope) { return has_slope ? (y > v16{} ? y : y * slope) : y; }

// 16 -> 16 filters, vectorised over the output filters; positions finish in order (carry as in
// conv_pool_backward_narrow_fast), so each output row is written once.
template <int S, int M>
GC_FAST void up_conv_forward_wide(const float* z, const float* box, const float* bias, float* out,
                                  const UpConvShape& s, bool has_slope, float slope) {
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
GC_FAST void up_conv_backward_wide(const float* z, const float* box, const float* out, const float* g, float* dz,
                                   float* dbox, float* db, const UpConvShape& s, bool has_slope, float slope) {
  v16 Wo[M][16], dW[M][16];  // Wo: [m][o], lanes over i; dW: [m][i], lanes over o
  for (int m = 0; m < M; ++m)
    for (int o = 0; o < 16; ++o) {
      Wo[m][o] = gather16([&](int i) { return box[(i * 16 + o) * M + m]; });
      dW[m][o] = v16{};
    }
  v16 dB{};
  std::vector<float> gvb(static_cast<std::size_t>(s.l) * 16);
  float* gv = gvb.data();
  for (long n = 0; n < s.n; ++n) {
    const float* zn = z + n * s.j * 16;
    const std::size_t row = static_cast<std::size_t>(n) * s.l * 16;
    for (long t = 0; t < s.l; ++t) {
      v16 v = vload(g + row + t * 16);
      if (has_slope) v = vload(out + row + t * 16) > v16{} ? v : v * slope;
      vstore(gv + t * 16, v);
      dB += v;
    }
    for (long j = 0; j < s.j; ++j) {
      const float* gj = gv + j * S * 16;
      v16 acc[4] = {v16{}, v16{}, v16{}, v16{}};  // independent chains
      for (int m = 0; m < M; ++m) {
        const v16 gm = vload(gj + m * 16);
        for (int o = 0; o < 16; ++o) acc[o & 3] += gm[o] * Wo[m][o];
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
GC_FAST void up_conv_forward_narrow(const float* z, const float* box, const float* bias, float* out,
                                    const UpConvShape& s, bool has_slope, float slope) {
  static_assert(M <= 16, "kernel taps must fit one vector");
  v16 W[16];  // [i], lanes over m (zero past M)
  for (int i = 0; i < 16; ++i) W[i] = gather16([&](int m) { return m < M ? box[i * M + m] : 0.0f; });
  std::vector<float> rowb(static_cast<std::size_t>(s.l) + 16);
  float* row = rowb.data();
  const float b = bias[0];
  for (long n = 0; n < s.n; ++n) {
    const float* zn = z + n * s.j * 16;
    std::memset(row, 0, sizeof(float) * rowb.size());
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
GC_FAST void up_conv_backward_narrow(const float* z, const float* box, const float* out, const float* g, float* dz,
                                     float* dbox, float* db, const UpConvShape& s, bool has_slope, float slope) {
  v16 Wm[M], dW[M];  // [m], lanes over i
  for (int m = 0; m < M; ++m) {
    Wm[m] = gather16([&](int i) { return box[i * M + m]; });
    dW[m] = v16{};
  }
  std::vector<float> gvb(static_cast<std::size_t>(s.l));
  float* gv = gvb.data();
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

}  // namespace gaitcast::train
