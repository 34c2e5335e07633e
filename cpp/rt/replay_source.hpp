// A recording replayed as an amplifier would deliver it (python .../sources/replay.py): blocks of
// block_ms on absolute deadlines of the monotonic clock, `speed` times real time, with optional
// fault injection (a stall: nothing for a while, then the backlog at once; a NaN burst on channel 0).
#pragma once

#include "recording.hpp"
#include "source.hpp"

namespace gaitcast::rt {

struct ReplayOptions {
  double speed = 1.0, block_ms = 10.0, start_s = 0.0, duration_s = -1.0;  // duration < 0: to the end
  double stall_at_s = -1, stall_s = 0, nan_at_s = -1, nan_s = 0;           // stream seconds
};

class ReplaySource : public Source {
 public:
  ReplaySource(Recording rec, const ReplayOptions& opt);
  std::optional<Block> read(double timeout_s) override;
  std::optional<double> true_angle_at(double t_s) const override;

 private:
  std::int64_t due_us(std::size_t end_sample) const;
  Recording rec_;
  ReplayOptions opt_;
  std::size_t i0_, i1_, block_, next_ = 0;
  std::int64_t t0_us_ = -1;
};

}  // namespace gaitcast::rt
