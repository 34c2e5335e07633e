// The C++-only example program replays a recording with no Python in the process.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "runtime_fixtures.hpp"

using namespace gaitcast_test;

namespace {
// The program as a shell command: under the emulator in a cross build (GAITCAST_RUN_PREFIX).
const std::string kReplay = std::string(GAITCAST_RUN_PREFIX) + " " + GAITCAST_REPLAY_EXE;

std::string run(const std::string& cmd, int& rc) {
  std::string out;
  FILE* p = ::popen(cmd.c_str(), "r");
  char buf[4096];
  while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) out.append(buf, n);
  rc = ::pclose(p);
  return out;
}
}  // namespace

TEST(ReplayExample, PrintsTheOfflinePipelinesPredictions) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  const std::string out = "/tmp/gaitcast-replay-test-" + std::to_string(::getpid()) + ".csv";
  int rc = 0;
  const std::string log = run(kReplay + " " + kData + "/decoupled " + kData +
                                  "/recording.csv --block 17 --out " + out + " 2>&1",
                              rc);
  ASSERT_EQ(rc, 0) << log;
  EXPECT_NE(log.find("57 predictions"), std::string::npos) << log;
  EXPECT_NE(log.find("no Python"), std::string::npos) << log;
  std::vector<std::string> h;
  const auto got = read_csv(out, &h);
  const auto exp = read_csv(kData + "/expected_decoupled.csv");
  std::remove(out.c_str());
  ASSERT_EQ(h.front(), "sample_index");
  ASSERT_EQ(got.size(), exp.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i][0], exp[i][0]);
    EXPECT_NEAR(got[i][1], exp[i][1], 1e-4 * (1 + std::fabs(exp[i][1]))) << i;
    EXPECT_EQ(got[i][7], exp[i][7]) << i;
  }
}

TEST(ReplayExample, LinksNoPython) {
  int rc = 0;
  const std::string deps = run(std::string(GAITCAST_LIST_DEPS) + " " + GAITCAST_REPLAY_EXE + " 2>&1", rc);
  ASSERT_EQ(rc, 0) << deps;
  EXPECT_EQ(deps.find("python"), std::string::npos) << deps;
}

TEST(ReplayExample, BadBundleAndChannelMismatchAreClearErrors) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  int rc = 0;
  std::string log = run(kReplay + " /nonexistent " + kData + "/recording.csv 2>&1", rc);
  EXPECT_NE(rc, 0);
  EXPECT_NE(log.find("manifest.json is missing"), std::string::npos) << log;
  const std::string csv = "/tmp/gaitcast-replay-2ch-" + std::to_string(::getpid()) + ".csv";
  FILE* f = std::fopen(csv.c_str(), "w");
  std::fputs("1,2\n3,4\n", f);
  std::fclose(f);
  log = run(kReplay + " " + kData + "/decoupled " + csv + " 2>&1", rc);
  std::remove(csv.c_str());
  EXPECT_NE(rc, 0);
  EXPECT_NE(log.find("2 columns without a header; the bundle has 3 channels"), std::string::npos) << log;
}

TEST(ReplayExample, ReadsGaitcastCsvRecordingsByChannelName) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  // docs/data-format.md's CSV: metadata comment, time and knee columns, names in another order/case.
  int C = 0;
  const auto raw = read_recording(C);
  const std::string csv = "/tmp/gaitcast-replay-fmt-" + std::to_string(::getpid()) + ".csv";
  FILE* f = std::fopen(csv.c_str(), "w");
  std::fputs("# subject=S01 trial=t1 fs=500\ntime,bf,Rf,knee,VL\n", f);
  for (std::size_t i = 0; i < raw.size() / C; ++i)
    std::fprintf(f, "%.6f,%.9g,%.9g,%.2f,%.9g\n", i / 500.0, raw[i * C + 2], raw[i * C + 0], 10.0, raw[i * C + 1]);
  std::fclose(f);
  const std::string out = csv + ".out";
  int rc = 0;
  const std::string log = run(kReplay + " " + kData + "/decoupled " + csv + " --out " + out + " 2>&1", rc);
  ASSERT_EQ(rc, 0) << log;
  const auto got = read_csv(out);
  const auto exp = read_csv(kData + "/expected_decoupled.csv");
  std::remove(csv.c_str());
  std::remove(out.c_str());
  ASSERT_EQ(got.size(), exp.size());
  for (std::size_t i = 0; i < got.size(); ++i) EXPECT_NEAR(got[i][1], exp[i][1], 1e-4 * (1 + std::fabs(exp[i][1]))) << i;
}

TEST(ReplayExample, RealtimeLoopGivesTheSamePredictions) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  const std::string out = "/tmp/gaitcast-replay-rt-" + std::to_string(::getpid()) + ".csv";
  int rc = 0;
  // 3 s recording at 20x speed: a 2.5 ms loop period, fed by a producer thread at that pace
  // (GAITCAST_REPLAY_SPEED: 1x, a 50 ms period, in an emulated cross build).
  const std::string log = run(kReplay + " " + kData + "/decoupled " + kData + "/recording.csv --realtime --speed " +
                                  GAITCAST_REPLAY_SPEED + " --no-rt --out " + out + " 2>&1", rc);
  ASSERT_EQ(rc, 0) << log;
  EXPECT_NE(log.find("overruns"), std::string::npos) << log;
  EXPECT_NE(log.find("SCHED_FIFO off: not requested"), std::string::npos) << log;
  const auto got = read_csv(out);
  const auto exp = read_csv(kData + "/expected_decoupled.csv");
  std::remove(out.c_str());
  ASSERT_EQ(got.size(), exp.size()) << log;
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i][0], exp[i][0]);
    EXPECT_NEAR(got[i][1], exp[i][1], 1e-4 * (1 + std::fabs(exp[i][1]))) << i;
  }
}
