#include "open.hpp"

#include <sstream>

#include <climits>
#include <cstdlib>

#include "can_link.hpp"
#include "lsl_source.hpp"
#include "raw_source.hpp"
#include "replay_source.hpp"
#include "uart_link.hpp"

namespace gaitcast::rt {
namespace {

void span(const std::string& text, double& at, double& dur, const std::string& what) {
  const auto c = text.find(':');
  if (c == std::string::npos) throw UsageError(what + "=" + text + ": write AT:DURATION in stream seconds");
  at = parse_number(text.substr(0, c), what + " start");
  dur = parse_number(text.substr(c + 1), what + " duration");
}

}  // namespace

std::unique_ptr<Source> open_source(const SourceSpec& s, const LslSettings& lsl) {
  const auto& p = s.params;
  if (s.kind == "replay") {
    ReplayOptions o;
    if (p.count("speed")) o.speed = parse_number(p.at("speed"), "speed");
    if (p.count("start")) o.start_s = parse_number(p.at("start"), "start");
    if (p.count("duration")) o.duration_s = parse_number(p.at("duration"), "duration");
    if (p.count("block_ms")) o.block_ms = parse_number(p.at("block_ms"), "block_ms");
    if (p.count("stall")) span(p.at("stall"), o.stall_at_s, o.stall_s, "stall");
    if (p.count("nan")) span(p.at("nan"), o.nan_at_s, o.nan_s, "nan");
    return std::make_unique<ReplaySource>(read_recording_csv(s.target), o);
  }
  if (s.kind == "raw") {
    const auto C = static_cast<std::size_t>(parse_number(p.at("channels"), "channels"));
    std::vector<std::string> names;
    if (p.count("names")) {
      std::istringstream is(p.at("names"));
      std::string n;
      while (std::getline(is, n, ',')) names.push_back(n);
      if (names.size() != C)
        throw UsageError("raw source: names= lists " + std::to_string(names.size()) + " channels but channels=" +
                         std::to_string(C));
    }
    const int port = s.target == "stdin" ? -1 : static_cast<int>(parse_number(s.target, "port"));
    return std::make_unique<RawSource>(port, C, parse_number(p.at("fs"), "fs"), names);
  }
  if (s.kind == "lsl") {
    std::string cfg;
    if (lsl.config.empty()) {
      cfg = write_loopback_lsl_config(lsl.log_dir.empty() ? "." : lsl.log_dir);
    } else {
      cfg = lsl.config;
    }
    char real[PATH_MAX];
    if (!::realpath(cfg.c_str(), real))
      throw std::runtime_error("LSL configuration file " + cfg +
                               " does not exist; pass an existing lsl_api.cfg with --lsl-config, or omit it to use "
                               "the loopback-only default");
    const double timeout = p.count("timeout") ? parse_number(p.at("timeout"), "timeout") : 5.0;
    return std::make_unique<LslSource>(LslLibrary::load(lsl.library, real), s.target, timeout);
  }
  throw UsageError("unknown source kind " + s.kind);
}

std::unique_ptr<Link> open_link(const SinkSpec& s, const std::map<std::string, std::string>& options, double timeout_s,
                                const std::string& can_log) {
  std::unique_ptr<Link> link;
  if (s.kind == "none") return std::make_unique<NullLink>();
  if (s.kind == "uart") {
    if (!options.empty()) throw UsageError("--link-option applies to CAN sinks only (uart takes PORT@BAUD)");
    link = std::make_unique<UartLink>(s.target, s.baud);
  } else {
    CanOptions o;
    for (const auto& [k, v] : options) {
      if (k == "profile") o.profile = v;
      else if (k == "motor") o.motor = v;
      else if (k == "motor_id") o.motor_id = static_cast<int>(parse_number(v, "motor_id"));
      else if (k == "gear_ratio") o.gear_ratio = parse_number(v, "gear_ratio");
      else if (k == "offset_rad") o.offset_rad = parse_number(v, "offset_rad");
      else if (k == "kp") o.kp = parse_number(v, "kp");
      else if (k == "kd") o.kd = parse_number(v, "kd");
      else
        throw UsageError("unknown link option '" + k + "': use profile, motor, motor_id, gear_ratio, offset_rad, kp, kd");
    }
    auto bus = s.kind == "slcan" ? open_slcan(s.target, timeout_s) : open_socketcan(s.target);
    link = std::make_unique<CanLink>(std::move(bus), o, can_log);
  }
  link->timeout_s = timeout_s;
  link->get_status();  // a device that does not answer is refused before anything is enabled
  return link;
}

}  // namespace gaitcast::rt
