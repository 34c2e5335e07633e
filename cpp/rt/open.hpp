// From the command line's specs to a source and a link (the refusals name the problem and the fix).
#pragma once

#include <memory>

#include "args.hpp"
#include "link.hpp"
#include "source.hpp"

namespace gaitcast::rt {

// Throws std::runtime_error (bad file, LSL not built in, ...).
std::unique_ptr<Source> open_source(const SourceSpec& spec);
// Opens the device and checks that it answers (STATUS on UART, a zero-gain command on CAN);
// throws LinkError naming the fix. can_log: where CAN traffic goes in candump format ("" none).
std::unique_ptr<Link> open_link(const SinkSpec& spec, const std::map<std::string, std::string>& options,
                                double timeout_s, const std::string& can_log);

}  // namespace gaitcast::rt
