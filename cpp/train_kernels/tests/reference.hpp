// Plain scalar reference for the training kernels: the definitions written as directly as possible,
// in double, with no blocking, layout changes or vectorisation. The tests compare every path with it.
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

namespace gaitcast::train_kernels::reference {

using Vec = std::vector<double>;

inline double leaky(double y, bool hs, double sl) { return hs && !(y > 0) ? y * sl : y; }

// x (N, T, Fi), w (Fo, Fi, K): out, phase (N, J, Fo); `top2` the gap between the best and the
// second best pre-pool value (phases may differ from float paths only where it is tiny).
struct ConvPoolOut {
  Vec out, top2;
  std::vector<int> phase;
};
inline ConvPoolOut conv_pool_forward(const Vec& x, const Vec& w, const Vec& b, long N, long T, long J, int Fi, int Fo,
                                     int K, int P, bool hs, double sl) {
  ConvPoolOut r{Vec(N * J * Fo), Vec(N * J * Fo), std::vector<int>(N * J * Fo)};
  for (long n = 0; n < N; ++n)
    for (long j = 0; j < J; ++j)
      for (int o = 0; o < Fo; ++o) {
        double best = 0, second = -INFINITY;
        int arg = 0;
        for (int p = 0; p < P; ++p) {
          double z = 0;
          for (int k = 0; k < K; ++k)
            for (int i = 0; i < Fi; ++i) z += x[(n * T + j * P + p + k) * Fi + i] * w[(o * Fi + i) * K + k];
          if (p == 0 || z > best || std::isnan(z)) {
            if (p > 0) second = best;
            best = z;
            arg = p;
          } else if (z > second) {
            second = z;
          }
        }
        const long at = (n * J + j) * Fo + o;
        r.out[at] = leaky(best + b[o], hs, sl);
        r.top2[at] = best - second;
        r.phase[at] = arg;
      }
  return r;
}

struct ConvPoolGrad {
  Vec dx, dw, db;
};
inline ConvPoolGrad conv_pool_backward(const Vec& x, const Vec& w, const Vec& out, const std::vector<int>& phase,
                                       const Vec& g, long N, long T, long J, int Fi, int Fo, int K, int P, bool hs,
                                       double sl) {
  ConvPoolGrad r{Vec(N * T * Fi, 0.0), Vec(Fo * Fi * K, 0.0), Vec(Fo, 0.0)};
  for (long n = 0; n < N; ++n)
    for (long j = 0; j < J; ++j)
      for (int o = 0; o < Fo; ++o) {
        const long at = (n * J + j) * Fo + o;
        const double gv = hs && !(out[at] > 0) ? g[at] * sl : g[at];
        r.db[o] += gv;
        const long t0 = j * P + phase[at];  // the pre-pool position that won
        for (int k = 0; k < K; ++k)
          for (int i = 0; i < Fi; ++i) {
            r.dw[(o * Fi + i) * K + k] += gv * x[(n * T + t0 + k) * Fi + i];
            r.dx[(n * T + t0 + k) * Fi + i] += gv * w[(o * Fi + i) * K + k];
          }
      }
  return r;
}

// Batch norm over the rows of (R, C), biased variance.
struct BatchNormOut {
  Vec y, mean, invstd;
};
inline BatchNormOut batch_norm_forward(const Vec& x, const Vec& gamma, const Vec& beta, long R, int C, double eps) {
  BatchNormOut r{Vec(R * C), Vec(C, 0.0), Vec(C, 0.0)};
  for (int c = 0; c < C; ++c) {
    double m = 0, v = 0;
    for (long i = 0; i < R; ++i) m += x[i * C + c];
    m /= double(R);
    for (long i = 0; i < R; ++i) v += (x[i * C + c] - m) * (x[i * C + c] - m);
    v /= double(R);
    r.mean[c] = m;
    r.invstd[c] = 1.0 / std::sqrt(v + eps);
    for (long i = 0; i < R; ++i) r.y[i * C + c] = (x[i * C + c] - m) * r.invstd[c] * gamma[c] + beta[c];
  }
  return r;
}
struct BatchNormGrad {
  Vec dx, dgamma, dbeta;
};
inline BatchNormGrad batch_norm_backward(const Vec& x, const Vec& g, const Vec& gamma, const Vec& mean,
                                         const Vec& invstd, long R, int C) {
  BatchNormGrad r{Vec(R * C), Vec(C, 0.0), Vec(C, 0.0)};
  for (int c = 0; c < C; ++c) {
    double sg = 0, sgx = 0;
    for (long i = 0; i < R; ++i) {
      const double xh = (x[i * C + c] - mean[c]) * invstd[c];
      sg += g[i * C + c];
      sgx += g[i * C + c] * xh;
    }
    r.dbeta[c] = sg;
    r.dgamma[c] = sgx;
    for (long i = 0; i < R; ++i) {
      const double xh = (x[i * C + c] - mean[c]) * invstd[c];
      r.dx[i * C + c] = gamma[c] * invstd[c] * (g[i * C + c] - sg / double(R) - xh * sgx / double(R));
    }
  }
  return r;
}

// Stride-S transposed conv: z (N, J, Fi), box (Fi, Fo, M) -> out (N, L, Fo), L = (J - 1) * S + M.
inline Vec up_conv_forward(const Vec& z, const Vec& box, const Vec& b, long N, long J, int Fi, int Fo, int M, int S,
                           bool hs, double sl) {
  const long L = (J - 1) * S + M;
  Vec pre(N * L * Fo, 0.0);
  for (long n = 0; n < N; ++n)
    for (long j = 0; j < J; ++j)
      for (int i = 0; i < Fi; ++i)
        for (int o = 0; o < Fo; ++o)
          for (int m = 0; m < M; ++m)
            pre[(n * L + j * S + m) * Fo + o] += z[(n * J + j) * Fi + i] * box[(i * Fo + o) * M + m];
  for (long t = 0; t < N * L; ++t)
    for (int o = 0; o < Fo; ++o) pre[t * Fo + o] = leaky(pre[t * Fo + o] + b[o], hs, sl);
  return pre;
}
struct UpConvGrad {
  Vec dz, dbox, db;
};
inline UpConvGrad up_conv_backward(const Vec& z, const Vec& box, const Vec& out, const Vec& g, long N, long J, int Fi,
                                   int Fo, int M, int S, bool hs, double sl) {
  const long L = (J - 1) * S + M;
  UpConvGrad r{Vec(N * J * Fi, 0.0), Vec(Fi * Fo * M, 0.0), Vec(Fo, 0.0)};
  Vec gv(N * L * Fo);
  for (long t = 0; t < N * L * Fo; ++t) {
    gv[t] = hs && !(out[t] > 0) ? g[t] * sl : g[t];
    r.db[t % Fo] += gv[t];
  }
  for (long n = 0; n < N; ++n)
    for (long j = 0; j < J; ++j)
      for (int i = 0; i < Fi; ++i)
        for (int o = 0; o < Fo; ++o)
          for (int m = 0; m < M; ++m) {
            const double gm = gv[(n * L + j * S + m) * Fo + o];
            r.dz[(n * J + j) * Fi + i] += gm * box[(i * Fo + o) * M + m];
            r.dbox[(i * Fo + o) * M + m] += gm * z[(n * J + j) * Fi + i];
          }
  return r;
}

}  // namespace gaitcast::train_kernels::reference
