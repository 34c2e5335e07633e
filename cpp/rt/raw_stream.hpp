// The raw-sample stream an amplifier driver writes to gaitcast-rt (stdin or a loopback TCP socket):
// frames of C little-endian IEEE-754 float32, one per sample, channels in the bundle's order, no
// header and no padding (docs/rt.md). Bytes may arrive split anywhere; a partial frame waits for
// the rest.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace gaitcast::rt {

class RawFrameParser {
 public:
  explicit RawFrameParser(std::size_t channels);
  // Appends every frame completed by these bytes to `rows` (row-major, C floats each); returns
  // the number of frames appended.
  std::size_t feed(const std::uint8_t* data, std::size_t n, std::vector<float>& rows);
  std::size_t pending_bytes() const { return have_; }

 private:
  std::size_t C_, have_ = 0;
  std::vector<std::uint8_t> partial_;
};

// Little-endian float32 from 4 bytes, on any host byte order.
float le_float(const std::uint8_t* p);

}  // namespace gaitcast::rt
