#include <gtest/gtest.h>

#include <cstring>

#include "raw_stream.hpp"

using namespace gaitcast::rt;

namespace {
void put_le(std::vector<std::uint8_t>& out, float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, 4);
  for (int k = 0; k < 4; ++k) out.push_back(static_cast<std::uint8_t>(u >> (8 * k)));
}
}  // namespace

TEST(RawStream, LittleEndianFloat32FramesSplitAnywhere) {
  std::vector<std::uint8_t> bytes;
  const float values[] = {1.5f, -2.25f, 3e-5f, 0.f, 1e9f, -7.f};  // two frames of 3 channels
  for (float v : values) put_le(bytes, v);
  bytes.push_back(0x00);  // the first byte of a third frame
  EXPECT_EQ(bytes[0], 0x00);
  EXPECT_EQ(bytes[3], 0x3F);  // 1.5f = 0x3FC00000, little-endian
  for (std::size_t split = 0; split <= bytes.size(); ++split) {
    RawFrameParser p(3);
    std::vector<float> rows;
    std::size_t frames = p.feed(bytes.data(), split, rows);
    frames += p.feed(bytes.data() + split, bytes.size() - split, rows);
    ASSERT_EQ(frames, 2u);
    ASSERT_EQ(rows.size(), 6u);
    for (int i = 0; i < 6; ++i) EXPECT_EQ(rows[static_cast<std::size_t>(i)], values[i]);
    EXPECT_EQ(p.pending_bytes(), 1u);
  }
}

TEST(RawStream, ByteAtATime) {
  std::vector<std::uint8_t> bytes;
  for (int i = 0; i < 10; ++i) put_le(bytes, static_cast<float>(i));
  RawFrameParser p(2);
  std::vector<float> rows;
  std::size_t frames = 0;
  for (auto b : bytes) frames += p.feed(&b, 1, rows);
  EXPECT_EQ(frames, 5u);
  for (int i = 0; i < 10; ++i) EXPECT_EQ(rows[static_cast<std::size_t>(i)], static_cast<float>(i));
}
