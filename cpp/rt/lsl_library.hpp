// liblsl (Lab Streaming Layer), loaded at run time by path: the build never depends on it.
// Before the library loads, LSLAPICFG points at gaitcast's loopback-only configuration (the bytes
// of python/gaitcast/online/lsl_loopback.cfg), as gaitcast.online.lsl_env does for pylsl: a
// stream of a person's muscle signals is never announced on the lab network by accident.
#pragma once

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

namespace gaitcast::rt {

// The library cannot be found or is too old. main() refuses with exit 3 and this text.
class LslUnavailable : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The liblsl C-API functions the inlet uses, declared from liblsl's documented C API (lsl_c.h,
// API version 1.13 and later). Objects are opaque pointers; lsl_channel_format_t is a C enum.
struct LslApi {
  using Info = void*;
  using Inlet = void*;
  using Xml = void*;
  std::int32_t (*library_version)();
  double (*local_clock)();
  std::int32_t (*resolve_byprop)(Info* buffer, std::uint32_t buffer_elements, const char* prop, const char* value,
                                 std::int32_t minimum, double timeout);
  void (*destroy_streaminfo)(Info);
  Inlet (*create_inlet)(Info, std::int32_t max_buflen, std::int32_t max_chunklen, std::int32_t recover);
  void (*destroy_inlet)(Inlet);
  Info (*get_fullinfo)(Inlet, double timeout, std::int32_t* ec);
  void (*open_stream)(Inlet, double timeout, std::int32_t* ec);
  void (*close_stream)(Inlet);
  double (*time_correction)(Inlet, double timeout, std::int32_t* ec);
  unsigned long (*pull_chunk_f)(Inlet, float* data, double* timestamps, unsigned long data_elements,
                                unsigned long timestamp_elements, double timeout, std::int32_t* ec);
  std::int32_t (*get_channel_count)(Info);
  double (*get_nominal_srate)(Info);
  int (*get_channel_format)(Info);
  const char* (*get_name)(Info);
  const char* (*get_source_id)(Info);
  const char* (*get_hostname)(Info);
  Xml (*get_desc)(Info);
  Xml (*child)(Xml, const char* name);
  Xml (*next_sibling_n)(Xml, const char* name);
  const char* (*child_value_n)(Xml, const char* name);
  std::int32_t (*empty)(Xml);
};

// lsl_error_code_t and lsl_channel_format_t values (lsl_c.h).
inline constexpr std::int32_t kLslTimeoutError = -1, kLslLostError = -2;
inline constexpr int kLslFloat32 = 1, kLslDouble64 = 2;

// Writes the loopback-only configuration to DIR/lsl_api.cfg and returns its path.
std::string write_loopback_lsl_config(const std::string& dir);

class LslLibrary {
 public:
  // The library: `requested` (--lsl-library), else $GAITCAST_LSL_LIBRARY, else liblsl.so.2 and
  // liblsl.so through the dynamic loader. LSLAPICFG is set to `config` first (overwriting any value
  // in the environment, as lsl_env.configure does). Throws LslUnavailable naming the options.
  static std::shared_ptr<LslLibrary> load(const std::string& requested, const std::string& config);
  ~LslLibrary();
  LslLibrary(const LslLibrary&) = delete;
  LslLibrary& operator=(const LslLibrary&) = delete;
  const LslApi& api() const { return api_; }
  const std::string& path() const { return path_; }
  const std::string& config() const { return config_; }
  int version() const { return version_; }  // e.g. 118 for 1.18

 private:
  LslLibrary() = default;
  void* handle_ = nullptr;
  std::string path_, config_;
  int version_ = 0;
  LslApi api_{};
};

}  // namespace gaitcast::rt
