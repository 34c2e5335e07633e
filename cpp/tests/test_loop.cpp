// The fixed-period loop and its sample queue.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>

#include "gaitcast/fixed_period_loop.hpp"
#include "runtime_fixtures.hpp"

using namespace gaitcast;
using namespace gaitcast_test;
using namespace std::chrono_literals;

TEST(SampleQueue, FifoAcrossWrapAndCountsDrops) {
  SampleQueue q(2, 5);
  std::vector<float> a = {0, 1, 2, 3, 4, 5, 6, 7};  // 4 samples
  EXPECT_EQ(q.push(a.data(), 4), 4u);
  std::vector<float> out(10);
  std::uint64_t first = 99;
  EXPECT_EQ(q.pop(out.data(), 3, first), 3u);
  EXPECT_EQ(first, 0u);
  EXPECT_EQ(out[4], 4.0f);
  EXPECT_EQ(q.push(a.data(), 4), 4u);  // wraps around the end of the buffer: 5 queued
  EXPECT_EQ(q.push(a.data(), 2), 0u);  // full: dropped, their indices consumed
  EXPECT_EQ(q.dropped(), 2u);
  EXPECT_EQ(q.pop(out.data(), 10, first), 5u);
  EXPECT_EQ(first, 3u);
  EXPECT_EQ(out[0], 6.0f);  // sample 3 of the first block
  EXPECT_EQ(out[2], 0.0f);  // then the second block
  EXPECT_EQ(q.push(a.data(), 1), 1u);
  EXPECT_EQ(q.pop(out.data(), 10, first), 1u);
  EXPECT_EQ(first, 10u);  // 4 + 4 + 2 dropped: the runtime will see a gap
}

TEST(FixedPeriodLoop, RunsOnDeadlinesAndDeliversEveryPrediction) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  int C = 0;
  const auto raw = read_recording(C);
  auto rt = Runtime::open(kData + "/decoupled");
  SampleQueue q(C, 2000);
  std::vector<std::int64_t> seen;
  LoopConfig cfg;
  cfg.period = 5ms;
  cfg.realtime_priority = 0;
  cfg.lock_memory = false;
  FixedPeriodLoop loop(*rt, q, [&](const Prediction& p) { seen.push_back(p.sample_index); }, cfg);
  q.push(raw.data(), raw.size() / C);  // 1500 samples: 57 predictions
  loop.run(4);
  const auto st = loop.stats();
  EXPECT_EQ(st.cycles, 4u);
  EXPECT_EQ(st.samples, raw.size() / C);
  ASSERT_EQ(seen.size(), 57u);
  EXPECT_EQ(seen.front(), 99);
  EXPECT_EQ(seen.back(), 99 + 56 * 25);
  EXPECT_EQ(st.output.count(), 57u);
  EXPECT_EQ(st.stages.total.count(), 57u);
  EXPECT_GT(st.stages.model.max_ns(), 0);
  EXPECT_EQ(st.cycle.count(), 4u);
  EXPECT_EQ(st.realtime_note, "not requested");
}

TEST(FixedPeriodLoop, CountsOverrunsAsMissedCyclesAndKeepsThePhase) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  int C = 0;
  const auto raw = read_recording(C);
  auto rt = Runtime::open(kData + "/direct");
  SampleQueue q(C, 2000);
  LoopConfig cfg;
  cfg.period = 10ms;
  cfg.realtime_priority = 0;
  cfg.lock_memory = false;
  int calls = 0;
  // The sink stalls once for 3.5 periods: that cycle overruns and the deadlines it covered (at
  // least 3) are missed. A loaded machine may add overruns; it cannot remove these.
  FixedPeriodLoop loop(*rt, q, [&](const Prediction&) { if (calls++ == 0) std::this_thread::sleep_for(35ms); }, cfg);
  q.push(raw.data(), 200);  // one prediction (sample 99) in the first cycle
  loop.run(3);
  const auto st = loop.stats();
  EXPECT_EQ(st.cycles, 3u);
  EXPECT_GE(st.overruns, 1u);
  EXPECT_GE(st.missed_cycles, 3u);
  EXPECT_GE(st.missed_cycles, st.overruns);
  EXPECT_GE(st.cycle.max_ns(), 35000000);
}

TEST(FixedPeriodLoop, ThreadStartStopAndGapFromDroppedSamples) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  int C = 0;
  const auto raw = read_recording(C);
  auto rt = Runtime::open(kData + "/decoupled");
  SampleQueue q(C, 150);
  std::atomic<int> n{0};
  std::atomic<std::uint32_t> any_flags{0};
  LoopConfig cfg;
  cfg.period = 2ms;
  cfg.realtime_priority = 0;
  cfg.lock_memory = false;
  FixedPeriodLoop loop(*rt, q, [&](const Prediction& p) { ++n; any_flags |= p.flags; }, cfg);
  q.push(raw.data(), 300);  // 150 fit, 150 dropped: the next samples arrive after a gap
  loop.start();
  std::this_thread::sleep_for(10ms);
  for (std::size_t pos = 300; pos < 1500; pos += 50) {
    while (q.size() > 50) std::this_thread::sleep_for(1ms);
    q.push(&raw[pos * C], 50);
  }
  for (int i = 0; i < 2000 && q.size() > 0; ++i) std::this_thread::sleep_for(1ms);  // drained
  std::this_thread::sleep_for(10ms);  // the last drained block is processed within a cycle
  loop.stop();
  EXPECT_FALSE(loop.running());
  EXPECT_EQ(q.dropped(), 150u);
  EXPECT_GT(n.load(), 10);
  EXPECT_TRUE(any_flags.load() & flags::kGap);
  EXPECT_EQ(rt->quality().counts().missing_samples, 150u);
}

TEST(FixedPeriodLoop, WakeOnDataRunsTheCycleWhenTheBoundarySampleArrives) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  int C = 0;
  const auto raw = read_recording(C);
  auto rt = Runtime::open(kData + "/decoupled");  // L = 100, S = 25
  SampleQueue q(C, 2000);
  std::atomic<int> n{0};
  std::atomic<std::int64_t> last{-1};
  LoopConfig cfg;
  cfg.period = 60s;  // the watchdog never fires within this test: only data can wake the loop
  cfg.realtime_priority = 0;
  cfg.lock_memory = false;
  cfg.wake_on_data = true;
  FixedPeriodLoop loop(*rt, q, [&](const Prediction& p) { last = p.sample_index; ++n; }, cfg);
  loop.start();
  q.push(raw.data(), 99);  // one short of the first boundary (sample 99)
  std::this_thread::sleep_for(20ms);
  EXPECT_EQ(n.load(), 0);
  q.push(&raw[99 * C], 1);
  for (int i = 0; i < 5000 && n.load() < 1; ++i) std::this_thread::sleep_for(1ms);
  EXPECT_EQ(n.load(), 1);
  EXPECT_EQ(last.load(), 99);
  q.push(&raw[100 * C], 50);  // two more boundaries (124, 149) in one block
  for (int i = 0; i < 5000 && n.load() < 3; ++i) std::this_thread::sleep_for(1ms);
  loop.stop();  // wakes the waiting loop at once (its deadline is a minute away)
  const auto st = loop.stats();
  EXPECT_EQ(n.load(), 3);
  EXPECT_EQ(last.load(), 149);
  EXPECT_EQ(st.late_data, 0u);
  EXPECT_GE(st.data_wakeups, 2u);
  EXPECT_EQ(st.overruns, 0u);
}

TEST(FixedPeriodLoop, WakeOnDataWatchdogFiresWithoutData) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  int C = 0;
  const auto raw = read_recording(C);
  auto rt = Runtime::open(kData + "/decoupled");
  SampleQueue q(C, 2000);
  int n = 0;
  LoopConfig cfg;
  cfg.period = 5ms;
  cfg.realtime_priority = 0;
  cfg.lock_memory = false;
  cfg.wake_on_data = true;
  FixedPeriodLoop loop(*rt, q, [&](const Prediction&) { ++n; }, cfg);
  q.push(raw.data(), 50);  // half a window: no boundary can complete
  loop.run(3);
  const auto st = loop.stats();
  EXPECT_EQ(st.cycles, 3u);
  EXPECT_EQ(st.late_data, 3u);  // every deadline reached before the boundary's sample
  EXPECT_EQ(st.data_wakeups, 0u);
  EXPECT_EQ(st.samples, 50u);   // the watchdog cycles still drained the queue
  EXPECT_EQ(n, 0);
}

TEST(FixedPeriodLoop, WakeOnDataDeadlinesFollowASlowerSourceClock) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  int C = 0;
  const auto raw = read_recording(C);
  auto rt = Runtime::open(kData + "/decoupled");  // L = 100, S = 25
  SampleQueue q(C, 2000);
  std::atomic<int> n{0};
  LoopConfig cfg;
  cfg.period = 50ms;
  cfg.watchdog_margin = 40ms;
  cfg.realtime_priority = 0;
  cfg.lock_memory = false;
  cfg.wake_on_data = true;
  FixedPeriodLoop loop(*rt, q, [&](const Prediction&) { ++n; }, cfg);
  q.push(raw.data(), 99);
  loop.start();
  // A source 40 % slower than the period (one boundary every 70 ms): on a fixed grid every block
  // after the second would be later than its deadline; deadlines that follow the data are not.
  // A block is due one period + the margin (90 ms) after the previous one; this thread's own
  // oversleeps past that (a loaded machine, a sanitizer build) are counted and allowed for.
  std::size_t overslept = 0;
  auto last = std::chrono::steady_clock::now();
  for (std::size_t b = 0; b < 7; ++b) {
    q.push(&raw[(99 + 25 * b) * C], b == 0 ? 1 : 25);
    const auto now = std::chrono::steady_clock::now();
    if (b > 0 && now - last > 85ms) ++overslept;
    last = now;
    std::this_thread::sleep_for(70ms);
  }
  loop.stop();
  const auto st = loop.stats();
  EXPECT_EQ(n.load(), 7);
  // On a fixed 50 ms grid 5 of the 7 blocks would be late; following the data, none is unless
  // the pushes themselves came late.
  EXPECT_LE(st.late_data, 2u * overslept + 1u) << "overslept pushes: " << overslept;
}
