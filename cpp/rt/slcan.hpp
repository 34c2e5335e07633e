// SLCAN (LAWICEL) ASCII encoding: t<iii><l><dd..>\r (standard), T<iiiiiiii><l><dd..>\r (extended),
// r/R for remote frames; the adapter answers CR (OK), BEL (error), z/Z (a sent frame acknowledged)
// and received frames in the same syntax. Pure functions, tested in test_rt.
#pragma once

#include <string>
#include <vector>

#include "can_bus.hpp"

namespace gaitcast::rt {

std::string slcan_encode(const CanFrame& f);

struct SlcanEvent {
  enum Kind { kFrame, kOk, kError, kAck, kOther } kind = kOther;
  CanFrame frame;
  std::string text;  // the line, for kOther
};

class SlcanDecoder {
 public:
  // Feeds bytes from the adapter; every complete line (or BEL) becomes an event.
  std::vector<SlcanEvent> feed(const char* data, std::size_t n);
  std::uint64_t bad_lines = 0;

 private:
  std::string line_;
};

// Parses one frame line without its CR ("t1238..."); false when it is not a valid frame.
bool slcan_parse_frame(const std::string& line, CanFrame& out);

}  // namespace gaitcast::rt
