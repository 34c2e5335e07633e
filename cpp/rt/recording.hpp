// A recording in gaitcast's CSV convention (docs/data-format.md, "CSV"): `# key=value` comment
// lines (fs, subject, trial), a header row naming the muscle columns (and optionally time and
// the knee angle), then one row per EMG sample. `gaitcast.data.csvfmt.write_csv` writes it, and
// `gaitcast run --source replay:FILE.csv` reads the same file.
#pragma once

#include <string>
#include <vector>

namespace gaitcast::rt {

struct Recording {
  std::string path;
  std::vector<std::string> channels;  // EMG columns in file order
  double fs_hz = 0;
  std::vector<float> emg;             // rows x channels
  std::vector<double> knee_deg;       // on the EMG rows (NaN where empty); empty without a knee column
  std::size_t rows() const { return channels.empty() ? 0 : emg.size() / channels.size(); }
};

// Throws std::runtime_error naming the file, the line and the fix.
Recording read_recording_csv(const std::string& path);

}  // namespace gaitcast::rt
