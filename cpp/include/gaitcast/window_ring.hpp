// The last `length` preprocessed samples of every channel, ready to be copied out channels-first
// (the network's (C, L) layout) in one memcpy per channel.
//
// Each channel keeps a buffer of 2 x length and writes every sample twice (at pos and pos + length),
// so the newest window is always contiguous: no modulo in the copy, no allocation after construction.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

namespace gaitcast {

class WindowRing {
 public:
  WindowRing(int channels, int length)
      : channels_(channels), length_(length),
        data_(static_cast<std::size_t>(channels > 0 ? channels : 0) * 2 * (length > 0 ? length : 0), 0.0f) {
    if (channels < 1 || length < 1)
      throw std::invalid_argument("WindowRing: channels and length must be >= 1, got " +
                                  std::to_string(channels) + " x " + std::to_string(length));
  }

  int channels() const { return channels_; }
  int length() const { return length_; }
  // Samples pushed since construction or reset (saturates nothing: 64-bit).
  std::uint64_t pushed() const { return pushed_; }
  bool full() const { return pushed_ >= static_cast<std::uint64_t>(length_); }

  // n samples, row-major n x C.
  void push(const float* rows, std::size_t n) {
    const std::size_t L = static_cast<std::size_t>(length_);
    for (std::size_t r = 0; r < n; ++r) {
      const float* row = rows + r * channels_;
      for (int c = 0; c < channels_; ++c) {
        float* ch = &data_[static_cast<std::size_t>(c) * 2 * L];
        ch[pos_] = row[c];
        ch[pos_ + L] = row[c];
      }
      pos_ = pos_ + 1 == L ? 0 : pos_ + 1;
    }
    pushed_ += n;
  }

  // The newest `length` samples, oldest first, channels-first: dst[c * length + i].
  void copy_window(float* dst) const {
    const std::size_t L = static_cast<std::size_t>(length_);
    for (int c = 0; c < channels_; ++c)
      std::memcpy(dst + static_cast<std::size_t>(c) * L, &data_[static_cast<std::size_t>(c) * 2 * L + pos_],
                  L * sizeof(float));
  }

  void reset() {
    std::fill(data_.begin(), data_.end(), 0.0f);
    pos_ = 0;
    pushed_ = 0;
  }

 private:
  int channels_, length_;
  std::vector<float> data_;
  std::size_t pos_ = 0;  // where the next sample goes; the window starts here in the doubled buffer
  std::uint64_t pushed_ = 0;
};

}  // namespace gaitcast
