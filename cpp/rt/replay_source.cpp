#include "replay_source.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "clock.hpp"

namespace gaitcast::rt {

void check_against_bundle(const Source& s, const std::vector<std::string>& want, double fs) {
  auto list = [](const std::vector<std::string>& v) {
    std::string o = "[";
    for (std::size_t i = 0; i < v.size(); ++i) o += (i ? ", '" : "'") + v[i] + "'";
    return o + "]";
  };
  if (s.channels.size() != want.size())
    throw std::runtime_error(s.name + ": " + std::to_string(s.channels.size()) + " channels but the bundle expects " +
                             std::to_string(want.size()) + " " + list(want) +
                             "; stream the muscles the model was trained on");
  bool named = std::all_of(s.channels.begin(), s.channels.end(), [](const std::string& c) { return !c.empty(); });
  if (named && s.channels != want)
    throw std::runtime_error(s.name + ": channels " + list(s.channels) + " do not match the bundle's " + list(want) +
                             " (names and order must agree); reorder or rename the stream");
  if (std::fabs(s.fs_hz - fs) > 1e-6 * fs)
    throw std::runtime_error(s.name + ": sampling rate " + std::to_string(s.fs_hz) + " Hz but the bundle expects " +
                             std::to_string(fs) + " Hz; resample the stream or use a bundle trained at this rate");
}

ReplaySource::ReplaySource(Recording rec, const ReplayOptions& opt) : rec_(std::move(rec)), opt_(opt) {
  if (!(opt.speed > 0) || std::isinf(opt.speed))
    throw std::runtime_error("replay: speed must be finite and > 0 (1 = real time), got " + std::to_string(opt.speed));
  if (!(opt.block_ms > 0)) throw std::runtime_error("replay: block_ms must be > 0");
  name = "replay:" + rec_.path;
  channels = rec_.channels;
  fs_hz = rec_.fs_hz;
  speed = opt.speed;
  block_ = std::max<std::size_t>(1, static_cast<std::size_t>(std::lround(opt.block_ms * fs_hz / 1000.0)));
  const std::size_t n = rec_.rows();
  i0_ = static_cast<std::size_t>(std::lround(std::max(0.0, opt.start_s) * fs_hz));
  i1_ = opt.duration_s < 0 ? n : std::min(n, i0_ + static_cast<std::size_t>(std::lround(opt.duration_s * fs_hz)));
  if (i0_ >= n || i1_ - i0_ < block_)
    throw std::runtime_error("replay: the chosen span of " + rec_.path + " is empty; check start= and duration=");
}

std::int64_t ReplaySource::due_us(std::size_t end_sample) const {
  double t = static_cast<double>(end_sample) / fs_hz;
  if (opt_.stall_at_s >= 0 && opt_.stall_at_s <= t && t < opt_.stall_at_s + opt_.stall_s)
    t = opt_.stall_at_s + opt_.stall_s;  // held back until the stall ends
  return t0_us_ + std::llround(t / speed * 1e6);
}

std::optional<Block> ReplaySource::read(double timeout_s) {
  const std::size_t n = i1_ - i0_;
  if (next_ >= n) {
    finished = true;
    return std::nullopt;
  }
  if (t0_us_ < 0) t0_us_ = now_us();
  const std::size_t end = std::min(n, next_ + block_);
  const std::int64_t due = due_us(end), limit = now_us() + static_cast<std::int64_t>(timeout_s * 1e6);
  if (due > limit) {
    sleep_until_us(limit);
    return std::nullopt;
  }
  sleep_until_us(due);
  Block b;
  b.t_arrival_us = now_us();
  b.start_index = static_cast<std::int64_t>(next_);
  const std::size_t C = channels.size();
  b.samples.assign(rec_.emg.begin() + static_cast<long>((i0_ + next_) * C),
                   rec_.emg.begin() + static_cast<long>((i0_ + end) * C));
  if (opt_.nan_at_s >= 0) {
    const long a = std::max<long>(0, std::lround(opt_.nan_at_s * fs_hz) - static_cast<long>(next_));
    const long e = std::min<long>(static_cast<long>(end - next_),
                                  std::lround((opt_.nan_at_s + opt_.nan_s) * fs_hz) - static_cast<long>(next_));
    for (long k = a; k < e; ++k) b.samples[static_cast<std::size_t>(k) * C] = std::nanf("");
  }
  next_ = end;
  return b;
}

std::optional<double> ReplaySource::true_angle_at(double t_s) const {
  const auto& a = rec_.knee_deg;
  if (a.empty()) return std::nullopt;
  const double i = t_s * fs_hz + static_cast<double>(i0_);
  if (!(i >= static_cast<double>(i0_) && i <= static_cast<double>(a.size() - 1))) return std::nullopt;
  const std::size_t j = static_cast<std::size_t>(i);
  const double f = i - static_cast<double>(j);
  const double v = (f == 0 || j + 1 >= a.size()) ? a[j] : a[j] * (1 - f) + a[j + 1] * f;
  if (std::isnan(v)) return std::nullopt;
  return v;
}

}  // namespace gaitcast::rt
