// MIT mode of an AK-series actuator over CAN (python/gaitcast/link/can.py), packed and unpacked
// by the firmware core's gc_mit (one implementation of the wire format on both ends).
//
// MIT mode has no sequence numbers, device time stamps or states, so the link supplies them on
// the host: replies are matched first-in first-out to the targets sent; joint limits, the rate
// limit (from the angle of the ENTER reply: no jump) and protocol v1's watchdog are applied here,
// with the firmware core's defaults until set_limits() gives the bundle's (preflight.cpp), as
// gaitcast.link.CanLink.set_config does for `gaitcast run`.
#pragma once

#include <cmath>
#include <cstdio>
#include <deque>
#include <memory>

#include "can_bus.hpp"
#include "gc_mit.h"
#include "link.hpp"

namespace gaitcast::rt {

struct CanOptions {
  std::string profile = "legacy";  // legacy | cubemars_v3
  std::string motor = "AK80-9";
  int motor_id = 1;
  double gear_ratio = 1.0, offset_rad = 0.0;  // knee <-> motor transmission
  double kp = 100.0, kd = 2.0;
};

// The published MIT ranges of a motor model (docs/protocol.md §7); throws std::runtime_error.
gc_mit_range_t motor_range(const std::string& model);

class CanLink : public Link {
 public:
  CanLink(std::unique_ptr<CanBus> bus, const CanOptions& opt, const std::string& candump_path = "");
  ~CanLink() override;
  std::string spec() const override { return "can:" + bus_->name(); }
  bool is_can() const override { return true; }
  DeviceStatus enable() override;
  DeviceStatus disable() override;
  DeviceStatus clear_faults() override;
  DeviceStatus get_status() override;
  std::uint16_t send_target(double angle_deg, double velocity_dps, std::uint32_t t_emg_us,
                            std::uint8_t flags) override;
  std::vector<Telemetry> poll() override;
  int fd() const override { return bus_->fd(); }
  std::optional<double> angle_at_enable() const override { return angle_at_enable_; }
  // The host-side configuration, in IDLE only (MIT mode has no configuration frame). Throws LinkError.
  void set_limits(double watchdog_ms, double min_deg, double max_deg, double max_rate_dps);
  double watchdog_ms() const { return wd_ms_; }
  double min_deg() const { return min_deg_; }
  double max_deg() const { return max_deg_; }
  double max_rate_dps() const { return max_rate_dps_; }
  // The knee angles the motor's MIT position field can express, through gear ratio and offset.
  std::pair<double, double> motor_knee_range() const;
  double gear_turn_deg() const { return 360.0 / std::fabs(opt_.gear_ratio); }
  // The knee angle of the last reply (any command), if one came.
  std::optional<double> last_measured_deg() const { return last_measured_; }

 private:
  struct Reply {
    gc_mit_reply_t r;
    std::int64_t t_us;
  };
  struct Outstanding {
    std::uint16_t seq;
    std::uint32_t t_emg;
    std::int64_t t_send;
    int clamp;
  };
  void send_frame(const std::uint8_t data[8]);
  std::vector<Reply> recv_replies();
  gc_mit_reply_t exchange(const std::uint8_t data[8]);
  void match(const Reply& rep);
  void check_faults(const gc_mit_reply_t& r);
  void check_watchdog();
  void log_frame(const CanFrame& f, bool tx);
  DeviceStatus status() const { return {state_, faults_, static_cast<int>(errors.count("crc") ? errors.at("crc") : 0), 0}; }
  double to_knee(double motor_rad) const;

  std::unique_ptr<CanBus> bus_;
  CanOptions opt_;
  int profile_;
  gc_mit_range_t range_;
  std::uint32_t cmd_id_, reply_id_;
  bool cmd_ext_, reply_ext_;
  int state_ = 0, faults_ = 0;
  // The device's configuration, applied on the host (gc_config_default: watchdog, joint limits, rate).
  double wd_ms_ = 0, min_deg_ = 0, max_deg_ = 0, max_rate_dps_ = 0;
  std::deque<Outstanding> outstanding_;
  std::optional<double> last_cmd_angle_, angle_at_enable_, last_measured_;
  std::int64_t last_cmd_us_ = 0, last_heard_us_ = -1;
  bool have_last_frame_ = false;
  std::uint8_t last_frame_[8] = {};
  std::vector<Telemetry> telemetry_;
  std::FILE* candump_ = nullptr;
  std::uint64_t bus_off_seen_ = 0;
};

}  // namespace gaitcast::rt
