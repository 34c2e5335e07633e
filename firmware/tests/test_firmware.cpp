// Command handler, state machine, watchdog, limits and the tick controller.
#include <gtest/gtest.h>

#include <cmath>

#include "gc_firmware.h"
#include "gc_knee.h"
#include "vectors.hpp"

namespace {

std::vector<uint8_t> frame(uint8_t cmd, std::vector<uint8_t> payload = {}) {
  uint8_t out[GC_FRAME_MAX_BYTES];
  size_t n = gc_frame_build(cmd, payload.data(), payload.size(), out, sizeof out);
  return {out, out + n};
}

std::vector<uint8_t> target(uint16_t seq, float angle_deg, float vel_dps = 0) {
  std::vector<uint8_t> p(GC_LEN_SET_TARGET, 0);
  gc_put_u16(p.data(), seq);
  gc_put_u32(p.data() + 2, 0);
  gc_put_i16(p.data() + 6, static_cast<int16_t>(std::lround(angle_deg * 100)));
  gc_put_i16(p.data() + 8, static_cast<int16_t>(std::lround(vel_dps * 100)));
  return frame(GC_CMD_SET_TARGET, p);
}

std::vector<uint8_t> rx(gc_fw_t* fw, const std::vector<uint8_t>& bytes, uint32_t now) {
  gc_fw_receive(fw, bytes.data(), bytes.size(), now);
  std::vector<uint8_t> out(GC_TX_CAPACITY);
  out.resize(gc_fw_take_tx(fw, out.data(), out.size()));
  return out;
}

// The reply's CMD byte and its first payload bytes.
uint8_t reply_cmd(const std::vector<uint8_t>& r) { return r.size() > 2 ? r[2] : 0; }

TEST(Firmware, ScriptedSessionMatchesVectors) {
  gc_fw_t fw;
  gc_fw_init(&fw, 0);
  const auto all = load_vectors("uart.json");  // keep alive for the loop
  for (const auto& step : all["session"]) {
    auto out = rx(&fw, unhex(step["rx"]), step["now_us"].get<uint32_t>());
    EXPECT_EQ(out, unhex(step["tx"])) << step["name"].get<std::string>();
  }
}

TEST(Firmware, SplitBytesGiveTheSameReplies) {
  gc_fw_t a, b;
  gc_fw_init(&a, 0);
  gc_fw_init(&b, 0);
  auto bytes = frame(GC_CMD_ENABLE);
  auto t = target(3, 1.0);
  bytes.insert(bytes.end(), t.begin(), t.end());
  auto whole = rx(&a, bytes, 100);
  std::vector<uint8_t> pieces;
  for (uint8_t byte : bytes) {
    auto r = rx(&b, {byte}, 100);
    pieces.insert(pieces.end(), r.begin(), r.end());
  }
  EXPECT_EQ(whole, pieces);
  EXPECT_EQ(a.state, GC_STATE_ACTIVE);
}

// A joint under the firmware's control, ticked at 1 kHz.
struct Rig {
  gc_fw_t fw;
  gc_knee_t knee;
  uint32_t now = 1000000;
  uint32_t applies = 0;
  Rig(float start_deg = 30.0f) {
    gc_fw_init(&fw, now);
    gc_knee_params_t p;
    gc_knee_params_default(&p);
    gc_knee_init(&knee, &p, start_deg);
    tick();
  }
  void tick() {
    gc_measurement_t m;
    gc_knee_measure(&knee, &m);
    gc_apply_event_t ev;
    float torque = gc_fw_tick(&fw, now, &m, &ev);
    applies += ev.applied;
    gc_knee_step(&knee, torque, 0.001f);
  }
  void run_ms(int ms) {
    for (int i = 0; i < ms; ++i) {
      now += 1000;
      tick();
    }
  }
  std::vector<uint8_t> send(const std::vector<uint8_t>& bytes) { return rx(&fw, bytes, now); }
};

TEST(Firmware, TracksTargetsAndReportsApply) {
  Rig r(30.0f);
  ASSERT_EQ(reply_cmd(r.send(frame(GC_CMD_ENABLE))), GC_CMD_STATUS);
  uint16_t seq = 100;
  for (int k = 0; k < 20; ++k) {
    ASSERT_EQ(reply_cmd(r.send(target(seq++, 45.0f))), GC_CMD_TELEMETRY);
    r.run_ms(50);
  }
  EXPECT_EQ(r.fw.state, GC_STATE_ACTIVE);
  EXPECT_NEAR(r.knee.angle_deg, 45.0f, 1.0f);
  EXPECT_EQ(r.applies, 20u);
}

TEST(Firmware, WatchdogTripsWithinWatchdogMsPlusOneTick) {
  Rig r;
  r.send(frame(GC_CMD_ENABLE));
  r.send(target(1, 30.0f));
  uint32_t t0 = r.now;
  while (r.fw.state == GC_STATE_ACTIVE && r.now - t0 < 1000000) r.run_ms(1);
  EXPECT_EQ(r.fw.state, GC_STATE_SAFE);
  EXPECT_TRUE(r.fw.faults & GC_FAULT_WATCHDOG);
  uint32_t elapsed_us = r.now - t0;
  EXPECT_GT(elapsed_us, 150000u);
  EXPECT_LE(elapsed_us, 151000u);
  EXPECT_EQ(r.fw.watchdog_trips, 1u);
  // In SAFE, targets are refused and ENABLE alone does not recover.
  auto n = r.send(target(2, 30.0f));
  ASSERT_EQ(reply_cmd(n), GC_CMD_NACK);
  EXPECT_EQ(n[4], GC_NACK_NOT_ENABLED);
  EXPECT_EQ(reply_cmd(r.send(frame(GC_CMD_ENABLE))), GC_CMD_NACK);
  EXPECT_EQ(reply_cmd(r.send(frame(GC_CMD_DISABLE))), GC_CMD_STATUS);
  EXPECT_EQ(r.fw.state, GC_STATE_SAFE);
}

TEST(Firmware, RecoveryIsRateLimitedFromTheMeasuredAngle) {
  Rig r(20.0f);
  r.send(frame(GC_CMD_ENABLE));
  r.send(target(1, 20.0f));
  r.run_ms(200);
  ASSERT_EQ(r.fw.state, GC_STATE_SAFE);
  r.knee.angle_deg = 60.0f;  // the wearer moved the compliant joint
  r.run_ms(1);
  r.send(frame(GC_CMD_CLEAR_FAULTS));
  EXPECT_EQ(r.fw.state, GC_STATE_IDLE);
  EXPECT_EQ(r.fw.faults, 0);
  r.send(frame(GC_CMD_ENABLE));
  ASSERT_EQ(r.fw.state, GC_STATE_ACTIVE);
  EXPECT_NEAR(r.fw.setpoint_deg, 60.0f, 0.1f);
  auto t = r.send(target(7, 0.0f));  // any seq after ENABLE; far away
  ASSERT_EQ(reply_cmd(t), GC_CMD_TELEMETRY);
  EXPECT_TRUE(t[3 + 17] & GC_FAULT_RATE_CLAMP);
  r.run_ms(10);
  // The default rate for 10 ms from where the joint was, not a jump to 0.
  const float step = (float)r.fw.config.max_rate_cdps / 100.0f * 0.010f;
  EXPECT_NEAR(r.fw.setpoint_deg, 60.0f - step, 0.6f);
}

TEST(Firmware, TickStampedBeforeTheTargetIsNotAWatchdogTrip) {
  gc_fw_t fw;
  gc_fw_init(&fw, 5000);
  gc_measurement_t m{10.0f, 0.0f, 0.0f, 25.0f};
  gc_fw_tick(&fw, 5000, &m, nullptr);
  auto e = frame(GC_CMD_ENABLE);
  gc_fw_receive(&fw, e.data(), e.size(), 10000);
  gc_fw_tick(&fw, 9990, &m, nullptr);  // the timer read the clock just before the UART ISR
  EXPECT_EQ(fw.state, GC_STATE_ACTIVE);
  gc_fw_tick(&fw, 10000 + 150000 + 1, &m, nullptr);
  EXPECT_EQ(fw.state, GC_STATE_SAFE);
}

TEST(Firmware, StaleSequenceUsesSerialArithmetic) {
  Rig r;
  r.send(frame(GC_CMD_ENABLE));
  EXPECT_EQ(reply_cmd(r.send(target(65535, 30.0f))), GC_CMD_TELEMETRY);
  EXPECT_EQ(reply_cmd(r.send(target(0, 30.0f))), GC_CMD_TELEMETRY);  // wraps: newer
  auto n = r.send(target(65535, 30.0f));
  ASSERT_EQ(reply_cmd(n), GC_CMD_NACK);
  EXPECT_EQ(n[4], GC_NACK_STALE_SEQ);
  EXPECT_EQ(reply_cmd(r.send(target(0x8000, 30.0f))), GC_CMD_NACK);  // half a window ahead
  // ENABLE resets the window.
  r.send(frame(GC_CMD_ENABLE));
  EXPECT_EQ(reply_cmd(r.send(target(5, 30.0f))), GC_CMD_TELEMETRY);
}

TEST(Firmware, OverTemperatureFaultsAndClearsOnlyWhenCool) {
  Rig r;
  r.send(frame(GC_CMD_ENABLE));
  r.knee.temperature_c = 90.0f;
  r.run_ms(1);
  EXPECT_EQ(r.fw.state, GC_STATE_FAULT);
  EXPECT_TRUE(r.fw.faults & GC_FAULT_OVER_TEMP);
  r.send(frame(GC_CMD_CLEAR_FAULTS));
  r.run_ms(1);
  EXPECT_EQ(r.fw.state, GC_STATE_FAULT);  // still hot
  r.knee.temperature_c = 40.0f;
  r.send(frame(GC_CMD_CLEAR_FAULTS));
  r.run_ms(1);
  EXPECT_EQ(r.fw.state, GC_STATE_IDLE);
}

TEST(Firmware, TrackingErrorFaults) {
  Rig r(30.0f);
  r.fw.gains.torque_limit_nm = 0.0f;  // a dead actuator cannot follow
  r.send(frame(GC_CMD_ENABLE));
  uint16_t seq = 1;
  for (int k = 0; k < 30 && r.fw.state == GC_STATE_ACTIVE; ++k) {
    r.send(target(seq++, 100.0f));
    r.run_ms(50);
  }
  EXPECT_EQ(r.fw.state, GC_STATE_FAULT);
  EXPECT_TRUE(r.fw.faults & GC_FAULT_TRACKING);
}

TEST(Firmware, IdleAndFaultGiveZeroTorque) {
  gc_fw_t fw;
  gc_fw_init(&fw, 0);
  gc_measurement_t m{10.0f, 50.0f, 0.0f, 25.0f};
  EXPECT_EQ(gc_fw_tick(&fw, 1000, &m, nullptr), 0.0f);
}

TEST(Firmware, TxOverflowIsCountedNotOverrun) {
  gc_fw_t fw;
  gc_fw_init(&fw, 0);
  auto f = frame(GC_CMD_GET_STATUS);
  for (int i = 0; i < 100; ++i) gc_fw_receive(&fw, f.data(), f.size(), 0);
  EXPECT_LE(fw.tx_len, static_cast<size_t>(GC_TX_CAPACITY));
  EXPECT_GT(fw.tx_overflows, 0u);
}

TEST(Firmware, ConfigValidation) {
  gc_config_t c;
  gc_config_limits_t l;
  gc_config_default(&c);
  gc_config_limits_default(&l);
  EXPECT_TRUE(gc_config_valid(&c, &l));
  c.watchdog_ms = 0;
  EXPECT_FALSE(gc_config_valid(&c, &l));
  gc_config_default(&c);
  c.min_angle_cdeg = c.max_angle_cdeg;
  EXPECT_FALSE(gc_config_valid(&c, &l));
  gc_config_default(&c);
  c.max_rate_cdps = 0;
  EXPECT_FALSE(gc_config_valid(&c, &l));
}

TEST(Firmware, NonFiniteMeasurementFaultsWithZeroTorqueAndIsReported) {
  for (int field = 0; field < 4; ++field) {
    Rig r(30.0f);
    r.send(frame(GC_CMD_ENABLE));
    r.send(target(1, 40.0f));
    r.run_ms(5);
    ASSERT_EQ(r.fw.state, GC_STATE_ACTIVE);
    gc_measurement_t m;
    gc_knee_measure(&r.knee, &m);
    float* f[] = {&m.angle_deg, &m.velocity_dps, &m.torque_nm, &m.temperature_c};
    *f[field] = field % 2 ? INFINITY : NAN;
    r.now += 1000;
    EXPECT_EQ(gc_fw_tick(&r.fw, r.now, &m, nullptr), 0.0f) << field;
    EXPECT_EQ(r.fw.state, GC_STATE_FAULT);
    auto st = r.send(frame(GC_CMD_GET_STATUS));
    ASSERT_EQ(reply_cmd(st), GC_CMD_STATUS);
    EXPECT_EQ(st[3], GC_STATE_FAULT);
    EXPECT_TRUE(st[4] & GC_FAULT_SENSOR);
    // Still lying: CLEAR_FAULTS keeps the fault, ENABLE is refused.
    auto c = r.send(frame(GC_CMD_CLEAR_FAULTS));
    EXPECT_EQ(c[3], GC_STATE_FAULT);
    EXPECT_TRUE(c[4] & GC_FAULT_SENSOR);
    EXPECT_EQ(reply_cmd(r.send(frame(GC_CMD_ENABLE))), GC_CMD_NACK);
    // A good sample again: CLEAR_FAULTS, ENABLE, and the setpoint starts at the real angle.
    r.run_ms(1);
    r.send(frame(GC_CMD_CLEAR_FAULTS));
    EXPECT_EQ(r.fw.state, GC_STATE_IDLE);
    EXPECT_EQ(reply_cmd(r.send(frame(GC_CMD_ENABLE))), GC_CMD_STATUS);
    EXPECT_NEAR(r.fw.setpoint_deg, r.knee.angle_deg, 0.1f);
  }
}

TEST(Firmware, ImplausibleMeasurementIsASensorFault) {
  gc_fw_t fw;
  gc_fw_init(&fw, 0);
  gc_measurement_t m{1e30f, 0.0f, 0.0f, 25.0f};
  EXPECT_EQ(gc_fw_tick(&fw, 1000, &m, nullptr), 0.0f);
  EXPECT_EQ(fw.state, GC_STATE_FAULT);
  EXPECT_TRUE(fw.faults & GC_FAULT_SENSOR);
  EXPECT_EQ(fw.sensor_faults, 1u);
}

// SET_CONFIG payload: watchdog 150 ms, limits 0..50 deg, 500 deg/s.
std::vector<uint8_t> limits_0_50() {
  std::vector<uint8_t> p(GC_LEN_CONFIG);
  gc_put_u16(p.data(), 150);
  gc_put_i16(p.data() + 2, 0);
  gc_put_i16(p.data() + 4, 5000);
  gc_put_u16(p.data() + 6, 50000);
  return p;
}

TEST(Firmware, EnableRefusedWhenTheJointIsOutsideTheLimits) {
  Rig r(60.0f);
  // Limits 0..50 deg, joint at 60: ENABLE would start the setpoint outside them.
  ASSERT_EQ(reply_cmd(r.send(frame(GC_CMD_SET_CONFIG, limits_0_50()))), GC_CMD_CONFIG);
  auto n = r.send(frame(GC_CMD_ENABLE));
  ASSERT_EQ(reply_cmd(n), GC_CMD_NACK);
  EXPECT_EQ(n[4], GC_NACK_OUT_OF_RANGE);
  EXPECT_EQ(r.fw.state, GC_STATE_IDLE);
}

TEST(Firmware, EnableWithinTheMarginStartsAtTheLimit) {
  Rig r(51.0f);
  // Limits 0..50 deg, joint at 51: within the 2 deg margin, so ENABLE starts the setpoint at 50.
  ASSERT_EQ(reply_cmd(r.send(frame(GC_CMD_SET_CONFIG, limits_0_50()))), GC_CMD_CONFIG);
  ASSERT_EQ(reply_cmd(r.send(frame(GC_CMD_ENABLE))), GC_CMD_STATUS);
  EXPECT_EQ(r.fw.state, GC_STATE_ACTIVE);
  EXPECT_NEAR(r.fw.setpoint_deg, 50.0f, 1e-4f);
}

}  // namespace
