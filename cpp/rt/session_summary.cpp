// The closing summary of a session: the figures python/gaitcast/online/latency.py computes from the
// same columns (stages, total latency, lead time, missed deadlines), the loop's statistics and the
// counters. `gaitcast report SESSION` recomputes everything from session.csv.
#include <algorithm>
#include <cmath>
#include <limits>

#include "session.hpp"

namespace gaitcast::rt {
namespace {

nlohmann::json stats_of(std::vector<double> v) {
  v.erase(std::remove_if(v.begin(), v.end(), [](double x) { return !std::isfinite(x); }), v.end());
  if (v.empty()) return {{"n", 0}, {"p50", nullptr}, {"p99", nullptr}, {"max", nullptr}, {"mean", nullptr}};
  std::sort(v.begin(), v.end());
  // Observed values: the smallest sample with at least q of the samples at or below it.
  auto q = [&](double p) { return v[static_cast<std::size_t>(std::max(0.0, std::ceil(p * v.size()) - 1))]; };
  double mean = 0;
  for (double x : v) mean += x;
  return {{"n", v.size()}, {"p50", q(0.5)}, {"p99", q(0.99)}, {"max", v.back()}, {"mean", mean / v.size()}};
}

double val(const std::optional<std::int64_t>& x) {
  return x ? static_cast<double>(*x) : std::numeric_limits<double>::quiet_NaN();
}

nlohmann::json hist_ms(const LatencyHistogram& h) {
  return {{"p50", h.percentile_ns(0.5) / 1e6}, {"p99", h.percentile_ns(0.99) / 1e6}, {"max", h.max_ns() / 1e6}};
}

}  // namespace

nlohmann::json Session::summary(const std::string& end_reason) {
  std::vector<double> queue, wait, compute, send, wire, device, total;
  std::int64_t missed = 0;
  bool any_apply = false, any_rx = false, any_reply = false;
  for (const auto& r : rows_) {
    if (r.action == "sent" || r.action == "stale") {
      // Late: not written within one period of its data's arrival (stale ones were never written).
      if (!r.t_written_us || val(r.t_written_us) - val(r.t_arrival_us) > period_us_) ++missed;
    }
    if (r.action != "sent") continue;
    any_apply |= r.t_apply_us.has_value();
    any_rx |= r.t_rx_us.has_value();
    any_reply |= r.t_reply_us.has_value();
    const double c = r.compute_us ? static_cast<double>(*r.compute_us) : 0.0;
    queue.push_back((val(r.t_handover_us) - val(r.t_arrival_us)) / 1000);
    wait.push_back((val(r.t_ready_us) - val(r.t_handover_us) - c) / 1000);
    compute.push_back(val(r.compute_us) / 1000);
    send.push_back((val(r.t_written_us) - val(r.t_ready_us)) / 1000);
    wire.push_back((val(r.t_rx_us) - val(r.t_written_us)) / 1000);
    device.push_back((val(r.t_apply_us) - val(r.t_rx_us)) / 1000);
    const double end = r.t_apply_us ? val(r.t_apply_us) : r.t_rx_us ? val(r.t_rx_us) : val(r.t_reply_us);
    total.push_back((end - val(r.t_arrival_us)) / 1000);
  }
  const LoopStats ls = loop_ ? loop_->stats() : LoopStats{};
  missed += static_cast<std::int64_t>(ls.missed_cycles);
  nlohmann::json t = stats_of(total);
  nlohmann::json counters = nlohmann::json::object();
  for (const auto& [k, v] : counters_) counters[k] = v;
  counters["skipped_boundaries"] = ls.missed_cycles;
  const auto& rc = rt_.counters();
  counters["runtime_samples"] = rc.samples;
  counters["runtime_predictions"] = rc.predictions;
  counters["runtime_held"] = rc.held;
  counters["runtime_clamped"] = rc.clamped;
  counters["runtime_rate_limited"] = rc.rate_limited;
  counters["runtime_nonfinite_outputs"] = rc.nonfinite_outputs;
  counters["link_sent"] = link_.sent;
  counters["link_received"] = link_.received;
  for (const auto& [k, v] : link_.errors) counters["link_error_" + k] = v;
  // Hypervisor steal over the session and per missed deadline (steal.hpp), as gaitcast run.
  nlohmann::json steal = nlohmann::json::object();
  if (steal_) {
    const StealRecording rec = steal_->recording(loop_cpu_ >= 0 && ls.cpu == loop_cpu_);
    const nlohmann::json whole = session_steal(rec);
    for (const auto& [k, v] : whole.items()) counters[k] = v;
    steal = attribute_misses(miss_intervals(rows_, static_cast<double>(period_us_), cfg_.margin_ms * 1000.0,
                                            static_cast<std::int64_t>(ls.missed_cycles)),
                             rec);
  }
  auto n0 = [](const nlohmann::json& j) { return j["n"].get<std::size_t>() == 0; };
  auto get = [](std::map<std::string, std::int64_t>& m, const char* k) { return m.count(k) ? m[k] : 0; };
  nlohmann::json out = {
      {"stages_ms",
       {{"queue", stats_of(queue)},
        {"wait", stats_of(wait)},
        {"compute", stats_of(compute)},
        {"send", stats_of(send)},
        {"wire", stats_of(wire)},
        {"device", stats_of(device)},
        {"total", t}}},
      {"e2e_p50_ms", t["p50"]},
      {"e2e_p99_ms", t["p99"]},
      {"e2e_max_ms", t["max"]},
      {"e2e_ends_at", any_apply ? "apply" : any_rx ? "rx" : any_reply ? "reply" : "none"},
      {"lead_time_ms", n0(t) ? nlohmann::json(nullptr) : nlohmann::json(horizon_ms_ - t["p50"].get<double>())},
      {"lead_time_min_ms", n0(t) ? nlohmann::json(nullptr) : nlohmann::json(horizon_ms_ - t["max"].get<double>())},
      {"missed_deadlines", missed},
      {"horizon_ms", horizon_ms_},
      {"period_ms", period_ms_},
      {"end_reason", end_reason},
      {"targets_sent", get(counters_, "targets_sent")},
      {"targets_held", get(counters_, "targets_held")},
      {"telemetry_received", get(counters_, "telemetry_received")},
      {"stale", get(counters_, "stale")},
      {"not_sent_safe", get(counters_, "not_sent_safe")},
      {"loop",
       {{"realtime", ls.realtime},
        {"policy_priority", ls.policy_priority},
        {"realtime_note", ls.realtime_note},
        {"cpu", ls.cpu},
        {"cycles", ls.cycles},
        {"overruns", ls.overruns},
        {"missed_cycles", ls.missed_cycles},
        {"data_wakeups", ls.data_wakeups},
        {"late_data", ls.late_data},
        {"predictions", ls.predictions},
        {"output_ms", hist_ms(ls.output)},
        {"wake_late_ms", hist_ms(ls.wake_late)}}},
      {"threads", threads_},
      {"counters", counters},
  };
  for (auto& [k, v] : steal.items()) out[k] = v;
  return out;
}

}  // namespace gaitcast::rt
