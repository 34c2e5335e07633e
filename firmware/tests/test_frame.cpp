// Framing and CRC: shared vectors, splits at every position, and fuzzing of the decoder.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>

#include "gc_crc16.h"
#include "gc_frame.h"
#include "vectors.hpp"

namespace {

struct Collected {
  std::vector<std::pair<uint8_t, std::vector<uint8_t>>> frames;
};

void collect(void* ctx, const gc_frame_t* f) {
  static_cast<Collected*>(ctx)->frames.emplace_back(
      f->cmd, std::vector<uint8_t>(f->payload, f->payload + f->payload_len));
}

TEST(Crc16, MatchesVectors) {
  const auto all = load_vectors("uart.json");  // keep alive for the loop
  for (const auto& v : all["crc"]) {
    auto data = unhex(v["data"]);
    EXPECT_EQ(gc_crc16(data.data(), data.size()), v["crc"].get<int>()) << v["data"];
  }
}

TEST(Crc16, UpdateInPiecesEqualsWhole) {
  const uint8_t d[] = {1, 2, 3, 4, 5, 6, 7};
  uint16_t c = gc_crc16_update(gc_crc16_update(0, d, 3), d + 3, 4);
  EXPECT_EQ(c, gc_crc16(d, sizeof d));
}

TEST(Frame, BuildMatchesVectors) {
  const auto all = load_vectors("uart.json");  // keep alive for the loop
  for (const auto& v : all["frames"]) {
    auto payload = unhex(v["payload"]);
    uint8_t out[GC_FRAME_MAX_BYTES];
    size_t n = gc_frame_build(v["cmd"].get<uint8_t>(), payload.data(), payload.size(), out,
                              sizeof out);
    EXPECT_EQ(std::vector<uint8_t>(out, out + n), unhex(v["frame"])) << v["name"];
  }
}

TEST(Frame, BuildRejectsOversizeAndSmallBuffer) {
  uint8_t payload[64] = {0};
  uint8_t out[80];
  EXPECT_EQ(gc_frame_build(1, payload, 64, out, sizeof out), 0u);
  EXPECT_EQ(gc_frame_build(1, payload, 4, out, 9), 0u);  // needs 10
  EXPECT_EQ(gc_frame_build(1, payload, 4, out, 10), 10u);
}

TEST(Parser, StreamsMatchVectors) {
  const auto all = load_vectors("uart.json");  // keep alive for the loop
  for (const auto& v : all["streams"]) {
    auto stream = unhex(v["stream"]);
    // The whole stream at once, and split at every position into two reads.
    for (size_t split = 0; split <= stream.size(); ++split) {
      gc_parser_t p;
      gc_parser_init(&p);
      Collected c;
      gc_parser_feed(&p, stream.data(), split, collect, &c);
      gc_parser_feed(&p, stream.data() + split, stream.size() - split, collect, &c);
      ASSERT_EQ(c.frames.size(), v["frames"].size()) << v["name"] << " split " << split;
      for (size_t i = 0; i < c.frames.size(); ++i) {
        EXPECT_EQ(c.frames[i].first, v["frames"][i][0].get<int>()) << v["name"];
        EXPECT_EQ(c.frames[i].second, unhex(v["frames"][i][1])) << v["name"];
      }
      EXPECT_EQ(p.crc_errors, v["crc_errors"].get<uint32_t>()) << v["name"];
      EXPECT_EQ(p.frame_errors, v["frame_errors"].get<uint32_t>()) << v["name"];
    }
  }
}

TEST(Parser, ByteByByteEqualsWhole) {
  std::vector<uint8_t> stream;
  for (int k = 0; k < 20; ++k) {
    uint8_t payload[11];
    for (int i = 0; i < 11; ++i) payload[i] = static_cast<uint8_t>(k * 7 + i);
    uint8_t out[GC_FRAME_MAX_BYTES];
    size_t n = gc_frame_build(0x10, payload, sizeof payload, out, sizeof out);
    stream.insert(stream.end(), out, out + n);
  }
  gc_parser_t a, b;
  gc_parser_init(&a);
  gc_parser_init(&b);
  Collected ca, cb;
  gc_parser_feed(&a, stream.data(), stream.size(), collect, &ca);
  for (uint8_t byte : stream) gc_parser_feed(&b, &byte, 1, collect, &cb);
  EXPECT_EQ(ca.frames.size(), 20u);
  EXPECT_EQ(ca.frames, cb.frames);
}

// Every frame the parser delivers must occur in the input, byte for byte, with its CRC and tail:
// the parser never invents a frame nor lets one with a bad CRC through.
void expect_in_stream(const Collected& c, const std::vector<uint8_t>& stream) {
  for (const auto& [cmd, payload] : c.frames) {
    uint8_t out[GC_FRAME_MAX_BYTES];
    size_t n = gc_frame_build(cmd, payload.data(), payload.size(), out, sizeof out);
    ASSERT_GT(n, 0u);
    EXPECT_NE(std::search(stream.begin(), stream.end(), out, out + n), stream.end());
  }
}

TEST(ParserFuzz, RandomBytesNeverCrashOrYieldBadFrames) {
  std::mt19937 rng(1234);
  gc_parser_t p;
  gc_parser_init(&p);
  Collected c;
  std::vector<uint8_t> chunk, stream;
  for (int round = 0; round < 20000; ++round) {
    chunk.resize(rng() % 80);
    for (auto& b : chunk) b = (rng() % 4 == 0) ? 0xAA : static_cast<uint8_t>(rng());
    stream.insert(stream.end(), chunk.begin(), chunk.end());
    gc_parser_feed(&p, chunk.data(), chunk.size(), collect, &c);
    ASSERT_LT(p.n, GC_FRAME_MAX_BYTES);
  }
  expect_in_stream(c, stream);
}

TEST(ParserFuzz, MutatedFramesNeverYieldBadFramesAndGoodOnesSurvive) {
  std::mt19937 rng(99);
  gc_parser_t p;
  gc_parser_init(&p);
  Collected c;
  std::vector<uint8_t> stream;
  size_t good_sent = 0;
  for (int round = 0; round < 5000; ++round) {
    uint8_t payload[GC_FRAME_MAX_PAYLOAD];
    size_t len = rng() % 20;
    for (size_t i = 0; i < len; ++i) payload[i] = static_cast<uint8_t>(rng());
    uint8_t out[GC_FRAME_MAX_BYTES];
    size_t n = gc_frame_build(static_cast<uint8_t>(rng()), payload, len, out, sizeof out);
    int mutate = rng() % 3;
    if (mutate == 1) {
      out[rng() % n] ^= static_cast<uint8_t>(1u << (rng() % 8));
    } else if (mutate == 2) {
      n = rng() % n;  // truncated
    } else {
      ++good_sent;
    }
    stream.insert(stream.end(), out, out + n);
    gc_parser_feed(&p, out, n, collect, &c);
  }
  expect_in_stream(c, stream);
  // Unmutated frames may be swallowed by a preceding truncated candidate, but most survive.
  EXPECT_GT(c.frames.size(), good_sent * 8 / 10);
}

}  // namespace
