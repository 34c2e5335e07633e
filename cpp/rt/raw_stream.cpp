#include "raw_stream.hpp"

#include <cstring>

namespace gaitcast::rt {

float le_float(const std::uint8_t* p) {
  const std::uint32_t u = static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
                          (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
  float f;
  std::memcpy(&f, &u, sizeof f);
  return f;
}

RawFrameParser::RawFrameParser(std::size_t channels) : C_(channels), partial_(channels * 4) {}

std::size_t RawFrameParser::feed(const std::uint8_t* data, std::size_t n, std::vector<float>& rows) {
  const std::size_t frame = C_ * 4;
  std::size_t frames = 0;
  while (n > 0) {
    const std::size_t take = std::min(n, frame - have_);
    std::memcpy(partial_.data() + have_, data, take);
    have_ += take;
    data += take;
    n -= take;
    if (have_ == frame) {
      for (std::size_t c = 0; c < C_; ++c) rows.push_back(le_float(partial_.data() + 4 * c));
      have_ = 0;
      ++frames;
    }
  }
  return frames;
}

}  // namespace gaitcast::rt
