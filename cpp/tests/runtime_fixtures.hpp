// Shared helpers of the runtime tests: the fixtures written by tests/runtime/make_runtime_bundles.py.
#pragma once

#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace gaitcast_test {

inline bool have_ort() {
  const char* p = std::getenv("GAITCAST_ORT_LIBRARY");
  return p && *p;
}

inline const std::string kData = "tests/runtime/data";

// CSV with a header row -> rows of numbers ("nan" allowed).
inline std::vector<std::vector<double>> read_csv(const std::string& path, std::vector<std::string>* header = nullptr) {
  std::ifstream f(path);
  std::vector<std::vector<double>> rows;
  std::string line;
  bool first = true;
  while (std::getline(f, line)) {
    std::istringstream is(line);
    std::string cell;
    std::vector<double> row;
    while (std::getline(is, cell, ',')) {
      if (first) {
        if (header) header->push_back(cell);
      } else {
        row.push_back(std::strtod(cell.c_str(), nullptr));
      }
    }
    if (!first) rows.push_back(row);
    first = false;
  }
  return rows;
}

inline std::vector<float> read_recording(int& channels) {
  std::vector<std::string> h;
  auto rows = read_csv(kData + "/recording.csv", &h);
  channels = static_cast<int>(h.size());
  std::vector<float> out;
  for (const auto& r : rows)
    for (double v : r) out.push_back(static_cast<float>(v));
  return out;
}

}  // namespace gaitcast_test
