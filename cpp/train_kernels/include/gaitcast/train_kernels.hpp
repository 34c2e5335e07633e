// gaitcast_train_kernels: the fused training kernels of the fast layers (python/gaitcast/training/
// models/layers.py) on C-contiguous, channels-last buffers that the caller allocates.
//
//   conv_pool   temporal conv (no padding) + max-pool (kernel = stride) + bias + LeakyReLU
//   batch_norm  training-mode batch norm over the rows of (rows, C)
//   up_conv     stride-S transposed conv with a box-summed kernel + bias + LeakyReLU
//
// Each has a generic loop for any shape (float and double) and vectorised float32 paths for the
// Table I shapes (16 filters / channels), compiled three times: AVX-512, AVX2+FMA and a portable
// build at the target's baseline (SSE2 on x86-64, NEON on aarch64). The path is picked once per
// process from the CPU (cpuid), or forced by GAITCAST_TRAIN_KERNELS=avx512|avx2|portable|auto.
// Shapes that have no vectorised path always run the generic loops. Single-threaded, deterministic.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace gaitcast::train_kernels {

enum class Path { generic, portable, avx2, avx512 };

const char* path_name(Path p);
// "generic", "portable", "avx2", "avx512"; anything else throws std::invalid_argument listing them.
Path path_from_name(const std::string& name);
// Compiled in and runnable on this CPU (generic and portable always are).
bool path_supported(Path p);
// The vectorised paths this CPU can run, fastest first (always ends with portable).
std::vector<Path> supported_paths();
// The fastest supported path.
Path best_path();
// The path for `GAITCAST_TRAIN_KERNELS` (null or "auto" = best_path()); throws std::runtime_error
// naming the CPU's missing features when the forced path cannot run here, std::invalid_argument
// for an unknown value.
Path path_from_env(const char* value);
// The process's path: path_from_env(getenv("GAITCAST_TRAIN_KERNELS")) on first use, then cached.
Path active_path();
// The CPU model (/proc/cpuinfo "model name", or the architecture where it is missing).
std::string cpu_model();

constexpr int kMaxPool = 16;
constexpr int kMaxKernel = 32;
constexpr int kMaxFeatures = 64;
constexpr int kMaxChannels = 1024;

struct ConvPoolShape {
  long n, t, j;  // rows, input length, pooled output length
  int fi, fo, k, p;
};
// Checks the limits (pool 1-16, kernel 1-32, features <= 64, (J - 1) * P + P + K - 1 <= T);
// throws std::invalid_argument naming the violated one.
ConvPoolShape conv_pool_shape(long n, long t, long j, int fi, int fo, int k, int p);

// out[n, j, o] = act(max_r sum_{k,i} x[n, P*j + r + k, i] * w[o, i, k] + bias[o]),
// arg[n, j, o] = the first r reaching the max (NaN propagates, as torch's max_pool does).
// x (N, T, F_in), w (F_out, F_in, K), bias (F_out), out and arg (N, J, F_out).
void conv_pool_forward(const float* x, const float* w, const float* bias, float* out, std::uint8_t* arg,
                       const ConvPoolShape& s, bool has_slope, float slope, Path path);
void conv_pool_forward(const double* x, const double* w, const double* bias, double* out, std::uint8_t* arg,
                       const ConvPoolShape& s, bool has_slope, double slope, Path path);
// Given g = dL/dout: dx (may be null; every position written, zero where no window reaches), dw, db
// are overwritten. LeakyReLU's branch is read from the sign of `out`.
void conv_pool_backward(const float* x, const float* w, const float* out, const std::uint8_t* arg, const float* g,
                        float* dx, float* dw, float* db, const ConvPoolShape& s, bool has_slope, float slope,
                        Path path);
void conv_pool_backward(const double* x, const double* w, const double* out, const std::uint8_t* arg,
                        const double* g, double* dx, double* dw, double* db, const ConvPoolShape& s, bool has_slope,
                        double slope, Path path);

// y = (x - mean) * invstd * gamma + beta over the rows of x (rows, c) with the batch's mean and
// biased variance (double accumulators, shifted by the first row); writes mean and invstd.
// Throws std::invalid_argument unless rows >= 1 and 1 <= c <= 1024.
void batch_norm_forward(const float* x, const float* gamma, const float* beta, float* y, double* mean,
                        double* invstd, long rows, int c, double eps, Path path);
void batch_norm_forward(const double* x, const double* gamma, const double* beta, double* y, double* mean,
                        double* invstd, long rows, int c, double eps, Path path);
// dx (may be null) = gamma * invstd * (g - mean(g) - xhat * mean(g * xhat)), dgamma = sum(g * xhat),
// dbeta = sum(g).
void batch_norm_backward(const float* x, const float* g, const float* gamma, const double* mean,
                         const double* invstd, float* dx, float* dgamma, float* dbeta, long rows, int c, Path path);
void batch_norm_backward(const double* x, const double* g, const double* gamma, const double* mean,
                         const double* invstd, double* dx, double* dgamma, double* dbeta, long rows, int c,
                         Path path);

struct UpConvShape {
  long n, j, l;  // rows, input length, output length (J - 1) * S + M
  int fi, fo, m, s;
};
// Checks stride >= 1, M >= stride, J >= 1, features 1-64; throws std::invalid_argument.
UpConvShape up_conv_shape(long n, long j, int fi, int fo, int m, int stride);

// out[n, S*j + m, o] = act(sum_i z[n, j, i] * box[i, o, m] + bias[o]) summed over overlapping j;
// z (N, J, F_in), box (F_in, F_out, M), out (N, L, F_out).
void up_conv_forward(const float* z, const float* box, const float* bias, float* out, const UpConvShape& s,
                     bool has_slope, float slope, Path path);
void up_conv_forward(const double* z, const double* box, const double* bias, double* out, const UpConvShape& s,
                     bool has_slope, double slope, Path path);
// dz (may be null), dbox and db are overwritten; LeakyReLU's branch from the sign of `out`.
void up_conv_backward(const float* z, const float* box, const float* out, const float* g, float* dz, float* dbox,
                      float* db, const UpConvShape& s, bool has_slope, float slope, Path path);
void up_conv_backward(const double* z, const double* box, const double* out, const double* g, double* dz,
                      double* dbox, double* db, const UpConvShape& s, bool has_slope, double slope, Path path);

}  // namespace gaitcast::train_kernels
