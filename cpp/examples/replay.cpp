// gaitcast_replay: replays a recording through the C++ runtime and prints one CSV row per
// prediction, with no Python in the process.
//
//   gaitcast_replay BUNDLE RECORDING.csv [--block N] [--ort LIBONNXRUNTIME] [--out PREDS.csv]
//
// RECORDING.csv holds raw sEMG, one sample per row ('#' lines are skipped). With a header row, the
// bundle's channels are picked by name, case-insensitively, in the bundle's order (so gaitcast's CSV
// recordings, docs/data-format.md, replay as they are); without one, the file must have exactly one
// column per bundle channel, in the bundle's order. --block N feeds N samples per call (default: the
// stride).
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "gaitcast/runtime.hpp"

namespace {

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream is(line);
  while (std::getline(is, cell, ',')) {
    while (!cell.empty() && (cell.back() == '\r' || cell.back() == ' ')) cell.pop_back();
    while (!cell.empty() && cell.front() == ' ') cell.erase(cell.begin());
    out.push_back(cell);
  }
  return out;
}

std::string lower(std::string s) {
  for (char& ch : s) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return s;
}

bool parse_float(const std::string& s, float& v) {
  if (s.empty()) return false;
  char* end = nullptr;
  v = std::strtof(s.c_str(), &end);
  return end && *end == '\0';
}

// Rows x C, in the bundle's channel order.
std::vector<float> read_recording(const std::string& path, const std::vector<std::string>& channels) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error("cannot read recording '" + path + "'");
  const std::size_t C = channels.size();
  std::vector<std::size_t> cols;
  std::vector<float> data;
  std::string line;
  std::size_t lineno = 0;
  bool first = true;
  while (std::getline(f, line)) {
    ++lineno;
    if (line.empty() || line[0] == '#') continue;
    auto cells = split(line);
    float probe;
    if (first) {
      first = false;
      if (!cells.empty() && !parse_float(cells[0], probe)) {  // a header row
        for (const auto& name : channels) {
          std::size_t k = 0;
          while (k < cells.size() && lower(cells[k]) != lower(name)) ++k;
          if (k == cells.size())
            throw std::runtime_error(path + ": header has no column '" + name + "' (the bundle's channels are needed)");
          cols.push_back(k);
        }
        continue;
      }
      if (cells.size() != C)
        throw std::runtime_error(path + ": " + std::to_string(cells.size()) + " columns without a header; the bundle has " +
                                 std::to_string(C) + " channels (add a header row naming them)");
      for (std::size_t k = 0; k < C; ++k) cols.push_back(k);
    }
    for (std::size_t c = 0; c < C; ++c) {
      float v;
      const std::string& cell = cols[c] < cells.size() ? cells[cols[c]] : std::string();
      if (cell == "nan" || cell == "NaN") {
        v = std::nanf("");
      } else if (!parse_float(cell, v)) {
        throw std::runtime_error(path + ":" + std::to_string(lineno) + ": column " + std::to_string(cols[c] + 1) +
                                 " is not a number ('" + cell + "')");
      }
      data.push_back(v);
    }
  }
  return data;
}

int usage() {
  std::cerr << "usage: gaitcast_replay BUNDLE RECORDING.csv [--block N] [--ort LIBONNXRUNTIME] [--out PREDS.csv]\n";
  return 2;
}

double ms(std::int64_t ns) { return static_cast<double>(ns) / 1e6; }

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) return usage();
  std::string bundle_dir = argv[1], rec_path = argv[2], ort_lib, out_path;
  long block = 0;
  for (int i = 3; i < argc; ++i) {
    const std::string a = argv[i];
    if (i + 1 >= argc) return usage();
    if (a == "--block") block = std::atol(argv[++i]);
    else if (a == "--ort") ort_lib = argv[++i];
    else if (a == "--out") out_path = argv[++i];
    else return usage();
  }
  try {
    auto rt = gaitcast::Runtime::open(bundle_dir, ort_lib);
    const auto& b = rt->bundle();
    const std::vector<float> data = read_recording(rec_path, b.channels);
    const std::size_t C = b.channels.size(), n = data.size() / C;
    const std::size_t blk = block > 0 ? static_cast<std::size_t>(block) : static_cast<std::size_t>(b.stride);
    std::FILE* out = out_path.empty() ? stdout : std::fopen(out_path.c_str(), "w");
    if (!out) throw std::runtime_error("cannot write '" + out_path + "'");
    std::fprintf(out, "sample_index,angle_deg,pattern,mu,sigma,phase_start,phase_end,flags\n");
    std::vector<gaitcast::Prediction> preds;
    preds.reserve(rt->max_predictions(blk));
    for (std::size_t pos = 0; pos < n; pos += blk) {
      const std::size_t m = std::min(blk, n - pos);
      rt->process(&data[pos * C], m, preds);
      for (const auto& p : preds)
        std::fprintf(out, "%lld,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%u\n", static_cast<long long>(p.sample_index),
                     p.angle_deg, p.pattern, p.mu, p.sigma, p.phase_start, p.phase_end, p.flags);
    }
    if (out != stdout) std::fclose(out);
    const auto& h = rt->histograms().total;
    const auto& c = rt->counters();
    std::fprintf(stderr,
                 "gaitcast_replay: %zu samples x %zu channels, %llu predictions (%llu held, %llu clamped), "
                 "hop p50 %.3f ms p99 %.3f ms max %.3f ms (ONNX Runtime from C++, no Python)\n",
                 n, C, static_cast<unsigned long long>(c.predictions), static_cast<unsigned long long>(c.held),
                 static_cast<unsigned long long>(c.clamped), ms(h.percentile_ns(0.5)), ms(h.percentile_ns(0.99)),
                 ms(h.max_ns()));
  } catch (const std::exception& e) {
    std::cerr << "gaitcast_replay: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
