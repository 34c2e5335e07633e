// gaitcast_replay: replays a recording through the C++ runtime and prints one CSV row per
// prediction, with no Python in the process.
//
//   gaitcast_replay BUNDLE RECORDING.csv [--block N] [--ort LIBONNXRUNTIME] [--out PREDS.csv]
//                   [--realtime [--speed X] [--no-rt]]
//
// --realtime runs the online path instead: a producer thread queues the samples at the recording's
// pace (X times faster with --speed) and the fixed-period loop (period = stride, absolute deadlines,
// SCHED_FIFO + mlockall when permitted, --no-rt: neither) drains the queue and writes each
// prediction from its sink.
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

#include <chrono>
#include <thread>

#include "gaitcast/fixed_period_loop.hpp"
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
  std::cerr << "usage: gaitcast_replay BUNDLE RECORDING.csv [--block N] [--ort LIBONNXRUNTIME] [--out PREDS.csv]"
               " [--realtime [--speed X] [--no-rt]]\n";
  return 2;
}

void print_row(std::FILE* out, const gaitcast::Prediction& p) {
  std::fprintf(out, "%lld,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%u\n", static_cast<long long>(p.sample_index), p.angle_deg,
               p.pattern, p.mu, p.sigma, p.phase_start, p.phase_end, p.flags);
}

double ms(std::int64_t ns) { return static_cast<double>(ns) / 1e6; }

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) return usage();
  std::string bundle_dir = argv[1], rec_path = argv[2], ort_lib, out_path;
  long block = 0;
  bool realtime = false, no_rt = false;
  double speed = 1.0;
  for (int i = 3; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--realtime") {
      realtime = true;
      continue;
    }
    if (a == "--no-rt") {
      no_rt = true;
      continue;
    }
    if (i + 1 >= argc) return usage();
    if (a == "--block") block = std::atol(argv[++i]);
    else if (a == "--speed") speed = std::atof(argv[++i]);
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
    if (realtime) {
      if (!(speed > 0)) throw std::runtime_error("--speed must be > 0");
      const double period_s = static_cast<double>(b.stride) / b.fs_hz / speed;
      gaitcast::SampleQueue queue(static_cast<int>(C), static_cast<std::size_t>(2 * b.fs_hz));
      gaitcast::LoopConfig cfg;
      cfg.period = std::chrono::nanoseconds(static_cast<std::int64_t>(period_s * 1e9));
      if (no_rt) {
        cfg.realtime_priority = 0;
        cfg.lock_memory = false;
      }
      gaitcast::FixedPeriodLoop loop(*rt, queue, [out](const gaitcast::Prediction& p) { print_row(out, p); }, cfg);
      loop.start();
      // Producer: one stride of samples per period, on absolute deadlines, like an amplifier.
      auto next = std::chrono::steady_clock::now();
      for (std::size_t pos = 0; pos < n; pos += static_cast<std::size_t>(b.stride)) {
        next += cfg.period;
        std::this_thread::sleep_until(next);
        queue.push(&data[pos * C], std::min<std::size_t>(static_cast<std::size_t>(b.stride), n - pos));
      }
      while (queue.size() > 0) std::this_thread::sleep_for(cfg.period / 4);
      std::this_thread::sleep_for(2 * cfg.period);  // the last block's cycle
      loop.stop();
      const auto st = loop.stats();
      std::fprintf(stderr,
                   "gaitcast_replay: loop period %.3f ms, %llu cycles, %llu overruns, %llu missed, %llu dropped samples; "
                   "SCHED_FIFO %s%s%s; mlockall %s%s%s\n",
                   period_s * 1e3, static_cast<unsigned long long>(st.cycles), static_cast<unsigned long long>(st.overruns),
                   static_cast<unsigned long long>(st.missed_cycles), static_cast<unsigned long long>(queue.dropped()),
                   st.realtime ? "on" : "off", st.realtime ? "" : ": ", st.realtime_note.c_str(),
                   st.memory_locked ? "on" : "off", st.memory_locked ? "" : ": ", st.memory_note.c_str());
      std::fprintf(stderr, "gaitcast_replay: cycle p50 %.3f ms p99 %.3f ms p99.9 %.3f ms max %.3f ms; wake-up late p99 %.3f ms\n",
                   ms(st.cycle.percentile_ns(0.5)), ms(st.cycle.percentile_ns(0.99)), ms(st.cycle.percentile_ns(0.999)),
                   ms(st.cycle.max_ns()), ms(st.wake_late.percentile_ns(0.99)));
    } else {
      std::vector<gaitcast::Prediction> preds;
      preds.reserve(rt->max_predictions(blk));
      for (std::size_t pos = 0; pos < n; pos += blk) {
        const std::size_t m = std::min(blk, n - pos);
        rt->process(&data[pos * C], m, preds);
        for (const auto& p : preds) print_row(out, p);
      }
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
