#include "steal.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace gaitcast::rt {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
double r1(double x) { return std::round(x * 10) / 10; }
double r2(double x) { return std::round(x * 100) / 100; }
double v(const std::optional<std::int64_t>& x) { return x ? static_cast<double>(*x) : kNaN; }
double nanmin(double a, double b) { return std::isnan(a) ? b : std::isnan(b) ? a : std::min(a, b); }
double nanmax(double a, double b) { return std::isnan(a) ? b : std::isnan(b) ? a : std::max(a, b); }
nlohmann::json num_or_null(const std::optional<double>& x) { return x ? nlohmann::json(*x) : nlohmann::json(nullptr); }

}  // namespace

bool parse_proc_stat_steal(const std::string& text, int loop_cpu, std::int64_t& total, std::int64_t& loop) {
  const std::string want = loop_cpu >= 0 ? "cpu" + std::to_string(loop_cpu) : "cpu";
  bool got_total = false, got_loop = false;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line) && line.rfind("cpu", 0) == 0) {  // the cpu lines come first
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    std::int64_t x = 0, steal = -1;
    for (int k = 1; k <= 8 && (ls >> x); ++k)
      if (k == 8) steal = x;  // user nice system idle iowait irq softirq steal (proc(5))
    if (steal < 0) continue;
    if (key == "cpu") total = steal, got_total = true;
    if (key == want) loop = steal, got_loop = true;
  }
  return got_total && got_loop;
}

std::vector<Miss> miss_intervals(const std::vector<Row>& rows, double period_us, double margin_us,
                                 std::int64_t skipped) {
  std::vector<const Row*> timed;
  for (const auto& r : rows)
    if (r.action == "sent" || r.action == "stale") timed.push_back(&r);
  std::vector<Miss> out;
  for (const Row* r : timed) {
    const double arr = v(r->t_arrival_us), wr = v(r->t_written_us);
    if (!(std::isnan(wr) || wr - arr > period_us)) continue;
    const double t0 = nanmin(arr, r->t_data_us ? static_cast<double>(r->t_data_us) : kNaN);
    const double t1 = nanmax(nanmax(wr, v(r->t_ready_us)), t0 + period_us);
    out.push_back({r->action == "stale" ? "stale" : "late", r->sample_index, t0, t1, r2((arr - t0) / 1000),
                   r->compute_us ? std::optional<double>(r2(v(r->compute_us) / 1000)) : std::nullopt});
  }
  std::int64_t left = skipped;
  for (const Row* r : timed) {
    if (left <= 0) break;
    const double run_us = nanmax(v(r->t_written_us), v(r->t_ready_us)) - v(r->t_handover_us);
    if (run_us > period_us + margin_us) {
      const std::int64_t k =
          std::min<std::int64_t>(left, static_cast<std::int64_t>((run_us - period_us - margin_us) / period_us) + 1);
      const double h = v(r->t_handover_us);
      for (std::int64_t i = 0; i < k; ++i)
        out.push_back({"skipped", r->sample_index, h, h + run_us, std::nullopt,
                       r->compute_us ? std::optional<double>(r2(v(r->compute_us) / 1000)) : std::nullopt});
      left -= k;
    }
  }
  for (; left > 0; --left) out.push_back({"skipped", std::nullopt, kNaN, kNaN, std::nullopt, std::nullopt});
  return out;
}

nlohmann::json session_steal(const StealRecording& rec) {
  const auto& s = rec.samples;
  if (s.size() < 2) return nlohmann::json::object();
  nlohmann::json j = {{"host_steal_ms", r1(static_cast<double>(s.back().total_ticks - s.front().total_ticks) * rec.tick_ms)}};
  if (rec.loop_known)
    j["loop_cpu_steal_ms"] = r1(static_cast<double>(s.back().loop_ticks - s.front().loop_ticks) * rec.tick_ms);
  return j;
}

nlohmann::json attribute_misses(const std::vector<Miss>& misses, const StealRecording& rec, double slack_us,
                                double stall_ms, std::size_t keep) {
  const auto& s = rec.samples;
  std::int64_t steal = 0, host = 0, stall = 0, unexplained = 0, unknown = 0;
  nlohmann::json list = nlohmann::json::array();
  for (const auto& m : misses) {
    nlohmann::json j = {{"kind", m.kind},
                        {"sample_index", m.sample_index ? nlohmann::json(*m.sample_index) : nlohmann::json(nullptr)},
                        {"t0_us", std::isnan(m.t0_us) ? nlohmann::json(nullptr) : nlohmann::json(std::llround(m.t0_us))},
                        {"t1_us", std::isnan(m.t1_us) ? nlohmann::json(nullptr) : nlohmann::json(std::llround(m.t1_us))},
                        {"data_late_ms", num_or_null(m.data_late_ms)},
                        {"compute_ms", num_or_null(m.compute_ms)},
                        {"loop_cpu_steal_ms", nullptr},
                        {"host_steal_ms", nullptr},
                        {"steal", nullptr},
                        {"sampler_gap_ms", nullptr},
                        {"stall", nullptr}};
    // The last sample at or before t0, and the first at or after t1 + slack (or the last one).
    std::ptrdiff_t i = -1;
    if (!s.empty() && !std::isnan(m.t0_us))
      i = std::upper_bound(s.begin(), s.end(), m.t0_us, [](double t, const StealSample& x) { return t < static_cast<double>(x.t_us); }) -
          s.begin() - 1;
    if (i >= 0) {
      std::ptrdiff_t k = std::lower_bound(s.begin(), s.end(), m.t1_us + slack_us,
                                          [](const StealSample& x, double t) { return static_cast<double>(x.t_us) < t; }) -
                         s.begin();
      k = std::min<std::ptrdiff_t>(k, static_cast<std::ptrdiff_t>(s.size()) - 1);
      const double h = r1(static_cast<double>(s[k].total_ticks - s[i].total_ticks) * rec.tick_ms);
      j["host_steal_ms"] = h;
      double ref = h;
      if (rec.loop_known) {
        ref = r1(static_cast<double>(s[k].loop_ticks - s[i].loop_ticks) * rec.tick_ms);
        j["loop_cpu_steal_ms"] = ref;
      }
      j["steal"] = ref > 0;
      double gap = 0;
      for (std::ptrdiff_t q = i; q < k; ++q) gap = std::max(gap, static_cast<double>(s[q + 1].t_us - s[q].t_us) / 1000.0);
      j["sampler_gap_ms"] = r1(gap);
      j["stall"] = gap - rec.period_ms >= stall_ms;
      steal += ref > 0;
      host += h > 0;
      stall += gap - rec.period_ms >= stall_ms;
      unexplained += !(ref > 0) && !(h > 0) && !(gap - rec.period_ms >= stall_ms);
    } else {
      ++unknown;
    }
    if (list.size() < keep) list.push_back(std::move(j));
  }
  nlohmann::json att = {{"sampler", rec.cost}, {"misses", list}};
  if (misses.size() > keep) att["misses_left_out"] = misses.size() - keep;
  return {{"missed_deadlines_during_steal", steal},
          {"missed_deadlines_during_host_steal", host},
          {"missed_deadlines_during_stall", stall},
          {"missed_deadlines_unexplained", unexplained},
          {"missed_deadlines_steal_unknown", unknown},
          {"steal_attribution", att}};
}

}  // namespace gaitcast::rt
