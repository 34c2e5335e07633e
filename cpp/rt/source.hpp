// Sample sources: raw sEMG blocks stamped when they reached the host
// (python/gaitcast/online/sources/base.py). read(timeout) returns the next block, or nothing when
// no block came within the timeout (a stall) or the stream ended (`finished` tells which).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace gaitcast::rt {

struct Block {
  std::vector<float> samples;  // rows x C, raw sEMG in the bundle's units
  std::int64_t start_index = 0;
  std::int64_t t_arrival_us = 0;
  // When the block's last sample was captured, on the host clock, where the source stamps samples
  // itself (LSL: its time stamp + lsl_time_correction); 0: unknown (stream time = index / fs).
  std::int64_t t_capture_us = 0;
  std::size_t rows(std::size_t C) const { return samples.size() / C; }
};

class Source {
 public:
  virtual ~Source() = default;
  virtual std::optional<Block> read(double timeout_s) = 0;
  std::string name;
  std::vector<std::string> channels;  // names; a raw stream without names has "" entries
  double fs_hz = 0;
  double speed = 1.0;                 // replay faster than real time runs the loop faster too
  bool finished = false;
  std::string end_reason;             // why it finished, where not just the end ("source lost")
  // The recorded knee angle at stream time t (s), where the source knows it (replay).
  virtual std::optional<double> true_angle_at(double /*t_s*/) const { return std::nullopt; }
  // What the source knows about itself for session.json ("source"), e.g. LSL's clocks; null: nothing.
  virtual nlohmann::json info() const { return nullptr; }
};

// Refuses a source whose channel count, names/order or rate differ from the bundle's
// (python check_against_bundle). Throws std::runtime_error naming the problem and the fix.
void check_against_bundle(const Source& s, const std::vector<std::string>& channels, double fs_hz);

}  // namespace gaitcast::rt
