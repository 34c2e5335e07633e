#include "serial_port.hpp"

#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include "clock.hpp"
#include "link.hpp"

namespace gaitcast::rt {
namespace {

speed_t baud_constant(int baud) {
  switch (baud) {
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 115200: return B115200;
    case 230400: return B230400;
    case 460800: return B460800;
    case 500000: return B500000;
    case 921600: return B921600;
    case 1000000: return B1000000;
    case 2000000: return B2000000;
    case 3000000: return B3000000;
    default: return 0;
  }
}

}  // namespace

SerialPort::SerialPort(const std::string& path, int baud) : path_(path) {
  const speed_t sp = baud_constant(baud);
  if (sp == 0)
    throw LinkError("baud rate " + std::to_string(baud) + " is not one termios supports; use e.g. " + path +
                    "@921600 (9600 ... 3000000)");
  fd_ = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd_ < 0)
    throw LinkError("cannot open serial port " + path + ": " + std::strerror(errno) +
                    ". Check the path (for the simulator: the --pty-link path it printed) and permissions");
  termios t{};
  if (tcgetattr(fd_, &t) == 0) {
    cfmakeraw(&t);
    t.c_cflag |= CLOCAL | CREAD;
    t.c_cflag &= ~static_cast<tcflag_t>(CSTOPB | CRTSCTS | PARENB);
    t.c_cc[VMIN] = 0;
    t.c_cc[VTIME] = 0;
    cfsetispeed(&t, sp);
    cfsetospeed(&t, sp);
    tcsetattr(fd_, TCSANOW, &t);
  }
}

SerialPort::~SerialPort() {
  if (fd_ >= 0) ::close(fd_);
}

void SerialPort::write_all(const std::uint8_t* data, std::size_t n) {
  const std::int64_t deadline = now_us() + 50000;
  while (n > 0) {
    const ssize_t k = ::write(fd_, data, n);
    if (k > 0) {
      data += k;
      n -= static_cast<std::size_t>(k);
      continue;
    }
    if (k < 0 && errno == EINTR) continue;
    if (k < 0 && errno != EAGAIN)
      throw LinkError("serial port " + path_ + " failed: " + std::strerror(errno) + " (device disconnected?)");
    if (now_us() > deadline) throw LinkError("serial port " + path_ + " is not accepting data (output buffer full)");
    pollfd p{fd_, POLLOUT, 0};
    ::poll(&p, 1, 5);
  }
}

std::size_t SerialPort::read_some(std::uint8_t* out, std::size_t cap) {
  for (;;) {
    const ssize_t k = ::read(fd_, out, cap);
    if (k >= 0) return static_cast<std::size_t>(k);
    if (errno == EINTR) continue;
    if (errno == EAGAIN) return 0;
    throw LinkError("serial port " + path_ + " failed: " + std::strerror(errno) + " (device disconnected?)");
  }
}

bool SerialPort::wait_readable(int timeout_ms) const {
  pollfd p{fd_, POLLIN, 0};
  const int r = ::poll(&p, 1, timeout_ms);
  return r > 0 && (p.revents & (POLLIN | POLLHUP | POLLERR));
}

}  // namespace gaitcast::rt
