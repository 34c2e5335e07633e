#include "uart_link.hpp"

#include <algorithm>
#include <cstdio>

#include "clock.hpp"
#include "gc_firmware.h"
#include "gc_host.h"

namespace gaitcast::rt {
namespace {

constexpr std::size_t kOutstandingMax = 256;  // targets without TELEMETRY are forgotten after this

const char* command_name(std::uint8_t cmd) {
  switch (cmd) {
    case GC_CMD_PING: return "PING";
    case GC_CMD_ENABLE: return "ENABLE";
    case GC_CMD_DISABLE: return "DISABLE";
    case GC_CMD_CLEAR_FAULTS: return "CLEAR_FAULTS";
    case GC_CMD_GET_STATUS: return "GET_STATUS";
    case GC_CMD_SET_TARGET: return "SET_TARGET";
    case GC_CMD_GET_CONFIG: return "GET_CONFIG";
    case GC_CMD_SET_CONFIG: return "SET_CONFIG";
    default: return "command";
  }
}

const char* nack_name(int reason) {
  switch (reason) {
    case GC_NACK_UNKNOWN_CMD: return "unknown command";
    case GC_NACK_BAD_LENGTH: return "bad length";
    case GC_NACK_NOT_ENABLED: return "not enabled";
    case GC_NACK_OUT_OF_RANGE: return "out of range";
    case GC_NACK_STALE_SEQ: return "stale sequence number";
    default: return "unknown reason";
  }
}

// a is before b in 16-bit serial arithmetic.
bool older(std::uint16_t a, std::uint16_t b) {
  const unsigned d = static_cast<std::uint16_t>(b - a);
  return d > 0 && d < 0x8000;
}

void frame_cb(void* ctx, const gc_frame_t* f) { static_cast<UartLink*>(ctx)->on_frame(*f); }

}  // namespace

UartLink::UartLink(const std::string& port, int baud) : port_(port, baud), baud_(baud) { gc_parser_init(&parser_); }

void UartLink::write_frame(std::uint8_t cmd, const std::uint8_t* payload, std::size_t n) {
  std::uint8_t buf[GC_FRAME_MAX_BYTES];
  const std::size_t k = gc_frame_build(cmd, payload, n, buf, sizeof buf);
  try {
    port_.write_all(buf, k);  // one frame, one write: a pty or UART driver buffers it
  } catch (const LinkError&) {
    error("io");
    throw;
  }
  ++sent;
}

void UartLink::on_frame(const gc_frame_t& f) {
  ++received;
  if (f.cmd == GC_CMD_TELEMETRY) {
    gc_telemetry_t t;
    if (gc_host_parse_telemetry(&f, &t) != 0) {
      error("unknown_reply");
      return;
    }
    auto it = std::find_if(outstanding_.begin(), outstanding_.end(), [&](const auto& o) { return o.first == t.seq; });
    if (it == outstanding_.end()) {
      error("unmatched");
    } else {
      const std::int64_t sent_us = it->second;
      outstanding_.erase(it);
      // The device answers in order: older targets still waiting were lost.
      while (!outstanding_.empty() && older(outstanding_.front().first, t.seq)) {
        outstanding_.pop_front();
        error("lost");
      }
      latencies_us.push_back(wrap_diff_us(t.t_rx_us, static_cast<std::uint32_t>(sent_us)));
    }
    Telemetry out;
    out.seq = t.seq;
    out.t_emg_us = t.t_emg_us;
    out.t_rx_us = t.t_rx_us;
    out.angle_deg = t.angle_deg;
    out.velocity_dps = t.velocity_dps;
    out.torque_nm = t.torque_nm;
    out.state = t.state;
    out.faults = t.faults;
    out.t_host_us = t_read_us_;
    telemetry_.push_back(out);
    return;
  }
  if (f.cmd == GC_CMD_NACK) {
    gc_nack_t n;
    if (gc_host_parse_nack(&f, &n) == 0 && n.cmd == GC_CMD_SET_TARGET) {
      // A NACK names no seq: the refused target is counted lost once a newer TELEMETRY arrives.
      error("nack_" + std::to_string(n.reason));
      return;
    }
  }
  replies_.push_back(f);
}

void UartLink::pump() {
  std::uint8_t buf[4096];
  for (;;) {
    std::size_t n;
    try {
      n = port_.read_some(buf, sizeof buf);
    } catch (const LinkError&) {
      error("io");
      throw;
    }
    if (n == 0) break;
    t_read_us_ = now_us();
    gc_parser_feed(&parser_, buf, n, frame_cb, this);
    if (n < sizeof buf) break;
  }
  error("crc", parser_.crc_errors - seen_crc_);
  error("frame", parser_.frame_errors - seen_frame_);
  error("garbage_bytes", parser_.garbage_bytes - seen_garbage_);
  seen_crc_ = parser_.crc_errors;
  seen_frame_ = parser_.frame_errors;
  seen_garbage_ = parser_.garbage_bytes;
}

gc_frame_t UartLink::request(std::uint8_t cmd, const std::uint8_t* payload, std::size_t n, std::uint8_t want) {
  replies_.clear();
  write_frame(cmd, payload, n);
  const std::int64_t deadline = now_us() + static_cast<std::int64_t>(timeout_s * 1e6);
  for (;;) {
    pump();
    for (std::size_t i = 0; i < replies_.size(); ++i) {
      const gc_frame_t f = replies_[i];
      if (f.cmd == want) {
        replies_.erase(replies_.begin() + static_cast<long>(i));
        return f;
      }
      gc_nack_t nk;
      if (gc_host_parse_nack(&f, &nk) == 0 && nk.cmd == cmd) {
        replies_.erase(replies_.begin() + static_cast<long>(i));
        throw LinkError(std::string("device refused ") + command_name(cmd) + ": NACK " + command_name(cmd) + ": " +
                        nack_name(nk.reason));
      }
    }
    const std::int64_t left = deadline - now_us();
    if (left <= 0) {
      error("timeout");
      char msg[64];
      std::snprintf(msg, sizeof msg, "%.0f", timeout_s * 1000);
      throw LinkError(std::string("no answer to ") + command_name(cmd) + " within " + msg + " ms on " + port_.path() +
                      ": is the device (or gaitcast-sim) running and on this port?");
    }
    port_.wait_readable(static_cast<int>(std::max<std::int64_t>(1, left / 1000)));
  }
}

DeviceStatus UartLink::status_request(std::uint8_t cmd) {
  const gc_frame_t f = request(cmd, nullptr, 0, GC_CMD_STATUS);
  gc_status_t s;
  if (gc_host_parse_status(&f, &s) != 0) throw LinkError("device sent a malformed STATUS");
  return {s.state, s.faults, s.rx_crc_errors, s.rx_frame_errors};
}

gc_host_config_t UartLink::write_config(std::uint16_t watchdog_ms, double min_deg, double max_deg,
                                        double max_rate_dps) {
  std::uint8_t p[GC_LEN_CONFIG];
  gc_host_pack_config(watchdog_ms, min_deg, max_deg, max_rate_dps, p);
  request(GC_CMD_SET_CONFIG, p, sizeof p, GC_CMD_CONFIG);
  const gc_frame_t f = request(GC_CMD_GET_CONFIG, nullptr, 0, GC_CMD_CONFIG);
  gc_host_config_t c;
  if (gc_host_parse_config(&f, &c) != 0) throw LinkError("device sent a malformed CONFIG");
  return c;
}

DeviceStatus UartLink::enable() {
  outstanding_.clear();
  return status_request(GC_CMD_ENABLE);
}
DeviceStatus UartLink::disable() { return status_request(GC_CMD_DISABLE); }
DeviceStatus UartLink::clear_faults() { return status_request(GC_CMD_CLEAR_FAULTS); }
DeviceStatus UartLink::get_status() { return status_request(GC_CMD_GET_STATUS); }

std::uint16_t UartLink::send_target(double angle_deg, double velocity_dps, std::uint32_t t_emg_us, std::uint8_t flags) {
  const std::uint16_t seq = next_seq();
  std::uint8_t p[GC_LEN_SET_TARGET];
  gc_host_pack_target(seq, t_emg_us, angle_deg, velocity_dps, flags, p);
  outstanding_.emplace_back(seq, now_us());
  while (outstanding_.size() > kOutstandingMax) {
    outstanding_.pop_front();
    error("lost");
  }
  write_frame(GC_CMD_SET_TARGET, p, sizeof p);
  return seq;
}

std::vector<Telemetry> UartLink::poll() {
  pump();
  std::vector<Telemetry> out;
  out.swap(telemetry_);
  return out;
}

}  // namespace gaitcast::rt
