#include "can_bus.hpp"

#include <cerrno>
#include <cstring>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>
#include <fcntl.h>

#include "clock.hpp"
#include "link.hpp"
#include "serial_port.hpp"
#include "slcan.hpp"

namespace gaitcast::rt {
namespace {

class SlcanBus : public CanBus {
 public:
  SlcanBus(const std::string& port, double timeout_s) : port_(port, 115200) {
    // Close (in case it was open), 1 Mbit/s, open: the adapter answers each with CR.
    for (const char* cmd : {"C\r", "S8\r", "O\r"}) {
      const std::string c(cmd);
      port_.write_all(reinterpret_cast<const std::uint8_t*>(c.data()), c.size());
      const std::int64_t deadline = now_us() + static_cast<std::int64_t>(timeout_s * 1e6);
      bool answered = false;
      while (!answered && now_us() < deadline) {
        port_.wait_readable(5);
        std::uint8_t buf[256];
        const std::size_t n = port_.read_some(buf, sizeof buf);
        for (const auto& ev : dec_.feed(reinterpret_cast<const char*>(buf), n))
          if (ev.kind == SlcanEvent::kOk || ev.kind == SlcanEvent::kError) answered = true;
      }
      if (!answered)
        throw LinkError("slcan adapter on " + port + " does not answer '" + c.substr(0, c.size() - 1) +
                        "': is the adapter (or gaitcast-sim can --interface slcan) on this port?");
    }
  }
  ~SlcanBus() override {
    try {
      const std::string c = "C\r";
      port_.write_all(reinterpret_cast<const std::uint8_t*>(c.data()), c.size());
    } catch (...) {
    }
  }
  void send(const CanFrame& f) override {
    const std::string s = slcan_encode(f);
    port_.write_all(reinterpret_cast<const std::uint8_t*>(s.data()), s.size());
  }
  std::vector<CanFrame> recv_all() override {
    std::vector<CanFrame> out;
    std::uint8_t buf[4096];
    for (;;) {
      const std::size_t n = port_.read_some(buf, sizeof buf);
      if (n == 0) break;
      for (const auto& ev : dec_.feed(reinterpret_cast<const char*>(buf), n)) {
        if (ev.kind == SlcanEvent::kFrame) out.push_back(ev.frame);
        else if (ev.kind == SlcanEvent::kError) ++error_frames;
      }
      if (n < sizeof buf) break;
    }
    return out;
  }
  int fd() const override { return port_.fd(); }
  std::string name() const override { return "slcan:" + port_.path(); }

 private:
  SerialPort port_;
  SlcanDecoder dec_;
};

class SocketCanBus : public CanBus {
 public:
  explicit SocketCanBus(const std::string& channel) : channel_(channel) {
    fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
    if (fd_ < 0)
      throw LinkError("cannot open a SocketCAN socket: " + std::string(std::strerror(errno)) +
                      " (is the can kernel module loaded? modprobe can_raw)");
    ifreq ifr{};
    std::strncpy(ifr.ifr_name, channel.c_str(), IFNAMSIZ - 1);
    if (::ioctl(fd_, SIOCGIFINDEX, &ifr) != 0) {
      ::close(fd_);
      throw LinkError("CAN interface " + channel + " not found: " + std::strerror(errno) +
                      "; does it exist and is it up (ip link set " + channel + " up type can bitrate 1000000)?");
    }
    // Bus-off and controller problems arrive as error frames.
    can_err_mask_t mask = CAN_ERR_BUSOFF | CAN_ERR_CRTL | CAN_ERR_RESTARTED;
    setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &mask, sizeof mask);
    sockaddr_can addr{};
    addr.can_family = AF_CAN;
    addr.can_ifindex = ifr.ifr_ifindex;
    if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
      const std::string e = std::strerror(errno);
      ::close(fd_);
      throw LinkError("cannot bind to CAN interface " + channel + ": " + e);
    }
  }
  ~SocketCanBus() override { ::close(fd_); }
  void send(const CanFrame& f) override {
    can_frame cf{};
    cf.can_id = (f.id & (f.ext ? CAN_EFF_MASK : CAN_SFF_MASK)) | (f.ext ? CAN_EFF_FLAG : 0u) | (f.rtr ? CAN_RTR_FLAG : 0u);
    cf.can_dlc = f.dlc;
    std::memcpy(cf.data, f.data, 8);
    for (int tries = 0;; ++tries) {
      if (::write(fd_, &cf, sizeof cf) == static_cast<ssize_t>(sizeof cf)) return;
      if ((errno == ENOBUFS || errno == EAGAIN) && tries < 10) {  // the tx queue is full: wait a little
        usleep(200);
        continue;
      }
      const int e = errno;
      throw LinkError("CAN send on socketcan:" + channel_ + " failed: " + std::strerror(e) +
                      (e == ENETDOWN ? " (interface down or bus off: ip link set " + channel_ + " up)" : std::string()));
    }
  }
  std::vector<CanFrame> recv_all() override {
    std::vector<CanFrame> out;
    can_frame cf;
    while (::read(fd_, &cf, sizeof cf) == static_cast<ssize_t>(sizeof cf)) {
      if (cf.can_id & CAN_ERR_FLAG) {
        ++error_frames;
        if (cf.can_id & CAN_ERR_BUSOFF) ++bus_off;
        continue;
      }
      CanFrame f;
      f.ext = cf.can_id & CAN_EFF_FLAG;
      f.rtr = cf.can_id & CAN_RTR_FLAG;
      f.id = cf.can_id & (f.ext ? CAN_EFF_MASK : CAN_SFF_MASK);
      f.dlc = cf.can_dlc > 8 ? 8 : cf.can_dlc;
      std::memcpy(f.data, cf.data, 8);
      out.push_back(f);
    }
    return out;
  }
  int fd() const override { return fd_; }
  std::string name() const override { return "socketcan:" + channel_; }

 private:
  std::string channel_;
  int fd_ = -1;
};

}  // namespace

std::unique_ptr<CanBus> open_slcan(const std::string& port, double timeout_s) {
  return std::make_unique<SlcanBus>(port, timeout_s);
}

std::unique_ptr<CanBus> open_socketcan(const std::string& channel) { return std::make_unique<SocketCanBus>(channel); }

}  // namespace gaitcast::rt
