#include "slcan.hpp"

#include <cstdio>

namespace gaitcast::rt {
namespace {

int hexval(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

bool hex_field(const std::string& s, std::size_t pos, std::size_t len, std::uint32_t& out) {
  if (pos + len > s.size()) return false;
  out = 0;
  for (std::size_t i = 0; i < len; ++i) {
    const int v = hexval(s[pos + i]);
    if (v < 0) return false;
    out = (out << 4) | static_cast<std::uint32_t>(v);
  }
  return true;
}

}  // namespace

std::string slcan_encode(const CanFrame& f) {
  char buf[32];
  int k = f.ext ? std::snprintf(buf, sizeof buf, "%c%08X%u", f.rtr ? 'R' : 'T', f.id & 0x1FFFFFFFu, f.dlc)
                : std::snprintf(buf, sizeof buf, "%c%03X%u", f.rtr ? 'r' : 't', f.id & 0x7FFu, f.dlc);
  std::string s(buf, static_cast<std::size_t>(k));
  if (!f.rtr)
    for (unsigned i = 0; i < f.dlc && i < 8; ++i) {
      std::snprintf(buf, sizeof buf, "%02X", f.data[i]);
      s += buf;
    }
  return s + '\r';
}

bool slcan_parse_frame(const std::string& line, CanFrame& out) {
  if (line.empty()) return false;
  const char t = line[0];
  if (t != 't' && t != 'T' && t != 'r' && t != 'R') return false;
  out = CanFrame{};
  out.ext = t == 'T' || t == 'R';
  out.rtr = t == 'r' || t == 'R';
  const std::size_t idlen = out.ext ? 8 : 3;
  std::uint32_t id, dlc;
  if (!hex_field(line, 1, idlen, id) || !hex_field(line, 1 + idlen, 1, dlc) || dlc > 8) return false;
  out.id = id;
  out.dlc = static_cast<std::uint8_t>(dlc);
  std::size_t pos = 2 + idlen;
  if (!out.rtr) {
    for (unsigned i = 0; i < dlc; ++i, pos += 2) {
      std::uint32_t b;
      if (!hex_field(line, pos, 2, b)) return false;
      out.data[i] = static_cast<std::uint8_t>(b);
    }
  }
  // What may follow: a 4-digit time stamp (Z1 mode); anything else is malformed.
  return line.size() == pos || line.size() == pos + 4;
}

std::vector<SlcanEvent> SlcanDecoder::feed(const char* data, std::size_t n) {
  std::vector<SlcanEvent> out;
  for (std::size_t i = 0; i < n; ++i) {
    const char c = data[i];
    if (c == '\a') {
      line_.clear();
      out.push_back({SlcanEvent::kError, {}, {}});
      continue;
    }
    if (c != '\r') {
      if (line_.size() < 64) line_ += c;
      continue;
    }
    SlcanEvent ev;
    if (line_.empty()) {
      ev.kind = SlcanEvent::kOk;
    } else if (line_ == "z" || line_ == "Z") {
      ev.kind = SlcanEvent::kAck;
    } else if (slcan_parse_frame(line_, ev.frame)) {
      ev.kind = SlcanEvent::kFrame;
    } else {
      ev.kind = SlcanEvent::kOther;
      ev.text = line_;
      if (line_[0] == 't' || line_[0] == 'T' || line_[0] == 'r' || line_[0] == 'R') ++bad_lines;
    }
    out.push_back(ev);
    line_.clear();
  }
  return out;
}

}  // namespace gaitcast::rt
