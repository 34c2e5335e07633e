// Command line of gaitcast-rt: the options of `gaitcast run` that a board needs, and the source
// and sink specs (docs/rt.md). Pure parsing, tested in test_rt.
#pragma once

#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace gaitcast::rt {

class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct SourceSpec {
  std::string kind;  // replay | raw | lsl
  std::string target;  // replay: PATH; raw: "stdin" or the TCP port; lsl: stream name
  std::map<std::string, std::string> params;  // ?key=value&...
};

struct SinkSpec {
  std::string kind;  // uart | slcan | socketcan | none
  std::string target;  // device path or CAN interface
  int baud = 921600;
};

struct Args {
  std::string bundle, source, sink = "none", log, device_log, ort, lsl_library, lsl_config;
  double duration_s = -1, margin_ms = 5.0, timeout_ms = 500;
  bool realtime = true, quiet = false, help = false;
  std::map<std::string, std::string> link_options;
};

std::string usage_text();
Args parse_args(const std::vector<std::string>& argv);  // without the program name; throws UsageError
SourceSpec parse_source_spec(const std::string& spec);   // throws UsageError
SinkSpec parse_sink_spec(const std::string& spec);       // throws UsageError
// A number option (throws UsageError naming `what`).
double parse_number(const std::string& text, const std::string& what);

}  // namespace gaitcast::rt
