#include "raw_source.hpp"

#include <arpa/inet.h>
#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdexcept>
#include <sys/socket.h>
#include <unistd.h>

#include "clock.hpp"

namespace gaitcast::rt {

RawSource::RawSource(int port, std::size_t channels, double fs, std::vector<std::string> names,
                     double accept_timeout_s)
    : port_(port), accept_timeout_s_(accept_timeout_s), parser_(channels) {
  fs_hz = fs;
  if (names.empty()) names.assign(channels, "");
  this->channels = std::move(names);
  if (port < 0) {
    name = "raw:stdin";
    fd_ = 0;
    return;
  }
  name = "raw:tcp:127.0.0.1:" + std::to_string(port);
  listen_fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (listen_fd_ < 0) throw std::runtime_error(name + ": socket: " + std::strerror(errno));
  int one = 1;
  setsockopt(listen_fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);  // loopback only: no other host can feed samples
  if (::bind(listen_fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 || ::listen(listen_fd_, 1) != 0)
    throw std::runtime_error(name + ": cannot listen: " + std::strerror(errno) + "; pick a free port");
}

RawSource::~RawSource() {
  if (fd_ > 0) ::close(fd_);
  if (listen_fd_ >= 0) ::close(listen_fd_);
}

std::optional<Block> RawSource::read(double timeout_s) {
  if (finished) return std::nullopt;
  if (fd_ < 0) {  // the driver has not connected yet
    pollfd p{listen_fd_, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(timeout_s * 1000)) <= 0) return std::nullopt;
    fd_ = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
    if (fd_ < 0) return std::nullopt;
  }
  pollfd p{fd_, POLLIN, 0};
  if (::poll(&p, 1, static_cast<int>(timeout_s * 1000)) <= 0) return std::nullopt;
  std::uint8_t buf[65536];
  const ssize_t k = ::read(fd_, buf, sizeof buf);
  if (k <= 0) {
    if (k < 0 && (errno == EINTR || errno == EAGAIN)) return std::nullopt;
    finished = true;  // the driver closed the stream
    return std::nullopt;
  }
  Block b;
  b.t_arrival_us = now_us();
  const std::size_t frames = parser_.feed(buf, static_cast<std::size_t>(k), b.samples);
  if (frames == 0) return std::nullopt;
  b.start_index = next_index_;
  next_index_ += static_cast<std::int64_t>(frames);
  return b;
}

}  // namespace gaitcast::rt
