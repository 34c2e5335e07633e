// The exoskeleton link as the session sees it (python/gaitcast/link/base.py + online/sinks.py):
// blocking commands (enable, disable, clear_faults, get_status) that wait for the device's answer
// and throw LinkError on NACK or silence; send_target and poll that never wait.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace gaitcast::rt {

class LinkError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum DeviceState { kIdle = 0, kActive = 1, kSafe = 2, kFault = 3 };

struct DeviceStatus {
  int state = 0, faults = 0;
  int rx_crc_errors = 0, rx_frame_errors = 0;
};

struct Telemetry {
  std::uint16_t seq = 0;
  std::uint32_t t_emg_us = 0;
  std::optional<std::uint32_t> t_rx_us;  // the device clock; none on CAN (MIT mode has no clock)
  double angle_deg = 0, velocity_dps = 0, torque_nm = 0;
  int state = 0, faults = 0;
  std::int64_t t_host_us = 0;  // when the host read it
};

class Link {
 public:
  virtual ~Link() = default;
  virtual std::string spec() const = 0;
  virtual bool has_device() const { return true; }
  virtual bool is_can() const { return false; }
  // Timeout of the blocking commands (s).
  double timeout_s = 0.5;

  virtual DeviceStatus enable() = 0;
  virtual DeviceStatus disable() = 0;
  virtual DeviceStatus clear_faults() = 0;
  virtual DeviceStatus get_status() = 0;
  // Returns the sequence number; never waits.
  virtual std::uint16_t send_target(double angle_deg, double velocity_dps, std::uint32_t t_emg_us,
                                    std::uint8_t flags) = 0;
  virtual std::vector<Telemetry> poll() = 0;
  // A descriptor that becomes readable when the device answers (-1: none).
  virtual int fd() const { return -1; }
  // The joint's angle from the last ENABLE's answer, where the link has it (CAN's ENTER reply).
  virtual std::optional<double> angle_at_enable() const { return std::nullopt; }

  std::uint64_t sent = 0, received = 0;
  std::map<std::string, std::uint64_t> errors;  // crc, frame, garbage_bytes, nack_<r>, lost, ...
  std::vector<std::int64_t> latencies_us;       // one-way (UART) or round trip (CAN)
  void error(const std::string& kind, std::uint64_t n = 1) {
    if (n) errors[kind] += n;
  }

 protected:
  std::uint16_t next_seq() { return seq_ = static_cast<std::uint16_t>(seq_ + 1); }
  std::uint16_t seq_ = 0;
};

// `none`: nothing leaves the host; targets are numbered and logged.
class NullLink : public Link {
 public:
  std::string spec() const override { return "none"; }
  bool has_device() const override { return false; }
  DeviceStatus enable() override { return {kActive, 0, 0, 0}; }
  DeviceStatus disable() override { return {}; }
  DeviceStatus clear_faults() override { return {}; }
  DeviceStatus get_status() override { return {kActive, 0, 0, 0}; }
  std::uint16_t send_target(double, double, std::uint32_t, std::uint8_t) override {
    ++sent;
    return next_seq();
  }
  std::vector<Telemetry> poll() override { return {}; }
};

}  // namespace gaitcast::rt
