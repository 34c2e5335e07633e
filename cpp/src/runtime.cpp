#include "gaitcast/runtime.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include <time.h>

namespace gaitcast {

namespace {
std::int64_t ns_between(Runtime::Clock::time_point a, Runtime::Clock::time_point b) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(b - a).count();
}

std::int64_t thread_cpu_ns() {
  timespec ts{};
  ::clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

std::size_t find_output(const ort::Session& s, const BundleModel& m, const std::string& name, std::size_t size) {
  for (std::size_t i = 0; i < s.output_count(); ++i) {
    if (s.output_name(i) != name) continue;
    if (s.output_size(i) != size)
      throw BundleError("bundle model '" + m.file + "': output '" + name + "' has " + std::to_string(s.output_size(i)) +
                        " values, expected " + std::to_string(size));
    return i;
  }
  throw BundleError("bundle model '" + m.file + "': has no output named '" + name + "'");
}

std::unique_ptr<ort::Session> open_session(const std::shared_ptr<ort::Library>& lib, const BundleModel& m, int C, int L,
                                           const ort::SessionConfig& cfg) {
  std::unique_ptr<ort::Session> s;
  ort::SessionConfig c = cfg;
  c.prepack_weights = cfg.prepack_weights && m.prepack_weights;  // the bundle knows what its model runs fastest with
  try {
    s = std::make_unique<ort::Session>(lib, m.path, std::vector<std::vector<int64_t>>{{1, C, L}}, c);
  } catch (const std::exception& e) {
    throw BundleError("bundle model '" + m.file + "' cannot be loaded for input (1, " + std::to_string(C) + ", " +
                      std::to_string(L) + "): " + e.what());
  }
  if (s->input_count() != 1 || s->input_name(0) != m.input)
    throw BundleError("bundle model '" + m.file + "': expected one input named '" + m.input + "'");
  return s;
}
}  // namespace

void StageHistograms::record(const StageTimes& t) {
  filter.record(t.filter_ns);
  timing.record(t.timing_ns);
  masking.record(t.masking_ns);
  model.record(t.model_ns);
  safety.record(t.safety_ns);
  total.record(t.total_ns);
  cpu.record(t.cpu_ns);
}

void StageHistograms::reset() {
  filter.reset(); timing.reset(); masking.reset(); model.reset(); safety.reset(); total.reset(); cpu.reset();
}

Runtime::Runtime(Bundle bundle, std::shared_ptr<ort::Library> lib, const ort::SessionConfig& cfg)
    : bundle_(std::move(bundle)),
      C_(bundle_.channel_count()),
      L_(bundle_.window_length),
      S_(bundle_.stride),
      pre_(bundle_.sos, C_, bundle_.mean, bundle_.std),
      quality_(C_, bundle_.quality),
      ring_(C_, L_),
      safety_(bundle_.safety, static_cast<double>(bundle_.stride) / bundle_.fs_hz),
      scratch_(EmgPreprocessor::kChunk * static_cast<std::size_t>(C_)),
      window_buf_(static_cast<std::size_t>(C_) * L_),
      slice_buf_(static_cast<std::size_t>(C_) * L_),
      next_boundary_(static_cast<std::uint64_t>(L_ - 1)) {
  if (!lib) throw std::invalid_argument("Runtime: no ONNX Runtime library");
  if (bundle_.activation_filter) mask_.emplace(bundle_.mask, bundle_.mask_bins, C_);
  if (bundle_.has_timing) {
    timing_ = open_session(lib, bundle_.timing, C_, L_, cfg);
    phase_out_ = find_output(*timing_, bundle_.timing, "phase", 2);
  }
  model_ = open_session(lib, bundle_.model, C_, L_, cfg);
  if (bundle_.decoupled) {
    pattern_out_ = find_output(*model_, bundle_.model, "pattern", 1);
    amplitude_out_ = find_output(*model_, bundle_.model, "amplitude", 2);
  } else {
    angle_out_ = find_output(*model_, bundle_.model, "angle", 1);
  }
}

std::unique_ptr<Runtime> Runtime::open(const std::string& dir, const std::string& ort_library,
                                       const ort::SessionConfig& cfg) {
  Bundle b = load_bundle(dir);  // checked before the library is even loaded
  return std::make_unique<Runtime>(std::move(b), ort::Library::load(ort_library), cfg);
}

void Runtime::reset() {
  pre_.reset();
  quality_.reset();
  ring_.reset();
  safety_.reset();
  samples_seen_ = 0;
  next_boundary_ = static_cast<std::uint64_t>(L_ - 1);
  pending_filter_ns_ = 0;
  pending_filter_cpu_ns_ = 0;
  counters_ = {};
  hist_.reset();
}

std::size_t Runtime::process(const float* rows, std::size_t n, std::vector<Prediction>& out, const BlockMeta& meta) {
  out.clear();
  if (meta.first_counter || meta.first_time_s) quality_.continuity(n, meta.first_counter, meta.first_time_s);
  std::size_t pos = 0;
  while (pos < n) {
    // Up to (and including) the next boundary sample, at most one scratch chunk.
    const std::uint64_t to_boundary = next_boundary_ - samples_seen_ + 1;
    const std::size_t m = static_cast<std::size_t>(
        std::min<std::uint64_t>({static_cast<std::uint64_t>(n - pos), to_boundary, EmgPreprocessor::kChunk}));
    const auto t0 = Clock::now();
    const std::int64_t c0 = thread_cpu_ns();
    const float* src = rows + pos * static_cast<std::size_t>(C_);
    quality_.scan(src, m);
    pre_.process(src, scratch_.data(), m);
    ring_.push(scratch_.data(), m);
    pending_filter_ns_ += ns_between(t0, Clock::now());
    pending_filter_cpu_ns_ += thread_cpu_ns() - c0;
    samples_seen_ += m;
    pos += m;
    if (samples_seen_ == next_boundary_ + 1) {
      out.emplace_back();
      predict(out.back());
      next_boundary_ += static_cast<std::uint64_t>(S_);
    }
  }
  counters_.samples = samples_seen_;
  return out.size();
}

void Runtime::predict(Prediction& p) {
  constexpr float nan = std::numeric_limits<float>::quiet_NaN();
  const std::size_t n = static_cast<std::size_t>(C_) * L_;
  p.sample_index = static_cast<std::int64_t>(next_boundary_);
  p.times.filter_ns = pending_filter_ns_;
  pending_filter_ns_ = 0;
  const std::int64_t cpu0 = thread_cpu_ns();

  auto t = Clock::now();
  ring_.copy_window(window_buf_.data());
  p.phase_start = p.phase_end = nan;
  if (timing_) {
    std::copy(window_buf_.begin(), window_buf_.end(), timing_->input(0));
    timing_->run();
    p.phase_start = timing_->output(phase_out_)[0];
    p.phase_end = timing_->output(phase_out_)[1];
  }
  auto t1 = Clock::now();
  p.times.timing_ns = ns_between(t, t1);

  float* model_in = model_->input(0);
  if (mask_) {
    // A non-finite phase would poison the slice: cut the whole cycle instead (flagged via the output).
    const double ps = std::isfinite(p.phase_start) ? p.phase_start : 0.0;
    const double pe = std::isfinite(p.phase_end) ? p.phase_end : 0.0;
    mask_->slice_channels_first(ps, pe, L_, slice_buf_.data());
    activation_filter(window_buf_.data(), slice_buf_.data(), n, model_in);
  } else {
    std::copy(window_buf_.begin(), window_buf_.end(), model_in);
  }
  auto t2 = Clock::now();
  p.times.masking_ns = ns_between(t1, t2);

  model_->run();
  auto t3 = Clock::now();
  p.times.model_ns = ns_between(t2, t3);

  double angle;
  if (bundle_.decoupled) {
    p.pattern = model_->output(pattern_out_)[0];
    p.mu = model_->output(amplitude_out_)[0];
    p.sigma = model_->output(amplitude_out_)[1];
    angle = static_cast<double>(p.mu) * p.pattern + p.sigma;
  } else {
    p.pattern = p.mu = p.sigma = nan;
    angle = model_->output(angle_out_)[0];
  }
  angle = bundle_.angle_scale * angle + bundle_.angle_offset;
  if (timing_ && !(std::isfinite(p.phase_start) && std::isfinite(p.phase_end))) angle = std::nan("");
  p.raw_angle_deg = static_cast<float>(angle);
  p.flags = quality_.take_flags();
  const bool hold = quality_.clean_run() < static_cast<std::uint64_t>(L_);
  p.angle_deg = safety_.apply(angle, hold, p.flags);
  auto t4 = Clock::now();
  p.times.safety_ns = ns_between(t3, t4);
  p.times.total_ns = p.times.filter_ns + p.times.timing_ns + p.times.masking_ns + p.times.model_ns + p.times.safety_ns;
  p.times.cpu_ns = pending_filter_cpu_ns_ + (thread_cpu_ns() - cpu0);
  pending_filter_cpu_ns_ = 0;

  ++counters_.predictions;
  if (p.flags & flags::kHeld) ++counters_.held;
  if (p.flags & flags::kClamped) ++counters_.clamped;
  if (p.flags & flags::kRateLimited) ++counters_.rate_limited;
  if (p.flags & flags::kNonFiniteOutput) ++counters_.nonfinite_outputs;
  hist_.record(p.times);
}

std::string compiled_isa() {
  std::string isa;
#if defined(__x86_64__)
  isa = "x86-64";
#if defined(__AVX512F__)
  isa += " AVX-512F";
#elif defined(__AVX2__)
  isa += " AVX2";
#elif defined(__AVX__)
  isa += " AVX";
#else
  isa += " baseline (SSE2)";
#endif
#if defined(__FMA__)
  isa += "+FMA";
#endif
#elif defined(__aarch64__)
  isa = "aarch64";
#if defined(__ARM_NEON)
  isa += " NEON";
#endif
#else
  isa = "generic";
#endif
  return isa + " compiled code, no run-time dispatch (filter, window, masking, safety: scalar loops the compiler vectorises)";
}

}  // namespace gaitcast
