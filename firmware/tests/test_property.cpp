// A sensor that lies, a wire that garbles: a long random drive of the firmware core over both wire
// formats (protocol v1 UART frames, MIT CAN frames) with a fixed seed (issue 17, item 6).
// Invariants, checked at every step:
//   - the torque is finite and within the torque limit (UART) / the motor's torque range (MIT);
//   - in ACTIVE the setpoint and the target are finite and inside the configured joint limits;
//   - every UART reply is a well-formed frame of a device->host command with its exact size, and
//     every MIT reply decodes with the profile's DLC;
//   - a non-finite or implausible measurement puts the device in FAULT with zero torque, and the
//     next STATUS / TELEMETRY reports the sensor fault bit;
//   - (in the ASan/UBSan build, make test-cpp-asan) no sanitizer error.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "gc_firmware.h"
#include "gc_knee.h"
#include "gc_mit.h"

namespace {

int g_reported = 0;
#define VIOLATION(what) \
  do { \
    ++violations; \
    if (g_reported++ < 8) ADD_FAILURE() << "step " << step << ": " << what; \
  } while (0)

constexpr uint32_t kSeed = 20261218u;

float hostile(std::mt19937& rng) {
  static const float kValues[] = {std::numeric_limits<float>::quiet_NaN(),
                                  std::numeric_limits<float>::infinity(),
                                  -std::numeric_limits<float>::infinity(), 1e30f, -1e30f,
                                  std::numeric_limits<float>::max(),
                                  std::numeric_limits<float>::denorm_min(), 0.0f, -0.0f,
                                  5000.0f, -5000.0f};
  return kValues[rng() % (sizeof kValues / sizeof kValues[0])];
}

std::vector<uint8_t> frame(uint8_t cmd, const std::vector<uint8_t>& payload) {
  uint8_t out[GC_FRAME_MAX_BYTES];
  size_t n = gc_frame_build(cmd, payload.data(), payload.size(), out, sizeof out);
  return {out, out + n};
}

// A host command with random (often valid, sometimes out-of-range) fields.
std::vector<uint8_t> random_command(std::mt19937& rng, uint16_t& seq) {
  static const uint8_t kCmds[] = {GC_CMD_PING, GC_CMD_ENABLE, GC_CMD_DISABLE, GC_CMD_CLEAR_FAULTS,
                                  GC_CMD_GET_STATUS, GC_CMD_SET_TARGET, GC_CMD_SET_TARGET,
                                  GC_CMD_SET_TARGET, GC_CMD_SET_TARGET, GC_CMD_GET_CONFIG,
                                  GC_CMD_SET_CONFIG, 0x7F, GC_CMD_TELEMETRY};
  uint8_t cmd = kCmds[rng() % sizeof kCmds];
  std::vector<uint8_t> p;
  switch (cmd) {
    case GC_CMD_PING:
      p.resize(GC_LEN_PING);
      gc_put_u32(p.data(), rng());
      break;
    case GC_CMD_SET_TARGET: {
      p.resize(GC_LEN_SET_TARGET);
      seq = static_cast<uint16_t>(seq + ((rng() % 8 == 0) ? rng() : 1u));
      gc_put_u16(p.data(), seq);
      gc_put_u32(p.data() + 2, rng());
      gc_put_i16(p.data() + 6, static_cast<int16_t>(rng()));  // anywhere in +-327 deg
      gc_put_i16(p.data() + 8, static_cast<int16_t>(rng()));
      p[10] = static_cast<uint8_t>(rng());
      break;
    }
    case GC_CMD_SET_CONFIG: {
      p.resize(GC_LEN_CONFIG);
      bool sane = rng() % 2;
      int16_t lo = sane ? static_cast<int16_t>(-1000 + static_cast<int>(rng() % 6000))
                        : static_cast<int16_t>(rng());
      int16_t hi = sane ? static_cast<int16_t>(lo + 1 + static_cast<int>(rng() % 9000))
                        : static_cast<int16_t>(rng());
      gc_put_u16(p.data(), static_cast<uint16_t>(sane ? 10 + rng() % 500 : rng()));
      gc_put_i16(p.data() + 2, lo);
      gc_put_i16(p.data() + 4, hi);
      gc_put_u16(p.data() + 6, static_cast<uint16_t>(sane ? 100 + rng() % 80000 : rng()));
      break;
    }
    default:
      break;
  }
  if (rng() % 20 == 0) p.push_back(static_cast<uint8_t>(rng()));  // a bad length
  return frame(cmd, p);
}

void mutate(std::mt19937& rng, std::vector<uint8_t>& b) {
  switch (rng() % 4) {
    case 0:
      if (!b.empty()) b[rng() % b.size()] ^= static_cast<uint8_t>(1u << (rng() % 8));
      break;
    case 1:
      if (!b.empty()) b.resize(rng() % b.size());
      break;
    case 2:
      b.insert(b.begin() + static_cast<long>(rng() % (b.size() + 1)), static_cast<uint8_t>(rng()));
      break;
    default:
      if (!b.empty()) b[rng() % b.size()] = static_cast<uint8_t>(rng());
      break;
  }
}

size_t reply_size(uint8_t cmd) {
  switch (cmd) {
    case GC_CMD_PONG: return GC_LEN_PONG;
    case GC_CMD_STATUS: return GC_LEN_STATUS;
    case GC_CMD_TELEMETRY: return GC_LEN_TELEMETRY;
    case GC_CMD_CONFIG: return GC_LEN_CONFIG;
    case GC_CMD_NACK: return GC_LEN_NACK;
    default: return 0;
  }
}

struct Replies {
  gc_parser_t parser;
  size_t frames = 0, bad = 0, sensor_reports = 0;
  int expect_sensor = 0;  // the device's sensor bit while the replies were made; -1 unknown
};

void on_reply(void* ctx, const gc_frame_t* f) {
  auto* r = static_cast<Replies*>(ctx);
  ++r->frames;
  size_t want = reply_size(f->cmd);
  if (want == 0 || f->payload_len != want) {
    ++r->bad;
    ADD_FAILURE() << "bad reply cmd";
    return;
  }
  uint8_t faults = 0, state = 0;
  if (f->cmd == GC_CMD_STATUS) {
    state = f->payload[0];
    faults = f->payload[1];
  } else if (f->cmd == GC_CMD_TELEMETRY) {
    state = f->payload[16];
    faults = f->payload[17];
  } else {
    return;
  }
  if (state > GC_STATE_FAULT) ++r->bad;
  bool sensor = (faults & GC_FAULT_SENSOR) != 0;
  if (sensor) {
    ++r->sensor_reports;
    if (state != GC_STATE_FAULT) ++r->bad;  // the bit is sticky; the state is FAULT with it
  }
  if (r->expect_sensor >= 0 && sensor != (r->expect_sensor == 1) && r->bad++ < 5) ADD_FAILURE() << "sensor bit " << sensor << " cmd " << int(f->cmd) << " state " << int(state);  // reported until CLEAR_FAULTS, and only then
}

TEST(Property, UartFirmwareUnderHostileMeasurementsAndBytes) {
  std::mt19937 rng(kSeed);
  gc_fw_t fw;
  uint32_t now = 1000;
  gc_fw_init(&fw, now);
  gc_knee_params_t kp;
  gc_knee_params_default(&kp);
  gc_knee_t knee;
  gc_knee_init(&knee, &kp, 30.0f);
  Replies rep;
  gc_parser_init(&rep.parser);
  uint16_t seq = 0;
  size_t bytes_in = 0, hostile_ticks = 0, active_ticks = 0, violations = 0;
  const float lim = fw.gains.torque_limit_nm;
  uint8_t out[GC_TX_CAPACITY];
  for (int step = 0; step < 1800000; ++step) {
    unsigned what = rng() % 16;
    if (what < 9) {  // a controller tick, sometimes with a lying sensor
      now += 1000;
      gc_measurement_t m;
      gc_knee_measure(&knee, &m);
      bool bad = rng() % 50 == 0;
      if (bad) {
        float* fields[] = {&m.angle_deg, &m.velocity_dps, &m.torque_nm, &m.temperature_c};
        *fields[rng() % 4] = hostile(rng);
        if (rng() % 4 == 0) *fields[rng() % 4] = hostile(rng);
      }
      bool valid = gc_measurement_valid(&m, &fw.gains);
      float torque = gc_fw_tick(&fw, now, &m, nullptr);
      if (!valid) {
        ++hostile_ticks;
        if (fw.state != GC_STATE_FAULT || !(fw.faults & GC_FAULT_SENSOR) || torque != 0.0f)
          VIOLATION("bad measurement not FAULT state=" << int(fw.state) << " torque=" << torque);
      }
      if (!std::isfinite(torque) || std::fabs(torque) > lim) VIOLATION("torque " << torque);
      if (fw.state == GC_STATE_ACTIVE) {
        ++active_ticks;
        float lo = fw.config.min_angle_cdeg / 100.0f, hi = fw.config.max_angle_cdeg / 100.0f;
        if (!std::isfinite(fw.setpoint_deg) || fw.setpoint_deg < lo - 1e-3f ||
            fw.setpoint_deg > hi + 1e-3f || !std::isfinite(fw.target_deg) ||
            fw.target_deg < lo - 1e-3f || fw.target_deg > hi + 1e-3f)
          VIOLATION("setpoint " << fw.setpoint_deg << " target " << fw.target_deg << " in " << lo << ".." << hi);
      }
      gc_knee_step(&knee, torque, 0.001f);
      if (rng() % 5000 == 0) gc_knee_init(&knee, &kp, static_cast<float>(rng() % 120));
    } else {  // bytes from the host: commands, mutated commands, noise
      std::vector<uint8_t> b;
      unsigned k = rng() % 10;
      if (k < 6) {
        b = random_command(rng, seq);
      } else if (k < 9) {
        b = random_command(rng, seq);
        mutate(rng, b);
        if (rng() % 2) mutate(rng, b);
      } else {
        b.resize(rng() % 80);
        for (auto& x : b) x = static_cast<uint8_t>(rng() % 3 ? rng() : GC_FRAME_HEAD);
      }
      // Any split of the bytes, at the same time stamp. The replies to a chunk must report the
      // sensor bit iff the device had it before and after the chunk (unknown when it changed).
      size_t i = 0;
      while (i < b.size()) {
        size_t n = 1 + rng() % b.size();
        n = n > b.size() - i ? b.size() - i : n;
        int before = (fw.faults & GC_FAULT_SENSOR) != 0;
        gc_fw_receive(&fw, b.data() + i, n, now);
        int after = (fw.faults & GC_FAULT_SENSOR) != 0;
        i += n;
        size_t got = gc_fw_take_tx(&fw, out, sizeof out);
        rep.expect_sensor = before == after ? before : -1;
        size_t garbage = rep.parser.garbage_bytes;
        size_t errs = rep.parser.crc_errors + rep.parser.frame_errors;
        gc_parser_feed(&rep.parser, out, got, on_reply, &rep);
        if (rep.parser.garbage_bytes != garbage ||
            rep.parser.crc_errors + rep.parser.frame_errors != errs || rep.parser.n != 0)
          VIOLATION("reply bytes not frames");  // every reply byte belongs to a well-formed frame
      }
      bytes_in += b.size();
    }
  }
  EXPECT_EQ(violations, 0u);
  EXPECT_EQ(rep.bad, 0u);
  // The drive reached the states it is meant to test.
  EXPECT_GT(hostile_ticks, 1000u);
  EXPECT_GT(active_ticks, 10000u);
  EXPECT_GT(rep.sensor_reports, 100u);
  EXPECT_GT(fw.targets_accepted, 1000u);
  EXPECT_GT(bytes_in, 1000000u);
  RecordProperty("uart_bytes", static_cast<int>(bytes_in));
}

TEST(Property, MitMotorUnderHostileMeasurementsAndFrames) {
  std::mt19937 rng(kSeed + 1);
  const gc_mit_range_t r = {-12.5, 12.5, -50, 50, -18, 18, 0, 500, 0, 5, 21, 9, 0.819};
  size_t violations = 0, frames = 0, hostile_steps = 0;
  for (int profile : {GC_MIT_LEGACY, GC_MIT_CUBEMARS_V3}) {
    gc_mit_motor_t m;
    uint32_t now = 0;
    gc_mit_motor_init(&m, profile, &r, 1, 100000, now);
    double pos = 0.5, vel = 0.0;
    for (int step = 0; step < 1200000; ++step) {
      now += 1000;
      bool bad = rng() % 40 == 0;
      double p = bad && rng() % 2 ? hostile(rng) : pos;
      double v = bad && rng() % 2 ? hostile(rng) : vel;
      if (bad && p == pos && v == vel) p = std::numeric_limits<double>::quiet_NaN();
      bad = !(std::fabs(p) <= GC_MIT_SENSOR_MAX_POS_RAD && std::fabs(v) <= GC_MIT_SENSOR_MAX_VEL_RAD_S);
      if (rng() % 3 == 0) {  // a frame: a packed command, a special, or noise of any DLC
        uint8_t data[8];
        unsigned dlc = 8;
        unsigned k = rng() % 6;
        if (k < 3) {
          gc_mit_cmd_t c = {(rng() % 10 == 0) ? hostile(rng) : (rng() % 2000) / 80.0 - 12.5,
                            (rng() % 200) / 2.0 - 50, (rng() % 500) * 1.0, (rng() % 50) / 10.0,
                            (rng() % 36) - 18.0};
          gc_mit_pack_cmd(profile, &r, &c, data);
        } else if (k < 5) {
          std::memset(data, 0xFF, 8);
          data[7] = static_cast<uint8_t>(0xFC + rng() % 4);
        } else {
          dlc = rng() % 9;
          for (auto& x : data) x = static_cast<uint8_t>(rng());
        }
        int answered = gc_mit_motor_receive(&m, data, dlc, p, now);
        if (answered) {
          ++frames;
          uint8_t out[8];
          unsigned n = gc_mit_motor_reply(&m, p, v, (rng() % 2) ? hostile(rng) : 1.0,
                                          (rng() % 8) ? 30.0 : hostile(rng), 80.0, 1, out);
          uint8_t id = 0;
          gc_mit_reply_t back{};
          if (n != 8 || gc_mit_unpack_reply(profile, &r, out, n, &id, &back) != 0) VIOLATION("reply dlc " << n);
          if (!std::isfinite(back.p) || !std::isfinite(back.v) || !std::isfinite(back.t)) VIOLATION("reply not finite");
          if (profile == GC_MIT_LEGACY && id != 1) VIOLATION("reply id");
          if (m.encoder_fault && back.error != GC_MIT_ERROR_ENCODER) VIOLATION("error byte " << int(back.error));
        }
      }
      double t = gc_mit_motor_torque(&m, p, v, now);
      if (bad) ++hostile_steps;
      if (!std::isfinite(t) || t < r.t_min || t > r.t_max) VIOLATION("mit torque " << t);
      if (bad && (t != 0.0 || !m.encoder_fault)) VIOLATION("mit bad p=" << p << " v=" << v << " t=" << t << " fault=" << int(m.encoder_fault));
      // A plant of sorts, so the valid measurements wander.
      vel = 0.9 * vel + 0.01 * t;
      pos += vel * 0.001;
      if (pos > 12.0 || pos < -12.0) pos = 0.0, vel = 0.0;
    }
  }
  EXPECT_EQ(violations, 0u);
  EXPECT_GT(frames, 100000u);
  EXPECT_GT(hostile_steps, 10000u);
}

}  // namespace
