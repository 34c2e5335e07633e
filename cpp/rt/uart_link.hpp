// Protocol v1 over a serial port (python/gaitcast/link/uart.py), with the firmware core's framing,
// CRC and payload packing (firmware/core gc_frame, gc_crc16, gc_host): one implementation of the
// wire format on both ends.
#pragma once

#include <deque>
#include <utility>

#include "gc_frame.h"
#include "gc_host.h"
#include "link.hpp"
#include "serial_port.hpp"

namespace gaitcast::rt {

class UartLink : public Link {
 public:
  UartLink(const std::string& port, int baud);
  std::string spec() const override { return "uart:" + port_.path() + "@" + std::to_string(baud_); }
  DeviceStatus enable() override;
  DeviceStatus disable() override;
  DeviceStatus clear_faults() override;
  DeviceStatus get_status() override;
  // SET_CONFIG (IDLE only), then GET_CONFIG: what the device holds after the write.
  gc_host_config_t write_config(std::uint16_t watchdog_ms, double min_deg, double max_deg, double max_rate_dps);
  std::uint16_t send_target(double angle_deg, double velocity_dps, std::uint32_t t_emg_us,
                            std::uint8_t flags) override;
  std::vector<Telemetry> poll() override;
  int fd() const override { return port_.fd(); }

  // Called by the parser for each valid frame (public for the C callback).
  void on_frame(const gc_frame_t& f);

 private:
  gc_frame_t request(std::uint8_t cmd, const std::uint8_t* payload, std::size_t n, std::uint8_t want);
  DeviceStatus status_request(std::uint8_t cmd);
  void write_frame(std::uint8_t cmd, const std::uint8_t* payload, std::size_t n);
  void pump();

  SerialPort port_;
  int baud_;
  gc_parser_t parser_;
  std::uint32_t seen_crc_ = 0, seen_frame_ = 0, seen_garbage_ = 0;
  std::deque<std::pair<std::uint16_t, std::int64_t>> outstanding_;  // seq, host send time (us)
  std::vector<gc_frame_t> replies_;  // answers to blocking commands
  std::vector<Telemetry> telemetry_;
  std::int64_t t_read_us_ = 0;
};

}  // namespace gaitcast::rt
