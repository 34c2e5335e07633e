// From the command line's specs to a source and a link (the refusals name the problem and the fix).
#pragma once

#include <memory>

#include "args.hpp"
#include "link.hpp"
#include "source.hpp"

namespace gaitcast::rt {

// Where an LSL source gets liblsl and its configuration (docs/rt.md "LSL").
struct LslSettings {
  std::string library;  // --lsl-library ("" : $GAITCAST_LSL_LIBRARY, then liblsl.so.2 / liblsl.so)
  std::string config;   // --lsl-config ("" : the loopback-only file, written to log_dir/lsl_api.cfg)
  std::string log_dir;  // the session folder (exists)
};

// Throws std::runtime_error (bad file, stream not found, ...) or LslUnavailable (no liblsl).
std::unique_ptr<Source> open_source(const SourceSpec& spec, const LslSettings& lsl = {});
// Opens the device and checks that it answers (STATUS on UART, a zero-gain command on CAN);
// throws LinkError naming the fix. can_log: where CAN traffic goes in candump format ("" none).
std::unique_ptr<Link> open_link(const SinkSpec& spec, const std::map<std::string, std::string>& options,
                                double timeout_s, const std::string& can_log);

}  // namespace gaitcast::rt
