// A Lab Streaming Layer inlet (python/gaitcast/online/sources/lsl.py without Python): the stream is
// found by name on this machine only (the loopback configuration, lsl_library.hpp), its channel
// labels, count and nominal rate are checked against the bundle before anything is enabled, and
// samples are counted as they arrive (LSL runs over TCP: none are lost in transit).
//
// Timing: t_arrival_us is when a block reached gaitcast-rt, as for every source, so the session
// log's columns mean what they mean in `gaitcast run`. LSL's own time stamps (the outlet's capture
// times, mapped to this host's CLOCK_MONOTONIC with lsl_time_correction and a measured offset to
// lsl_local_clock) give each block's capture time: the session judges lateness (the stale rule)
// against capture time instead of the sample count (session.cpp data_time), and session.json
// reports the capture -> arrival delay ("source" -> "capture_to_arrival_ms"). One pull (up to 1 s: a
// backlog released at once after a stall) is handed on in blocks of at most 10 ms, each stamped by
// its own last sample, so the stale rule judges every stride boundary by its own data's capture
// time, not by the backlog's newest sample (which would let the old boundaries out in a burst).
//
// A stream that vanishes (its outlet closed, its program killed) delivers nothing: the session's
// stall policy applies (HOLD up to 0.5 s, then SAFE), and liblsl reconnects if an outlet with the
// same source_id comes back (recover on); its fresh samples are on time by their capture stamps,
// so the session re-enables at the next clean prediction, as after a stall.
// A stream liblsl cannot recover (no source_id) ends the session ("source lost").
#pragma once

#include <deque>
#include <memory>

#include "lsl_library.hpp"
#include "source.hpp"

namespace gaitcast::rt {

class LslSource : public Source {
 public:
  // Resolves `stream` by name within resolve_timeout_s; throws std::runtime_error naming the fix.
  LslSource(std::shared_ptr<LslLibrary> lib, const std::string& stream, double resolve_timeout_s);
  ~LslSource() override;
  LslSource(const LslSource&) = delete;
  LslSource& operator=(const LslSource&) = delete;
  std::optional<Block> read(double timeout_s) override;
  nlohmann::json info() const override;

 private:
  void refresh_clock(double timeout_s);
  std::shared_ptr<LslLibrary> lib_;
  void* inlet_ = nullptr;
  std::size_t C_ = 0;
  std::vector<float> buf_;
  std::vector<double> ts_;
  std::int64_t next_index_ = 0;
  std::string source_id_, hostname_, format_;
  double correction_s_ = 0, correction_min_s_ = 0, correction_max_s_ = 0;
  bool have_correction_ = false, stamp_capture_ = false;
  std::int64_t lsl_to_host_us_ = 0, last_refresh_us_ = 0;
  std::vector<double> delays_ms_;
  std::size_t piece_ = 1;             // rows per block handed on: 10 ms
  std::deque<Block> pending_;         // the rest of the last pull
};

}  // namespace gaitcast::rt
