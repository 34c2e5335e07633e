#include <gtest/gtest.h>

#include "steal.hpp"

using namespace gaitcast::rt;

TEST(Steal, ParsesTheStealColumnOfProcStat) {
  const std::string text =
      "cpu  10 20 30 40 50 60 70 800 0 0\ncpu0 1 2 3 4 5 6 7 300 0 0\ncpu1 1 2 3 4 5 6 7 500 0 0\nintr 1 2\n";
  std::int64_t total = 0, loop = 0;
  ASSERT_TRUE(parse_proc_stat_steal(text, 1, total, loop));
  EXPECT_EQ(total, 800);
  EXPECT_EQ(loop, 500);
  ASSERT_TRUE(parse_proc_stat_steal(text, -1, total, loop));
  EXPECT_EQ(loop, 800);
  EXPECT_FALSE(parse_proc_stat_steal(text, 5, total, loop));           // no such CPU
  EXPECT_FALSE(parse_proc_stat_steal("cpu  1 2 3\n", -1, total, loop));  // no steal column
}

namespace {
Row row(const char* action, std::optional<std::int64_t> arrival, std::optional<std::int64_t> handover,
        std::optional<std::int64_t> ready, std::optional<std::int64_t> written, std::int64_t t_data) {
  Row r;
  r.action = action;
  r.t_arrival_us = arrival;
  r.t_handover_us = handover;
  r.t_ready_us = ready;
  r.t_written_us = written;
  r.t_data_us = t_data;
  r.compute_us = 700;
  return r;
}
}  // namespace

TEST(Steal, AttributesEachMissAsGaitcastRunDoes) {
  // Period 50 ms. r0 late before the first sample (not placed); r1 on time; r2 late while 20 ms
  // were stolen; r3 stale across an 80 ms gap of the sampler (a stall); one skipped boundary,
  // placed at r2's overrunning cycle.
  std::vector<Row> rows = {row("sent", 1000000, std::nullopt, 1150000, 1200000, 0),
                           row("sent", 1500000, 1500100, 1505000, 1506000, 1500000),
                           row("sent", 2000000, 2000100, 2070000, 2080000, 2000000),
                           row("stale", 3000000, 3000100, 3060000, std::nullopt, 2990000)};
  const auto misses = miss_intervals(rows, 50000, 5000, 1);
  ASSERT_EQ(misses.size(), 4u);
  EXPECT_EQ(misses[0].kind, "late");
  EXPECT_EQ(misses[1].kind, "late");
  EXPECT_DOUBLE_EQ(misses[1].t0_us, 2000000);
  EXPECT_DOUBLE_EQ(misses[1].t1_us, 2080000);
  EXPECT_EQ(misses[2].kind, "stale");
  EXPECT_DOUBLE_EQ(misses[2].t0_us, 2990000);
  EXPECT_DOUBLE_EQ(misses[2].t1_us, 3060000);
  EXPECT_DOUBLE_EQ(*misses[2].data_late_ms, 10.0);
  EXPECT_EQ(misses[3].kind, "skipped");
  EXPECT_DOUBLE_EQ(misses[3].t0_us, 2000100);

  StealRecording rec;
  rec.loop_known = true;
  for (std::int64_t t = 1900000; t <= 3200000; t += 20000) {
    if (t > 3000000 && t < 3080000) continue;  // the sampler's CPU was unavailable
    const std::int64_t stolen = t >= 2060000 ? 2 : 0;
    rec.samples.push_back({t, 100 + stolen, 50 + stolen});
  }
  const auto j = attribute_misses(misses, rec);
  EXPECT_EQ(j["missed_deadlines_during_steal"], 2);
  EXPECT_EQ(j["missed_deadlines_during_host_steal"], 2);
  EXPECT_EQ(j["missed_deadlines_during_stall"], 1);
  EXPECT_EQ(j["missed_deadlines_unexplained"], 0);
  EXPECT_EQ(j["missed_deadlines_steal_unknown"], 1);
  const auto& m = j["steal_attribution"]["misses"];
  ASSERT_EQ(m.size(), 4u);
  EXPECT_TRUE(m[0]["steal"].is_null());
  EXPECT_EQ(m[1]["loop_cpu_steal_ms"], 20.0);
  EXPECT_EQ(m[1]["stall"], false);
  EXPECT_EQ(m[2]["sampler_gap_ms"], 80.0);
  EXPECT_EQ(m[2]["steal"], false);
  const auto whole = session_steal(rec);
  EXPECT_EQ(whole["host_steal_ms"], 20.0);
  EXPECT_EQ(whole["loop_cpu_steal_ms"], 20.0);
}
