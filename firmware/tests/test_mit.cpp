// MIT mode: shared vectors for scaling, both profiles' layouts, specials, and the motor watchdog.
#include <gtest/gtest.h>

#include "gc_mit.h"
#include "vectors.hpp"

namespace {

gc_mit_range_t range_of(const nlohmann::json& j) {
  gc_mit_range_t r;
  r.p_min = j["p_min"]; r.p_max = j["p_max"]; r.v_min = j["v_min"]; r.v_max = j["v_max"];
  r.t_min = j["t_min"]; r.t_max = j["t_max"]; r.kp_min = j["kp_min"]; r.kp_max = j["kp_max"];
  r.kd_min = j["kd_min"]; r.kd_max = j["kd_max"]; r.pole_pairs = j["pole_pairs"];
  r.gear_ratio = j["gear_ratio"]; r.kt_nm_per_a = j["kt_nm_per_a"];
  return r;
}

int profile_of(const nlohmann::json& j) {
  return j["profile"] == "cubemars_v3" ? GC_MIT_CUBEMARS_V3 : GC_MIT_LEGACY;
}

TEST(Mit, ScalingMatchesVectorsAtBothEnds) {
  auto v = load_vectors("mit.json");
  for (const auto& s : v["scaling"]) {
    unsigned bits = s["bits"];
    if (s.contains("x")) {
      EXPECT_EQ(gc_mit_float_to_uint(s["x"], s["min"], s["max"], bits), s["u"].get<uint32_t>())
          << s.dump();
    } else {
      EXPECT_DOUBLE_EQ(gc_mit_uint_to_float(s["u"], s["min"], s["max"], bits),
                       s["decoded"].get<double>()) << s.dump();
    }
  }
}

TEST(Mit, EndsRoundTripExactly) {
  for (unsigned bits : {12u, 16u}) {
    uint32_t top = (1u << bits) - 1u;
    EXPECT_EQ(gc_mit_float_to_uint(-12.5, -12.5, 12.5, bits), 0u);
    EXPECT_EQ(gc_mit_float_to_uint(12.5, -12.5, 12.5, bits), top);
    EXPECT_DOUBLE_EQ(gc_mit_uint_to_float(top, -12.5, 12.5, bits), 12.5);
    EXPECT_DOUBLE_EQ(gc_mit_uint_to_float(0, -12.5, 12.5, bits), -12.5);
  }
}

TEST(Mit, CommandsMatchVectors) {
  auto v = load_vectors("mit.json");
  gc_mit_range_t r = range_of(v["range"]);
  for (const auto& c : v["commands"]) {
    gc_mit_cmd_t cmd{c["p"], c["v"], c["kp"], c["kd"], c["t"]};
    uint8_t out[8];
    gc_mit_pack_cmd(profile_of(c), &r, &cmd, out);
    EXPECT_EQ(std::vector<uint8_t>(out, out + 8), unhex(c["data"])) << c.dump();
    gc_mit_cmd_t back;
    auto data = unhex(c["data"]);
    gc_mit_unpack_cmd(profile_of(c), &r, data.data(), &back);
    EXPECT_DOUBLE_EQ(back.p, c["decoded"][0].get<double>());
    EXPECT_DOUBLE_EQ(back.v, c["decoded"][1].get<double>());
    EXPECT_DOUBLE_EQ(back.kp, c["decoded"][2].get<double>());
    EXPECT_DOUBLE_EQ(back.kd, c["decoded"][3].get<double>());
    EXPECT_DOUBLE_EQ(back.t, c["decoded"][4].get<double>());
  }
}

TEST(Mit, RepliesMatchVectors) {
  auto v = load_vectors("mit.json");
  gc_mit_range_t r = range_of(v["range"]);
  for (const auto& c : v["replies"]) {
    gc_mit_reply_t s{c["p"], c["v"], c["t"], c["temperature_c"], c["error"].get<uint8_t>()};
    uint8_t out[8];
    unsigned dlc = gc_mit_pack_reply(profile_of(c), &r, c["motor_id"].get<uint8_t>(), &s,
                                     c["long"].get<bool>(), out);
    EXPECT_EQ(std::vector<uint8_t>(out, out + dlc), unhex(c["data"])) << c.dump();
    uint8_t id = 0;
    gc_mit_reply_t back;
    ASSERT_EQ(gc_mit_unpack_reply(profile_of(c), &r, out, dlc, &id, &back), 0);
    EXPECT_NEAR(back.p, c["decoded"][0].get<double>(), 1e-12);
    EXPECT_NEAR(back.v, c["decoded"][1].get<double>(), 1e-12);
    EXPECT_NEAR(back.t, c["decoded"][2].get<double>(), 1e-12);
  }
  uint8_t id;
  gc_mit_reply_t s;
  uint8_t five[5] = {0};
  EXPECT_EQ(gc_mit_unpack_reply(GC_MIT_LEGACY, &r, five, 5, &id, &s), -1);
}

TEST(Mit, SpecialFrames) {
  auto v = load_vectors("mit.json");
  for (const auto& s : v["special"]) {
    auto d = unhex(s["data"]);
    int want = s["kind"] == "enter" ? GC_MIT_ENTER : s["kind"] == "exit" ? GC_MIT_EXIT : GC_MIT_ZERO;
    EXPECT_EQ(gc_mit_special(d.data(), 8), want);
    EXPECT_EQ(gc_mit_special(d.data(), 7), GC_MIT_SPECIAL_NONE);
  }
}

TEST(Mit, MotorWatchdogZeroesTorque) {
  auto v = load_vectors("mit.json");
  gc_mit_range_t r = range_of(v["range"]);
  gc_mit_motor_t m;
  gc_mit_motor_init(&m, GC_MIT_LEGACY, &r, 1, 100000, 0);
  uint8_t enter[8] = {0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFC};
  ASSERT_EQ(gc_mit_motor_receive(&m, enter, 8, 0.0, 0), 1);
  gc_mit_cmd_t c{1.0, 0.0, 50.0, 1.0, 0.0};
  uint8_t d[8];
  gc_mit_pack_cmd(GC_MIT_LEGACY, &r, &c, d);
  gc_mit_motor_receive(&m, d, 8, 0.0, 1000);
  EXPECT_GT(gc_mit_motor_torque(&m, 0.0, 0.0, 2000), 10.0);
  EXPECT_EQ(gc_mit_motor_torque(&m, 0.0, 0.0, 102000), 0.0);
  EXPECT_EQ(m.timeouts, 1u);
  // Exit motor mode: zero torque whatever the command.
  gc_mit_motor_receive(&m, d, 8, 0.0, 103000);
  uint8_t exit_[8] = {0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFD};
  gc_mit_motor_receive(&m, exit_, 8, 0.0, 104000);
  EXPECT_EQ(gc_mit_motor_torque(&m, 0.0, 0.0, 105000), 0.0);
}

}  // namespace
