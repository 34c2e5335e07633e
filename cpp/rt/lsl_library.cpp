#include "lsl_library.hpp"

#include <dlfcn.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sys/stat.h>
#include <vector>

#include "lsl_loopback_cfg.hpp"

namespace gaitcast::rt {
namespace {

const char* const kHowToGet =
    "LSL sources need liblsl at run time (gaitcast-rt is never linked against it): pass --lsl-library PATH or set "
    "GAITCAST_LSL_LIBRARY, or install liblsl.so.2 where the dynamic loader finds it. `pip install pylsl` ships it as "
    "SITE-PACKAGES/pylsl/lib/liblsl.so.2 (python3 -c \"import importlib.util, os; print(os.path.dirname("
    "importlib.util.find_spec('pylsl').origin) + '/lib')\") on x86-64; on an aarch64 board pylsl's wheel "
    "ships no library: install liblsl's own release package or build liblsl from source (docs/rt.md, \"LSL\")";

template <class F>
void bind(void* h, const std::string& path, const char* name, F& fn) {
  fn = reinterpret_cast<F>(::dlsym(h, name));
  if (!fn)
    throw LslUnavailable("'" + path + "' has no " + name + ": not liblsl >= 1.13 (" + kHowToGet + ")");
}

}  // namespace

std::string write_loopback_lsl_config(const std::string& dir) {
  ::mkdir(dir.c_str(), 0777);
  const std::string path = dir + "/lsl_api.cfg";
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f << kLslLoopbackConfig;
  f.close();
  if (!f) throw std::runtime_error("cannot write the LSL configuration " + path + ": " + std::strerror(errno));
  return path;
}

std::shared_ptr<LslLibrary> LslLibrary::load(const std::string& requested, const std::string& config) {
  // liblsl reads the file named by LSLAPICFG once, when it first configures itself: set it before
  // the library is even mapped.
  if (::setenv("LSLAPICFG", config.c_str(), 1) != 0)
    throw std::runtime_error(std::string("cannot set LSLAPICFG: ") + std::strerror(errno));
  std::vector<std::string> tries;
  const char* env = std::getenv("GAITCAST_LSL_LIBRARY");
  if (!requested.empty()) tries = {requested};
  else if (env && *env) tries = {env};
  else tries = {"liblsl.so.2", "liblsl.so"};
  std::string errors;
  void* h = nullptr;
  std::string path;
  for (const auto& t : tries) {
    h = ::dlopen(t.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (h) {
      path = t;
      break;
    }
    const char* e = ::dlerror();
    errors += (errors.empty() ? "" : "; ") + std::string(e ? e : t + ": not found");
  }
  if (!h) throw LslUnavailable("cannot load liblsl (" + errors + "). " + kHowToGet);
  std::shared_ptr<LslLibrary> lib(new LslLibrary());
  lib->handle_ = h;
  lib->path_ = path;
  lib->config_ = config;
  LslApi& a = lib->api_;
  bind(h, path, "lsl_library_version", a.library_version);
  bind(h, path, "lsl_local_clock", a.local_clock);
  bind(h, path, "lsl_resolve_byprop", a.resolve_byprop);
  bind(h, path, "lsl_destroy_streaminfo", a.destroy_streaminfo);
  bind(h, path, "lsl_create_inlet", a.create_inlet);
  bind(h, path, "lsl_destroy_inlet", a.destroy_inlet);
  bind(h, path, "lsl_get_fullinfo", a.get_fullinfo);
  bind(h, path, "lsl_open_stream", a.open_stream);
  bind(h, path, "lsl_close_stream", a.close_stream);
  bind(h, path, "lsl_time_correction", a.time_correction);
  bind(h, path, "lsl_pull_chunk_f", a.pull_chunk_f);
  bind(h, path, "lsl_get_channel_count", a.get_channel_count);
  bind(h, path, "lsl_get_nominal_srate", a.get_nominal_srate);
  bind(h, path, "lsl_get_channel_format", a.get_channel_format);
  bind(h, path, "lsl_get_name", a.get_name);
  bind(h, path, "lsl_get_source_id", a.get_source_id);
  bind(h, path, "lsl_get_hostname", a.get_hostname);
  bind(h, path, "lsl_get_desc", a.get_desc);
  bind(h, path, "lsl_child", a.child);
  bind(h, path, "lsl_next_sibling_n", a.next_sibling_n);
  bind(h, path, "lsl_child_value_n", a.child_value_n);
  bind(h, path, "lsl_empty", a.empty);
  lib->version_ = a.library_version();
  if (lib->version_ < 113)
    throw LslUnavailable("'" + path + "' is liblsl " + std::to_string(lib->version_ / 100) + "." +
                         std::to_string(lib->version_ % 100) + "; gaitcast-rt needs 1.13 or later. " + kHowToGet);
  return lib;
}

// The library stays mapped: liblsl keeps background threads (resolver, time service) that may
// outlive the last inlet, and unmapping their code under them would crash at exit.
LslLibrary::~LslLibrary() = default;

}  // namespace gaitcast::rt
