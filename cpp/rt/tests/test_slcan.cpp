#include <gtest/gtest.h>

#include "slcan.hpp"

using namespace gaitcast::rt;

TEST(Slcan, EncodesStandardAndExtendedFrames) {
  CanFrame f;
  f.id = 0x001;
  f.dlc = 8;
  const std::uint8_t d[8] = {0x8A, 0x3D, 0x80, 0x03, 0x33, 0x66, 0x68, 0x00};  // docs/protocol.md §7 example
  std::copy(d, d + 8, f.data);
  EXPECT_EQ(slcan_encode(f), "t00188A3D8003336668" "00\r");
  f.ext = true;
  f.id = (8u << 8) | 1u;
  EXPECT_EQ(slcan_encode(f), "T0000080188A3D800333666800\r");
  CanFrame r;
  r.id = 0x123;
  r.rtr = true;
  r.dlc = 2;
  EXPECT_EQ(slcan_encode(r), "r1232\r");
}

TEST(Slcan, DecodesFramesAcksAndErrorsAcrossSplits) {
  SlcanDecoder dec;
  const std::string in = "\rz\rt0006018A3D8148E3\r\aT0000290180000000000000000\rt12\rxyz\r";
  std::vector<SlcanEvent> ev;
  for (char c : in) {  // one byte at a time: lines may be split anywhere
    auto got = dec.feed(&c, 1);
    ev.insert(ev.end(), got.begin(), got.end());
  }
  ASSERT_EQ(ev.size(), 7u);
  EXPECT_EQ(ev[0].kind, SlcanEvent::kOk);
  EXPECT_EQ(ev[1].kind, SlcanEvent::kAck);
  ASSERT_EQ(ev[2].kind, SlcanEvent::kFrame);
  EXPECT_EQ(ev[2].frame.id, 0u);
  EXPECT_FALSE(ev[2].frame.ext);
  EXPECT_EQ(ev[2].frame.dlc, 6);
  EXPECT_EQ(ev[2].frame.data[0], 0x01);
  EXPECT_EQ(ev[2].frame.data[5], 0xE3);
  EXPECT_EQ(ev[3].kind, SlcanEvent::kError);
  ASSERT_EQ(ev[4].kind, SlcanEvent::kFrame);
  EXPECT_TRUE(ev[4].frame.ext);
  EXPECT_EQ(ev[4].frame.id, 0x2901u);
  EXPECT_EQ(ev[5].kind, SlcanEvent::kOther);  // "t12": too short to be a frame
  EXPECT_EQ(ev[6].kind, SlcanEvent::kOther);
  EXPECT_EQ(dec.bad_lines, 1u);
}

TEST(Slcan, RoundTripsEveryLength) {
  for (unsigned dlc = 0; dlc <= 8; ++dlc) {
    CanFrame f;
    f.id = 0x7FF;
    f.dlc = static_cast<std::uint8_t>(dlc);
    for (unsigned i = 0; i < dlc; ++i) f.data[i] = static_cast<std::uint8_t>(0xF0 + i);
    std::string line = slcan_encode(f);
    line.pop_back();
    CanFrame g;
    ASSERT_TRUE(slcan_parse_frame(line, g)) << line;
    EXPECT_EQ(g.id, f.id);
    EXPECT_EQ(g.dlc, f.dlc);
    for (unsigned i = 0; i < dlc; ++i) EXPECT_EQ(g.data[i], f.data[i]);
  }
  CanFrame g;
  EXPECT_FALSE(slcan_parse_frame("t0019", g));      // DLC above 8
  EXPECT_FALSE(slcan_parse_frame("t00120G00", g));  // not hex
}
