// A raw-sample stream (raw_stream.hpp) on stdin or on a TCP socket bound to 127.0.0.1: the way a
// board's amplifier driver feeds gaitcast-rt. Channel count and rate are declared in the source
// spec (raw:stdin?channels=3&fs=500) and checked against the bundle before anything is enabled.
#pragma once

#include "raw_stream.hpp"
#include "source.hpp"

namespace gaitcast::rt {

class RawSource : public Source {
 public:
  // port < 0: stdin; else listen on 127.0.0.1:port and accept one client (waits accept_timeout_s).
  RawSource(int port, std::size_t channels, double fs_hz, std::vector<std::string> names,
            double accept_timeout_s = 30.0);
  ~RawSource() override;
  std::optional<Block> read(double timeout_s) override;

 private:
  int fd_ = -1, listen_fd_ = -1, port_;
  double accept_timeout_s_;
  RawFrameParser parser_;
  std::int64_t next_index_ = 0;
};

}  // namespace gaitcast::rt
