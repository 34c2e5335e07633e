#include "lsl_source.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>

#include "clock.hpp"

namespace gaitcast::rt {
namespace {

std::string trimmed_upper(const char* s) {
  std::string v = s ? s : "";
  const auto a = v.find_first_not_of(" \t\r\n"), b = v.find_last_not_of(" \t\r\n");
  v = a == std::string::npos ? "" : v.substr(a, b - a + 1);
  for (auto& c : v) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return v;
}

// An RAII owner of one lsl_streaminfo.
struct InfoHandle {
  const LslApi& api;
  void* info;
  ~InfoHandle() {
    if (info) api.destroy_streaminfo(info);
  }
};

double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const std::size_t i = static_cast<std::size_t>(pos);
  const double f = pos - static_cast<double>(i);
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}

}  // namespace

LslSource::LslSource(std::shared_ptr<LslLibrary> lib, const std::string& stream, double timeout_s)
    : lib_(std::move(lib)) {
  const LslApi& a = lib_->api();
  name = "lsl:" + stream;
  void* found[16] = {};
  const std::int32_t n = a.resolve_byprop(found, 16, "name", stream.c_str(), 1, timeout_s);
  for (std::int32_t k = 1; k < n; ++k) a.destroy_streaminfo(found[k]);  // the first one, as gaitcast run
  if (n <= 0) {
    char b[32];
    std::snprintf(b, sizeof b, "%g", timeout_s);
    throw std::runtime_error(name + ": no LSL stream of that name on this machine within " + b +
                             " s; start it (e.g. `gaitcast lsl-replay FILE --name " + stream +
                             "`) or check the name (lsl:NAME?timeout=S waits longer)");
  }
  InfoHandle resolved{a, found[0]};
  // recover = 1: a vanished outlet with the same source_id is reconnected (the stall policy holds,
  // then goes SAFE, meanwhile). 30 s of buffer, as gaitcast run's inlet.
  inlet_ = a.create_inlet(resolved.info, 30, 0, 1);
  if (!inlet_) throw std::runtime_error(name + ": liblsl could not create an inlet for the stream");
  std::int32_t ec = 0;
  InfoHandle full{a, a.get_fullinfo(inlet_, timeout_s, &ec)};
  if (ec != 0 || !full.info)
    throw std::runtime_error(name + ": the stream's description did not come within the timeout (liblsl error " +
                             std::to_string(ec) + "); is its outlet still running?");
  C_ = static_cast<std::size_t>(std::max(0, a.get_channel_count(full.info)));
  fs_hz = a.get_nominal_srate(full.info);
  source_id_ = a.get_source_id(full.info) ? a.get_source_id(full.info) : "";
  hostname_ = a.get_hostname(full.info) ? a.get_hostname(full.info) : "";
  for (void* ch = a.child(a.child(a.get_desc(full.info), "channels"), "channel"); !a.empty(ch);
       ch = a.next_sibling_n(ch, "channel"))
    channels.push_back(trimmed_upper(a.child_value_n(ch, "label")));
  if (channels.size() != C_ || std::any_of(channels.begin(), channels.end(), [](auto& c) { return c.empty(); }))
    throw std::runtime_error(name + ": the stream does not label its " + std::to_string(C_) +
                             " channels in <desc><channels><channel><label>; gaitcast needs muscle codes there to "
                             "check them against the bundle");
  if (!(fs_hz > 0))
    throw std::runtime_error(name + ": irregular-rate stream (nominal_srate 0); sEMG must stream at a fixed rate");
  const int fmt = a.get_channel_format(full.info);
  if (fmt != kLslFloat32 && fmt != kLslDouble64)
    throw std::runtime_error(name + ": channel format " + std::to_string(fmt) +
                             " is not float32 or double64; publish sEMG as floating point");
  format_ = fmt == kLslFloat32 ? "float32" : "double64";
  // Up to 1 s per read; liblsl converts double64 to float on the way in.
  const std::size_t rows = std::max<std::size_t>(1, static_cast<std::size_t>(fs_hz));
  buf_.resize(rows * C_);
  ts_.resize(rows);
  piece_ = std::max<std::size_t>(1, static_cast<std::size_t>(std::lround(fs_hz / 100.0)));
  a.open_stream(inlet_, timeout_s, &ec);
  if (ec != 0)
    throw std::runtime_error(name + ": could not subscribe to the stream (liblsl error " + std::to_string(ec) + ")");
  refresh_clock(timeout_s);
}

LslSource::~LslSource() {
  if (inlet_) {
    lib_->api().close_stream(inlet_);
    lib_->api().destroy_inlet(inlet_);
  }
}

void LslSource::refresh_clock(double timeout_s) {
  const LslApi& a = lib_->api();
  last_refresh_us_ = now_us();
  // lsl_local_clock against CLOCK_MONOTONIC, measured (not assumed equal): the midpoint of a read
  // of ours on either side of one of liblsl's.
  const std::int64_t t0 = now_us();
  const double l = a.local_clock();
  const std::int64_t t1 = now_us();
  lsl_to_host_us_ = (t0 + t1) / 2 - std::llround(l * 1e6);
  std::int32_t ec = 0;
  const double c = a.time_correction(inlet_, timeout_s, &ec);
  if (ec != 0) return;  // no estimate yet (timeout) or reconnecting: keep the last one
  correction_min_s_ = have_correction_ ? std::min(correction_min_s_, c) : c;
  correction_max_s_ = have_correction_ ? std::max(correction_max_s_, c) : c;
  correction_s_ = c;
  have_correction_ = true;
}

std::optional<Block> LslSource::read(double timeout_s) {
  if (!pending_.empty()) {
    Block b = std::move(pending_.front());
    pending_.pop_front();
    return b;
  }
  if (finished) return std::nullopt;
  const LslApi& a = lib_->api();
  std::int32_t ec = 0;
  // liblsl's pull_chunk waits until the buffer is full or the timeout passes: wait for one sample,
  // then take what else is already there without waiting (pylsl's min_samples=1).
  unsigned long got = a.pull_chunk_f(inlet_, buf_.data(), ts_.data(), C_, 1, timeout_s, &ec);
  if (ec == kLslLostError) {
    finished = true;
    end_reason = "source lost";
    return std::nullopt;
  }
  if (got == 0) return std::nullopt;
  const std::size_t rows = ts_.size();
  ec = 0;
  got += a.pull_chunk_f(inlet_, buf_.data() + C_, ts_.data() + 1, (rows - 1) * C_, rows - 1, 0.0, &ec);
  const std::int64_t t_arrival = now_us();
  const std::size_t n = got / C_;
  if (t_arrival - last_refresh_us_ > 2000000) refresh_clock(0.0);
  // Capture times from the first block on, or never: the session's anchor must not mix them with
  // sample counts.
  if (next_index_ == 0) stamp_capture_ = have_correction_;
  // A backlog in one pull goes on in 10 ms blocks, each judged by its own last sample.
  for (std::size_t i = 0; i < n; i += piece_) {
    const std::size_t j = std::min(n, i + piece_);
    Block b;
    b.t_arrival_us = t_arrival;
    b.samples.assign(buf_.begin() + static_cast<long>(i * C_), buf_.begin() + static_cast<long>(j * C_));
    b.start_index = next_index_ + static_cast<std::int64_t>(i);
    if (stamp_capture_ && ts_[j - 1] > 0) {
      const double capture_us = (ts_[j - 1] + correction_s_) * 1e6 + static_cast<double>(lsl_to_host_us_);
      b.t_capture_us = std::llround(capture_us);
      delays_ms_.push_back((static_cast<double>(t_arrival) - capture_us) / 1000.0);
    }
    pending_.push_back(std::move(b));
  }
  next_index_ += static_cast<std::int64_t>(n);
  Block b = std::move(pending_.front());
  pending_.pop_front();
  return b;
}

nlohmann::json LslSource::info() const {
  nlohmann::json j = {{"kind", "lsl"},
                      {"library", lib_->path()},
                      {"library_version", std::to_string(lib_->version() / 100) + "." +
                                              std::to_string(lib_->version() % 100)},
                      {"config", lib_->config()},
                      {"source_id", source_id_},
                      {"hostname", hostname_},
                      {"channel_format", format_},
                      {"samples", next_index_}};
  if (have_correction_)
    j["time_correction_ms"] = {{"last", correction_s_ * 1e3}, {"min", correction_min_s_ * 1e3},
                               {"max", correction_max_s_ * 1e3}};
  if (!delays_ms_.empty())
    j["capture_to_arrival_ms"] = {{"blocks", delays_ms_.size()},
                                  {"p50", percentile(delays_ms_, 0.5)},
                                  {"p99", percentile(delays_ms_, 0.99)},
                                  {"max", *std::max_element(delays_ms_.begin(), delays_ms_.end())}};
  return j;
}

}  // namespace gaitcast::rt
