#include "can_link.hpp"

#include <cmath>
#include <ctime>
#include <stdexcept>
#include <unistd.h>

#include "clock.hpp"
#include "gc_firmware.h"

namespace gaitcast::rt {
namespace {

constexpr double kPi = 3.14159265358979323846;
const std::uint8_t kEnter[8] = {0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFC};
const std::uint8_t kExit[8] = {0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFD};
constexpr int kJointClamp = 1 << 1, kRateClamp = 1 << 2, kWatchdog = 1 << 0, kOverTemp = 1 << 4;

gc_mit_range_t make(double p, double v, double t, double pole_pairs, double gear, double kt) {
  return {-p, p, -v, v, -t, t, 0.0, 500.0, 0.0, 5.0, pole_pairs, gear, kt};
}

}  // namespace

gc_mit_range_t motor_range(const std::string& m) {
  // As gaitcast.link.mit.MOTORS (legacy firmware tables; nominal upload-message constants).
  if (m == "AK80-9") return make(12.5, 50, 18, 21, 9, 0.091 * 9);
  if (m == "AK60-6") return make(12.5, 45, 15, 14, 6, 0.078 * 6);
  if (m == "AK70-10") return make(12.5, 50, 25, 21, 10, 0.095 * 10);
  if (m == "AK10-9") return make(12.5, 50, 65, 21, 9, 0.16 * 9);
  throw std::runtime_error("unknown motor model '" + m + "': choose one of AK80-9, AK60-6, AK70-10, AK10-9");
}

CanLink::CanLink(std::unique_ptr<CanBus> bus, const CanOptions& opt, const std::string& candump_path)
    : bus_(std::move(bus)), opt_(opt) {
  if (opt.profile == "legacy") profile_ = GC_MIT_LEGACY;
  else if (opt.profile == "cubemars_v3") profile_ = GC_MIT_CUBEMARS_V3;
  else throw std::runtime_error("unknown CAN profile '" + opt.profile + "': use legacy or cubemars_v3");
  if (opt.motor_id < 0 || opt.motor_id > 0x7F) throw std::runtime_error("motor id must be in 0..127");
  if (!(std::isfinite(opt.gear_ratio) && opt.gear_ratio != 0))
    throw std::runtime_error("gear ratio must be finite and non-zero");
  range_ = motor_range(opt.motor);
  if (!(opt.kp >= range_.kp_min && opt.kp <= range_.kp_max && opt.kd >= range_.kd_min && opt.kd <= range_.kd_max))
    throw std::runtime_error("kp/kd outside the motor's Kp 0..500, Kd 0..5");
  const auto id = static_cast<std::uint8_t>(opt.motor_id);
  cmd_id_ = gc_mit_cmd_id(profile_, id);
  reply_id_ = gc_mit_reply_id(profile_, id);
  cmd_ext_ = reply_ext_ = profile_ == GC_MIT_CUBEMARS_V3;
  // The device's configuration defaults, applied on the host: the firmware core's own numbers,
  // so host and device agree on the limits.
  gc_config_t cfg;
  gc_config_default(&cfg);
  wd_ms_ = cfg.watchdog_ms;
  min_deg_ = cfg.min_angle_cdeg / 100.0;
  max_deg_ = cfg.max_angle_cdeg / 100.0;
  max_rate_dps_ = cfg.max_rate_cdps / 100.0;
  if (!candump_path.empty()) candump_ = std::fopen(candump_path.c_str(), "w");
}

CanLink::~CanLink() {
  if (candump_) std::fclose(candump_);
}

double CanLink::to_knee(double motor_rad) const { return (motor_rad - opt_.offset_rad) / opt_.gear_ratio * 180.0 / kPi; }

void CanLink::log_frame(const CanFrame& f, bool tx) {
  if (!candump_) return;
  timespec ts;
  clock_gettime(CLOCK_REALTIME, &ts);
  std::fprintf(candump_, "(%lld.%06ld) can0 ", static_cast<long long>(ts.tv_sec), ts.tv_nsec / 1000);
  std::fprintf(candump_, f.ext ? "%08X#" : "%03X#", f.id);
  for (unsigned i = 0; i < f.dlc; ++i) std::fprintf(candump_, "%02X", f.data[i]);
  std::fprintf(candump_, tx ? " T\n" : " R\n");
}

void CanLink::send_frame(const std::uint8_t data[8]) {
  CanFrame f;
  f.id = cmd_id_;
  f.ext = cmd_ext_;
  f.dlc = 8;
  std::copy(data, data + 8, f.data);
  try {
    bus_->send(f);
  } catch (const LinkError&) {
    error("io");
    throw;
  }
  log_frame(f, true);
  ++sent;
}

std::vector<CanLink::Reply> CanLink::recv_replies() {
  std::vector<Reply> out;
  std::vector<CanFrame> frames;
  try {
    frames = bus_->recv_all();
  } catch (const LinkError&) {
    error("io");
    throw;
  }
  if (bus_->bus_off > bus_off_seen_) {
    error("bus_off", bus_->bus_off - bus_off_seen_);
    bus_off_seen_ = bus_->bus_off;
  }
  const std::int64_t t = now_us();
  for (const auto& f : frames) {
    log_frame(f, false);
    if (f.rtr || f.id != reply_id_ || f.ext != reply_ext_) continue;
    if (profile_ == GC_MIT_LEGACY && (f.dlc < 1 || f.data[0] != opt_.motor_id)) continue;
    Reply r{};
    std::uint8_t mid = 0;
    if (gc_mit_unpack_reply(profile_, &range_, f.data, f.dlc, &mid, &r.r) != 0) {
      error("frame");
      continue;
    }
    r.t_us = t;
    last_measured_ = to_knee(r.r.p);
    ++received;
    last_heard_us_ = t;
    out.push_back(r);
  }
  return out;
}

gc_mit_reply_t CanLink::exchange(const std::uint8_t data[8]) {
  for (const auto& tel : poll()) telemetry_.push_back(tel);  // account for what is in flight
  std::size_t before = outstanding_.size();
  send_frame(data);
  const std::int64_t deadline = now_us() + static_cast<std::int64_t>(timeout_s * 1e6);
  while (now_us() < deadline) {
    for (const auto& rep : recv_replies()) {
      if (!outstanding_.empty() && before) {
        match(rep);  // a late answer to a target
        --before;
        continue;
      }
      return rep.r;
    }
    usleep(200);
  }
  error("timeout");
  char ms[32];
  std::snprintf(ms, sizeof ms, "%.0f", timeout_s * 1000);
  throw LinkError("no answer from motor " + std::to_string(opt_.motor_id) + " on " + bus_->name() + " within " + ms +
                  " ms: is it powered, on this bus, with this ID and profile (" + opt_.profile + ")?");
}

void CanLink::check_faults(const gc_mit_reply_t& r) {
  const bool hot = r.error == 1 || r.temperature_c > 80.0;  // a 6-byte legacy reply reads 0 degC
  if (hot) {
    faults_ |= kOverTemp;
    state_ = kFault;
  }
}

DeviceStatus CanLink::enable() {
  if (state_ == kSafe || state_ == kFault)
    throw LinkError(std::string("cannot enable in ") + (state_ == kSafe ? "SAFE" : "FAULT") + ": clear_faults() first");
  const gc_mit_reply_t rep = exchange(kEnter);
  check_faults(rep);
  if (state_ == kFault) throw LinkError("motor reports over-temperature: let it cool, then clear_faults() (refused)");
  const double angle = to_knee(rep.p);
  // As the firmware refuses ENABLE outside its limits by more than GC_ENABLE_MARGIN_CDEG (NACK 4):
  // the motor goes limp again. Inside the margin the setpoint starts at the nearest limit.
  const double margin = GC_ENABLE_MARGIN_CDEG / 100.0;
  if (!(angle >= min_deg_ - margin && angle <= max_deg_ + margin)) {
    try {
      exchange(kExit);
    } catch (const LinkError&) {
    }
    char b[160];
    std::snprintf(b, sizeof b, "ENABLE refused (NACK out of range): the measured angle %.2f deg lies outside the "
                  "limits %g..%g deg", angle, min_deg_, max_deg_);
    throw LinkError(b);
  }
  state_ = kActive;
  outstanding_.clear();
  angle_at_enable_ = std::min(std::max(angle, min_deg_), max_deg_);
  last_cmd_angle_ = angle_at_enable_;  // rate-limit from the measured angle
  last_cmd_us_ = now_us();
  return status();
}

void CanLink::set_limits(double watchdog_ms, double min_deg, double max_deg, double max_rate_dps) {
  if (state_ != kIdle) throw LinkError("the limits are set in IDLE only: disable() first");
  if (!(watchdog_ms >= 10 && watchdog_ms <= 10000 && min_deg < max_deg && max_rate_dps >= 1.0))
    throw LinkError("invalid limits: need watchdog 10..10000 ms, min < max, max_rate >= 1 deg/s");
  wd_ms_ = watchdog_ms;
  min_deg_ = min_deg;
  max_deg_ = max_deg;
  max_rate_dps_ = max_rate_dps;
}

std::pair<double, double> CanLink::motor_knee_range() const {
  const double a = to_knee(range_.p_min), b = to_knee(range_.p_max);
  return {std::min(a, b), std::max(a, b)};
}

DeviceStatus CanLink::disable() {
  exchange(kExit);
  if (state_ == kActive) state_ = kIdle;
  return status();
}

DeviceStatus CanLink::clear_faults() {
  faults_ = 0;
  if (state_ == kSafe || state_ == kFault) state_ = kIdle;
  return status();
}

DeviceStatus CanLink::get_status() {
  // The last command again when active (idempotent); a zero-gain command otherwise.
  std::uint8_t data[8];
  if (state_ == kActive && have_last_frame_) {
    std::copy(last_frame_, last_frame_ + 8, data);
  } else {
    gc_mit_cmd_t c{0, 0, 0, 0, 0};
    gc_mit_pack_cmd(profile_, &range_, &c, data);
  }
  check_faults(exchange(data));
  return status();
}

std::uint16_t CanLink::send_target(double angle_deg, double velocity_dps, std::uint32_t t_emg_us, std::uint8_t) {
  if (!(std::isfinite(angle_deg) && std::isfinite(velocity_dps))) throw LinkError("target angle is not finite");
  const std::uint16_t seq = next_seq();
  check_watchdog();
  const std::int64_t t = now_us();
  if (state_ != kActive) {
    error("nack_3");  // as the UART device would NACK: nothing is sent
    return seq;
  }
  int clamp = 0;
  double a = std::min(std::max(angle_deg, min_deg_), max_deg_);
  if (a != angle_deg) clamp |= kJointClamp;
  const double v = std::min(std::max(velocity_dps, -max_rate_dps_), max_rate_dps_);
  if (v != velocity_dps) clamp |= kRateClamp;
  const double dt = std::max<double>(static_cast<double>(wrap_diff_us(static_cast<std::uint32_t>(t),
                                                                       static_cast<std::uint32_t>(last_cmd_us_))),
                                     1000.0) / 1e6;
  const double step = max_rate_dps_ * dt;
  const double prev = last_cmd_angle_ ? *last_cmd_angle_ : a;
  if (std::fabs(a - prev) > step) {
    a = prev + std::copysign(step, a - prev);
    clamp |= kRateClamp;
  }
  gc_mit_cmd_t c{opt_.gear_ratio * a * kPi / 180.0 + opt_.offset_rad, opt_.gear_ratio * v * kPi / 180.0, opt_.kp, opt_.kd, 0.0};
  std::uint8_t data[8];
  gc_mit_pack_cmd(profile_, &range_, &c, data);
  outstanding_.push_back({seq, t_emg_us, t, clamp});
  if (outstanding_.size() > 256) outstanding_.pop_front();
  send_frame(data);
  std::copy(data, data + 8, last_frame_);
  have_last_frame_ = true;
  last_cmd_angle_ = a;
  last_cmd_us_ = t;
  return seq;
}

void CanLink::match(const Reply& rep) {
  if (outstanding_.empty()) {
    error("unmatched");
    return;
  }
  const Outstanding o = outstanding_.front();
  outstanding_.pop_front();
  latencies_us.push_back(rep.t_us - o.t_send);
  check_faults(rep.r);
  faults_ = (faults_ & ~(kJointClamp | kRateClamp)) | o.clamp;
  Telemetry tel;
  tel.seq = o.seq;
  tel.t_emg_us = o.t_emg;
  tel.angle_deg = to_knee(rep.r.p);
  tel.velocity_dps = rep.r.v / opt_.gear_ratio * 180.0 / kPi;
  tel.torque_nm = rep.r.t * opt_.gear_ratio;
  tel.state = state_;
  tel.faults = faults_;
  tel.t_host_us = rep.t_us;
  telemetry_.push_back(tel);
}

void CanLink::check_watchdog() {
  // Protocol v1's watchdog on the host: ACTIVE -> SAFE when no target was sent, or sent targets
  // stayed unanswered, for watchdog_ms (the motor went limp meanwhile: its own timeout).
  if (state_ != kActive) return;
  const std::int64_t now = now_us();
  const bool idle = now - last_cmd_us_ > wd_ms_ * 1000;
  const bool unanswered = !outstanding_.empty() && (last_heard_us_ < 0 || now - last_heard_us_ > wd_ms_ * 1000);
  if (idle || unanswered) {
    state_ = kSafe;
    faults_ |= kWatchdog;
  }
}

std::vector<Telemetry> CanLink::poll() {
  for (const auto& rep : recv_replies()) match(rep);
  check_watchdog();
  std::vector<Telemetry> out;
  out.swap(telemetry_);
  return out;
}

}  // namespace gaitcast::rt
