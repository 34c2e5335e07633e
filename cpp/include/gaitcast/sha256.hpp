// SHA-256 (FIPS 180-4), to check that a bundle's model files are the ones its manifest names.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

namespace gaitcast {

class Sha256 {
 public:
  Sha256();
  void update(const void* data, std::size_t n);
  std::array<std::uint8_t, 32> digest();  // finishes; the object must not be updated afterwards
  static std::string hex(const std::array<std::uint8_t, 32>& d);

 private:
  void block(const std::uint8_t* p);
  std::uint32_t h_[8];
  std::uint8_t buf_[64];
  std::size_t buf_len_ = 0;
  std::uint64_t total_ = 0;
};

std::string sha256_hex(const void* data, std::size_t n);
// Throws std::runtime_error naming the file when it cannot be read.
std::string sha256_file_hex(const std::string& path);

}  // namespace gaitcast
