// Shared test vectors (tests/vectors/*.json) for the firmware core's tests.
#pragma once

#include <cstdint>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

inline nlohmann::json load_vectors(const std::string& name) {
  std::ifstream in(std::string(GC_VECTORS_DIR) + "/" + name);
  if (!in) throw std::runtime_error("cannot open test vectors " + name + " in " GC_VECTORS_DIR);
  return nlohmann::json::parse(in);
}

inline std::vector<uint8_t> unhex(const std::string& s) {
  std::vector<uint8_t> out;
  std::istringstream is(s);
  std::string tok;
  while (is >> tok) out.push_back(static_cast<uint8_t>(std::stoul(tok, nullptr, 16)));
  return out;
}
