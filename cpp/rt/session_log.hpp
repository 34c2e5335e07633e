// The session log (python/gaitcast/online/session_log.py, format gaitcast-session/1): a folder
// with session.csv (one row per target, the same columns and meaning as `gaitcast run`'s) and
// session.json (what ran, events with host times, counters, summary). Rows are flushed at least
// once a second, so a killed session still leaves a readable log.
#pragma once

#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace gaitcast::rt {

// One target. Empty optionals are empty cells.
struct Row {
  std::optional<std::int64_t> seq, sample_index;
  std::optional<double> t_stream_s, angle_deg, pattern, mu, sigma, phase_start, phase_end;
  std::optional<std::int64_t> flags, compute_us;
  std::optional<double> true_deg;
  std::optional<std::int64_t> t_arrival_us, t_handover_us, t_ready_us, t_written_us, t_rx_us, t_apply_us, t_reply_us;
  std::optional<double> measured_deg, measured_vel_dps, torque_nm;
  std::optional<std::int64_t> device_state, device_faults;
  std::string action;
  // Not logged: what the target carried (for matching the device's log).
  std::uint32_t t_emg = 0;
  std::int64_t t_data_us = 0;
};

extern const char* const kSessionColumns[];
extern const std::size_t kSessionColumnCount;

// A float cell as Python's repr(round(x, 6)): the shortest text that reads back as that double.
std::string format_cell(double v);
std::string csv_line(const Row& r);

class SessionLogWriter {
 public:
  // Throws std::runtime_error when the folder cannot be created or written.
  SessionLogWriter(const std::string& folder, nlohmann::json meta);
  ~SessionLogWriter();
  void row(const Row& r);
  void event(const std::string& kind, std::int64_t t_us, nlohmann::json detail);
  void rewrite(const std::vector<Row>& rows);  // once at the end, with the device's apply times
  void flush();
  void close(const nlohmann::json& summary);
  const std::string& folder() const { return folder_; }
  nlohmann::json meta;

 private:
  void write_meta();
  std::string folder_;
  std::FILE* fh_ = nullptr;
  std::int64_t last_flush_us_ = 0;
  bool closed_ = false;
};

}  // namespace gaitcast::rt
