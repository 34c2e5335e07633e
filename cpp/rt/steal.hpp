// Hypervisor steal over a session and per-miss attribution (python/gaitcast/online/
// steal_attribution.py, the same rules and the same summary fields, so `gaitcast report` reads
// them): /proc/stat's steal column, sampled every 20 ms (steal_sampler.hpp), brackets each missed
// deadline's interval; the steal counted on the loop's CPU and on all CPUs in that bracket tells
// whether the hypervisor took the time. Pure functions here (ctest covers them).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "session_log.hpp"

namespace gaitcast::rt {

struct StealSample {
  std::int64_t t_us;           // CLOCK_MONOTONIC
  std::int64_t total_ticks;    // steal of all CPUs ("cpu" line), in USER_HZ ticks
  std::int64_t loop_ticks;     // steal of the loop's CPU ("cpuN"), or the total's when none
};

// The steal column (the 8th value) of the "cpu" line and of "cpu<loop_cpu>" (loop_cpu < 0: the
// total again) in /proc/stat's text. False when a line or the column is missing.
bool parse_proc_stat_steal(const std::string& text, int loop_cpu, std::int64_t& total, std::int64_t& loop);

struct StealRecording {
  std::vector<StealSample> samples;
  double tick_ms = 10.0;       // 1000 / sysconf(_SC_CLK_TCK)
  double period_ms = 20.0;
  bool loop_known = false;     // the loop ran pinned on the sampled CPU
  nlohmann::json cost = nlohmann::json::object();  // the sampler's own figures ("sampler")
};

// Every missed deadline the summary counts, with its host-time interval (miss_intervals).
struct Miss {
  std::string kind;            // late | stale | skipped
  std::optional<std::int64_t> sample_index;
  double t0_us, t1_us;         // NaN: not placed
  std::optional<double> data_late_ms, compute_ms;
};
std::vector<Miss> miss_intervals(const std::vector<Row>& rows, double period_us, double margin_us,
                                 std::int64_t skipped);

// host_steal_ms / loop_cpu_steal_ms over the whole recording (empty with < 2 samples).
nlohmann::json session_steal(const StealRecording& rec);
// The summary fields: missed_deadlines_during_{steal,host_steal,stall}, _unexplained,
// _steal_unknown and steal_attribution {sampler, misses (first `keep`), misses_left_out}.
nlohmann::json attribute_misses(const std::vector<Miss>& misses, const StealRecording& rec, double slack_us = 20000,
                                double stall_ms = 20.0, std::size_t keep = 200);

}  // namespace gaitcast::rt
