// A serial device (a UART, a USB-CAN adapter's tty, or a pseudo-terminal) in raw mode, non-blocking.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace gaitcast::rt {

class SerialPort {
 public:
  // Throws LinkError naming the port and the fix; baud must be a rate termios knows.
  SerialPort(const std::string& path, int baud);
  ~SerialPort();
  SerialPort(const SerialPort&) = delete;
  SerialPort& operator=(const SerialPort&) = delete;

  int fd() const { return fd_; }
  const std::string& path() const { return path_; }
  // Writes all bytes (waits for room at most 50 ms); throws LinkError.
  void write_all(const std::uint8_t* data, std::size_t n);
  // Reads what is there (0 when nothing); throws LinkError when the device is gone.
  std::size_t read_some(std::uint8_t* out, std::size_t cap);
  // Waits until readable or timeout_ms passes; true when readable.
  bool wait_readable(int timeout_ms) const;

 private:
  std::string path_;
  int fd_ = -1;
};

}  // namespace gaitcast::rt
