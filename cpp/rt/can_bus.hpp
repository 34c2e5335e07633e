// Raw CAN frames in and out: slcan (LAWICEL ASCII over a serial tty) or SocketCAN (AF_CAN).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace gaitcast::rt {

struct CanFrame {
  std::uint32_t id = 0;
  bool ext = false, rtr = false;
  std::uint8_t dlc = 0;
  std::uint8_t data[8] = {};
};

class CanBus {
 public:
  virtual ~CanBus() = default;
  // Throws LinkError when the frame cannot be sent (adapter gone, bus off, interface down).
  virtual void send(const CanFrame& f) = 0;
  // Every frame received so far (never waits).
  virtual std::vector<CanFrame> recv_all() = 0;
  virtual int fd() const = 0;
  virtual std::string name() const = 0;
  // Bus-off events reported by the controller since the start (SocketCAN error frames).
  std::uint64_t bus_off = 0, error_frames = 0;
};

// slcan adapter on a serial device: C, S8 (1 Mbit/s), O; throws LinkError when it does not answer.
std::unique_ptr<CanBus> open_slcan(const std::string& port, double timeout_s);
// SocketCAN interface (e.g. can0, vcan0); throws LinkError naming the fix.
std::unique_ptr<CanBus> open_socketcan(const std::string& channel);

}  // namespace gaitcast::rt
