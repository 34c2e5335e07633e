#include "recording.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace gaitcast::rt {
namespace {

const char* const kMuscles[] = {"RF", "VL", "VM", "VI", "TA", "BF", "ST", "SM", "GM", "GL",
                                "SO", "PL", "PB", "GMAX", "GMED", "TFL", "AL", "SAR", "GRA"};

std::string trim(std::string s) {
  while (!s.empty() && (s.back() == '\r' || s.back() == ' ' || s.back() == '\t')) s.pop_back();
  std::size_t i = 0;
  while (i < s.size() && (s[i] == ' ' || s[i] == '\t')) ++i;
  return s.substr(i);
}

std::string upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream is(line);
  while (std::getline(is, cell, ',')) out.push_back(trim(cell));
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

bool number(const std::string& s, double& v) {
  if (s.empty()) return false;
  char* end = nullptr;
  v = std::strtod(s.c_str(), &end);
  return end && *end == '\0';
}

}  // namespace

Recording read_recording_csv(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error("replay: cannot read recording " + path + ": check the path");
  Recording rec;
  rec.path = path;
  double fs_comment = 0;
  std::vector<int> role;  // per column: channel index, -1 time, -2 knee
  std::vector<double> times;
  int knee_col = -1, time_col = -1;
  std::string line;
  std::size_t lineno = 0;
  bool header = false;
  while (std::getline(f, line)) {
    ++lineno;
    line = trim(line);
    if (line.empty()) continue;
    if (line[0] == '#') {
      std::istringstream is(line.substr(1));
      std::string kv;
      while (is >> kv) {
        const auto eq = kv.find('=');
        if (eq != std::string::npos && kv.substr(0, eq) == "fs") number(kv.substr(eq + 1), fs_comment);
      }
      continue;
    }
    const auto cells = split(line);
    if (!header) {
      header = true;
      for (std::size_t k = 0; k < cells.size(); ++k) {
        const std::string name = upper(cells[k]);
        if (name == "TIME") {
          time_col = static_cast<int>(k);
        } else if (name == "KNEE" || name == "KNEE_ANGLE" || name == "KNEE_DEG") {
          knee_col = static_cast<int>(k);
        } else if (std::find(std::begin(kMuscles), std::end(kMuscles), name) != std::end(kMuscles)) {
          rec.channels.push_back(name);
        } else {
          throw std::runtime_error(path + ":" + std::to_string(lineno) + ": column '" + cells[k] +
                                   "' is neither a muscle code (RF, VL, BF, ...), time nor knee; "
                                   "name the columns as docs/data-format.md (CSV) says");
        }
      }
      if (rec.channels.empty())
        throw std::runtime_error(path + ": the header names no EMG column; add a header row like time,RF,VL,BF,knee");
      continue;
    }
    if (cells.size() != rec.channels.size() + (time_col >= 0) + (knee_col >= 0))
      throw std::runtime_error(path + ":" + std::to_string(lineno) + ": " + std::to_string(cells.size()) +
                               " fields, the header has " +
                               std::to_string(rec.channels.size() + (time_col >= 0) + (knee_col >= 0)));
    for (std::size_t k = 0; k < cells.size(); ++k) {
      double v;
      const int kk = static_cast<int>(k);
      if (kk == knee_col) {
        rec.knee_deg.push_back(number(cells[k], v) ? v : std::nan(""));
      } else if (kk == time_col) {
        if (!number(cells[k], v))
          throw std::runtime_error(path + ":" + std::to_string(lineno) + ": time '" + cells[k] + "' is not a number");
        times.push_back(v);
      } else {
        if (!number(cells[k], v))
          throw std::runtime_error(path + ":" + std::to_string(lineno) + ": EMG field '" + cells[k] +
                                   "' is empty or not a number");
        rec.emg.push_back(static_cast<float>(v));  // parsed as double then rounded, as numpy does
      }
    }
  }
  if (!header || rec.emg.empty()) throw std::runtime_error("replay: " + path + " holds no samples");
  if (fs_comment > 0) {
    rec.fs_hz = fs_comment;
  } else if (times.size() >= 2) {
    std::vector<double> d;
    for (std::size_t i = 1; i < times.size(); ++i) d.push_back(times[i] - times[i - 1]);
    std::nth_element(d.begin(), d.begin() + static_cast<long>(d.size() / 2), d.end());
    const double step = d[d.size() / 2];
    if (step > 0) rec.fs_hz = 1.0 / step;
  }
  if (!(rec.fs_hz > 0))
    throw std::runtime_error(path + ": no sampling rate: add a comment line '# fs=HZ' or a time column");
  return rec;
}

}  // namespace gaitcast::rt
