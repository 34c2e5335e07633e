// The host side of protocol v1 (gc_host): the doc's example frames, Python's rounding, and a round
// trip through the firmware core's own command handler.
#include <gtest/gtest.h>

#include <cmath>

#include "gc_firmware.h"
#include "gc_host.h"
#include "vectors.hpp"

namespace {

std::vector<uint8_t> build(uint8_t cmd, const uint8_t* p, size_t n) {
  uint8_t out[GC_FRAME_MAX_BYTES];
  size_t k = gc_frame_build(cmd, p, n, out, sizeof out);
  return {out, out + k};
}

struct Got {
  std::vector<gc_frame_t> frames;
};
void collect(void* ctx, const gc_frame_t* f) { static_cast<Got*>(ctx)->frames.push_back(*f); }

std::vector<gc_frame_t> parse(const std::vector<uint8_t>& bytes) {
  gc_parser_t p;
  gc_parser_init(&p);
  Got got;
  gc_parser_feed(&p, bytes.data(), bytes.size(), collect, &got);
  return got.frames;
}

TEST(Host, TargetMatchesTheDocumentsExample) {
  uint8_t p[GC_LEN_SET_TARGET];
  gc_host_pack_target(7, 123456789u, 45.5, -120.25, 0, p);
  EXPECT_EQ(build(GC_CMD_SET_TARGET, p, sizeof p),
            unhex("AA 0C 10 00 07 07 5B CD 15 11 C6 D1 07 00 B3 55 BB"));
}

TEST(Host, CentiRoundsHalfToEvenAndSaturates) {
  EXPECT_EQ(gc_host_centi(0.125), 12);   // 12.5 -> 12, as Python's round()
  EXPECT_EQ(gc_host_centi(0.135), 14);   // 13.5 (0.135*100 = 13.500000000000002) -> 14
  EXPECT_EQ(gc_host_centi(-0.125), -12);
  EXPECT_EQ(gc_host_centi(1e9), 32767);
  EXPECT_EQ(gc_host_centi(-1e9), -32768);
  EXPECT_EQ(gc_host_centi(std::nan("")), 0);
}

TEST(Host, ParsesTheDocumentsReplies) {
  auto tel = parse(unhex("AA 13 90 00 07 07 5B CD 15 07 5B CE 4C 11 A0 F4 48 00 FA 01 00 F5 04 BB"));
  ASSERT_EQ(tel.size(), 1u);
  gc_telemetry_t t;
  ASSERT_EQ(gc_host_parse_telemetry(&tel[0], &t), 0);
  EXPECT_EQ(t.seq, 7);
  EXPECT_EQ(t.t_emg_us, 123456789u);
  EXPECT_EQ(t.t_rx_us, 123457100u);
  EXPECT_DOUBLE_EQ(t.angle_deg, 45.12);
  EXPECT_DOUBLE_EQ(t.velocity_dps, -30.0);
  EXPECT_DOUBLE_EQ(t.torque_nm, 2.5);
  EXPECT_EQ(t.state, 1);
  gc_status_t s;
  EXPECT_EQ(gc_host_parse_status(&tel[0], &s), -1);  // not a STATUS

  auto st = parse(unhex("AA 0D 82 01 00 00 2A 00 00 00 00 00 4C 4B 40 85 49 BB"));
  ASSERT_EQ(st.size(), 1u);
  ASSERT_EQ(gc_host_parse_status(&st[0], &s), 0);
  EXPECT_EQ(s.state, 1);
  EXPECT_EQ(s.rx_ok, 42);
  EXPECT_EQ(s.device_time_us, 5000000u);

  auto cfg = parse(unhex("AA 09 A1 00 96 00 00 2E E0 C3 50 E2 1D BB"));
  gc_host_config_t c;
  ASSERT_EQ(gc_host_parse_config(&cfg[0], &c), 0);
  EXPECT_EQ(c.watchdog_ms, 150);
  EXPECT_DOUBLE_EQ(c.max_angle_deg, 120.0);
  EXPECT_DOUBLE_EQ(c.max_rate_dps, 500.0);
  uint8_t packed[GC_LEN_CONFIG];
  gc_host_pack_config(150, 0.0, 120.0, 500.0, packed);
  EXPECT_EQ(build(GC_CMD_SET_CONFIG, packed, sizeof packed),
            unhex("AA 09 21 00 96 00 00 2E E0 C3 50 5D AF BB"));

  auto nack = parse(unhex("AA 03 EE 10 05 E8 E6 BB"));
  gc_nack_t n;
  ASSERT_EQ(gc_host_parse_nack(&nack[0], &n), 0);
  EXPECT_EQ(n.cmd, GC_CMD_SET_TARGET);
  EXPECT_EQ(n.reason, GC_NACK_STALE_SEQ);

  auto pong = parse(unhex("AA 09 81 12 34 56 78 00 0F 42 40 93 4D BB"));
  gc_pong_t pg;
  ASSERT_EQ(gc_host_parse_pong(&pong[0], &pg), 0);
  EXPECT_EQ(pg.token, 0x12345678u);
  EXPECT_EQ(pg.device_time_us, 1000000u);
}

TEST(Host, RoundTripThroughTheFirmwareCore) {
  gc_fw_t fw;
  gc_fw_init(&fw, 0);
  gc_measurement_t m = {30.0f, 0.0f, 0.0f, 25.0f};
  gc_apply_event_t ev;
  gc_fw_tick(&fw, 1000, &m, &ev);
  auto en = build(GC_CMD_ENABLE, nullptr, 0);
  gc_fw_receive(&fw, en.data(), en.size(), 2000);
  uint8_t p[GC_LEN_SET_TARGET];
  gc_host_pack_target(3, 99u, 30.5, 10.0, 0, p);
  auto tf = build(GC_CMD_SET_TARGET, p, sizeof p);
  gc_fw_receive(&fw, tf.data(), tf.size(), 3000);
  std::vector<uint8_t> tx(GC_TX_CAPACITY);
  tx.resize(gc_fw_take_tx(&fw, tx.data(), tx.size()));
  auto frames = parse(tx);
  ASSERT_EQ(frames.size(), 2u);
  gc_status_t s;
  ASSERT_EQ(gc_host_parse_status(&frames[0], &s), 0);
  EXPECT_EQ(s.state, GC_STATE_ACTIVE);
  gc_telemetry_t t;
  ASSERT_EQ(gc_host_parse_telemetry(&frames[1], &t), 0);
  EXPECT_EQ(t.seq, 3);
  EXPECT_EQ(t.t_emg_us, 99u);
  EXPECT_EQ(t.t_rx_us, 3000u);
  EXPECT_DOUBLE_EQ(t.angle_deg, 30.0);
  EXPECT_EQ(fw.target_deg, 30.5f);
}

}  // namespace
