#include "gaitcast/bundle.hpp"

#include <sys/stat.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "gaitcast/sha256.hpp"

namespace gaitcast {

namespace {
using nlohmann::json;

// Field access with errors that name the manifest, the field and what was expected.
class Reader {
 public:
  explicit Reader(std::string where) : where_(std::move(where)) {}

  [[noreturn]] void fail(const std::string& field, const std::string& problem) const {
    throw BundleError(where_ + ": field '" + field + "' " + problem);
  }
  const json& node(const json& j, const std::string& parent, const char* key) const {
    const std::string f = parent.empty() ? key : parent + "." + key;
    if (!j.is_object() || !j.contains(key)) fail(f, "is missing");
    return j.at(key);
  }
  double number(const json& j, const std::string& parent, const char* key) const {
    const json& v = node(j, parent, key);
    if (!v.is_number()) fail(name(parent, key), "must be a number, got " + std::string(v.type_name()));
    const double d = v.get<double>();
    if (!std::isfinite(d)) fail(name(parent, key), "must be finite");
    return d;
  }
  double number_or(const json& j, const std::string& parent, const char* key, double dflt) const {
    if (!j.contains(key) || j.at(key).is_null()) return dflt;
    return number(j, parent, key);
  }
  long integer(const json& j, const std::string& parent, const char* key, long min) const {
    const json& v = node(j, parent, key);
    if (!v.is_number_integer()) fail(name(parent, key), "must be an integer, got " + v.dump());
    const long i = v.get<long>();
    if (i < min) fail(name(parent, key), "must be >= " + std::to_string(min) + ", got " + std::to_string(i));
    return i;
  }
  bool boolean(const json& j, const std::string& parent, const char* key) const {
    const json& v = node(j, parent, key);
    if (!v.is_boolean()) fail(name(parent, key), "must be true or false, got " + v.dump());
    return v.get<bool>();
  }
  std::string string(const json& j, const std::string& parent, const char* key) const {
    const json& v = node(j, parent, key);
    if (!v.is_string() || v.get<std::string>().empty()) fail(name(parent, key), "must be a non-empty string");
    return v.get<std::string>();
  }
  std::vector<double> numbers(const json& j, const std::string& parent, const char* key, std::size_t n) const {
    const json& v = node(j, parent, key);
    if (!v.is_array()) fail(name(parent, key), "must be a list of numbers");
    if (v.size() != n) fail(name(parent, key), "must hold " + std::to_string(n) + " values, got " + std::to_string(v.size()));
    std::vector<double> out;
    for (const auto& e : v) {
      if (!e.is_number() || !std::isfinite(e.get<double>())) fail(name(parent, key), "must hold finite numbers only");
      out.push_back(e.get<double>());
    }
    return out;
  }
  static std::string name(const std::string& parent, const char* key) { return parent.empty() ? key : parent + "." + key; }

 private:
  std::string where_;
};

BundleModel read_model(const Reader& r, const json& models, const char* key, const std::string& dir) {
  const std::string p = std::string("models.") + key;
  const json& m = r.node(models, "models", key);
  BundleModel out;
  out.file = r.string(m, p, "file");
  if (out.file.find('/') != std::string::npos || out.file == "..")
    r.fail(p + ".file", "must be a file name inside the bundle, got '" + out.file + "'");
  out.path = dir + "/" + out.file;
  out.sha256 = r.string(m, p, "sha256");
  out.size_bytes = static_cast<std::uint64_t>(r.integer(m, p, "size_bytes", 1));
  out.input = r.string(m, p, "input");
  const json& outs = r.node(m, p, "outputs");
  if (!outs.is_array() || outs.empty()) r.fail(p + ".outputs", "must be a non-empty list of output names");
  for (const auto& o : outs) {
    if (!o.is_string()) r.fail(p + ".outputs", "must hold strings");
    out.outputs.push_back(o.get<std::string>());
  }
  if (m.contains("prepack_weights")) out.prepack_weights = r.boolean(m, p, "prepack_weights");  // optional
  return out;
}

// Size first (a truncated file says so plainly), then the hash.
void check_file(const std::string& dir, const BundleModel& m) {
  struct stat st {};
  if (::stat(m.path.c_str(), &st) != 0)
    throw BundleError("bundle " + dir + ": model file '" + m.file + "' is missing; re-export the bundle (gaitcast export)");
  const auto size = static_cast<std::uint64_t>(st.st_size);
  if (size != m.size_bytes)
    throw BundleError("bundle " + dir + ": model file '" + m.file + "' is " + std::to_string(size) +
                      " bytes, the manifest says " + std::to_string(m.size_bytes) +
                      (size < m.size_bytes ? " (truncated)" : " (altered)") + "; re-export the bundle");
  const std::string h = sha256_file_hex(m.path);
  if (h != m.sha256)
    throw BundleError("bundle " + dir + ": model file '" + m.file + "' was altered: SHA-256 " + h +
                      " does not match the manifest's " + m.sha256 + "; re-export the bundle");
}
}  // namespace

Bundle load_bundle(const std::string& dir_in) {
  std::string dir = dir_in;
  while (dir.size() > 1 && dir.back() == '/') dir.pop_back();
  const std::string mpath = dir + "/manifest.json";
  std::ifstream f(mpath);
  if (!f) throw BundleError("bundle " + dir + ": manifest.json is missing (is this a bundle folder written by gaitcast export?)");
  json j;
  try {
    j = json::parse(f);
  } catch (const json::exception& e) {
    throw BundleError(mpath + ": not valid JSON (" + std::string(e.what()) + ")");
  }
  const Reader r(mpath);
  if (!j.is_object()) throw BundleError(mpath + ": must hold a JSON object");
  if (!j.contains("format") || j["format"] != "gaitcast-bundle")
    throw BundleError(mpath + ": field 'format' must be \"gaitcast-bundle\" (not a gaitcast bundle manifest)");
  Bundle b;
  b.dir = dir;
  b.schema_version = static_cast<int>(r.integer(j, "", "schema_version", 0));
  if (b.schema_version != kBundleSchemaVersion)
    throw BundleError(mpath + ": schema version " + std::to_string(b.schema_version) + ", this runtime reads version " +
                      std::to_string(kBundleSchemaVersion) + "; re-export the bundle with this gaitcast version");

  const json& ch = r.node(j, "", "channels");
  if (!ch.is_array() || ch.empty()) r.fail("channels", "must be a non-empty list of channel names");
  for (const auto& c : ch) {
    if (!c.is_string()) r.fail("channels", "must hold strings");
    b.channels.push_back(c.get<std::string>());
  }
  const std::size_t C = b.channels.size();
  b.fs_hz = r.number(j, "", "fs_hz");
  if (!(b.fs_hz > 0)) r.fail("fs_hz", "must be > 0");

  const json& w = r.node(j, "", "window");
  b.window_length = static_cast<int>(r.integer(w, "window", "length", 2));
  b.stride = static_cast<int>(r.integer(w, "window", "stride", 1));
  b.horizon = static_cast<int>(r.integer(w, "window", "horizon", 0));

  const json& flt = r.node(j, "", "filter");
  const json& sos = r.node(flt, "filter", "sos");
  if (!sos.is_array() || sos.empty()) r.fail("filter.sos", "must be a non-empty list of [b0 b1 b2 a0 a1 a2] rows");
  b.sos.resize(static_cast<Eigen::Index>(sos.size()), 6);
  for (std::size_t i = 0; i < sos.size(); ++i) {
    if (!sos[i].is_array() || sos[i].size() != 6) r.fail("filter.sos", "row " + std::to_string(i) + " must hold 6 numbers");
    for (int k = 0; k < 6; ++k) {
      if (!sos[i][k].is_number()) r.fail("filter.sos", "row " + std::to_string(i) + " must hold numbers");
      b.sos(static_cast<Eigen::Index>(i), k) = sos[i][k].get<double>();
    }
  }
  const double fs_filter = r.number(flt, "filter", "fs");
  if (std::fabs(fs_filter - b.fs_hz) > 1e-9 * b.fs_hz)
    r.fail("filter.fs", "is " + std::to_string(fs_filter) + " Hz but fs_hz is " + std::to_string(b.fs_hz) + " Hz");

  const json& cal = r.node(j, "", "calibration");
  const auto mean = r.numbers(cal, "calibration", "mean", C), sd = r.numbers(cal, "calibration", "std", C);
  b.mean = Eigen::Map<const Eigen::VectorXd>(mean.data(), static_cast<Eigen::Index>(C));
  b.std = Eigen::Map<const Eigen::VectorXd>(sd.data(), static_cast<Eigen::Index>(C));
  for (std::size_t c = 0; c < C; ++c)
    if (!(sd[c] > 0)) r.fail("calibration.std", "must be > 0 for every channel (channel " + b.channels[c] + " is not)");

  const json& var = r.node(j, "", "variant");
  b.decoupled = r.boolean(var, "variant", "decoupled");
  b.activation_filter = r.boolean(var, "variant", "activation_filter");

  const json& models = r.node(j, "", "models");
  b.has_timing = models.contains("timing") && !models["timing"].is_null();
  if (b.activation_filter && !b.has_timing)
    r.fail("models.timing", "is missing: the activation filter needs the timing predictor");
  if (b.has_timing) b.timing = read_model(r, models, "timing", dir);
  b.model = read_model(r, models, "model", dir);
  if (b.has_timing && b.timing.file == b.model.file) r.fail("models", "timing and model must be two files");

  if (b.activation_filter) {
    const json& mk = r.node(j, "", "activation_mask");
    b.mask_bins = static_cast<int>(r.integer(mk, "activation_mask", "bins", 2));
    const json& vals = r.node(mk, "activation_mask", "values");
    if (!vals.is_array() || vals.size() != static_cast<std::size_t>(b.mask_bins))
      r.fail("activation_mask.values", "must hold " + std::to_string(b.mask_bins) + " rows (one per phase bin)");
    for (const auto& row : vals) {
      if (!row.is_array() || row.size() != C)
        r.fail("activation_mask.values", "rows must hold " + std::to_string(C) + " values (one per channel)");
      for (const auto& v : row) {
        if (!v.is_number() || !std::isfinite(v.get<double>())) r.fail("activation_mask.values", "must hold finite numbers");
        b.mask.push_back(v.get<double>());
      }
    }
  }

  const json& out = r.node(j, "", "output");
  b.angle_scale = r.number_or(out, "output", "angle_scale", 1.0);
  b.angle_offset = r.number_or(out, "output", "angle_offset", 0.0);

  const json& s = r.node(j, "", "safety");
  b.safety.min_angle_deg = r.number(s, "safety", "min_angle_deg");
  b.safety.max_angle_deg = r.number(s, "safety", "max_angle_deg");
  b.safety.max_rate_deg_s = r.number(s, "safety", "max_rate_deg_s");
  b.safety.hold_angle_deg = r.number_or(s, "safety", "hold_angle_deg", 0.0);
  if (!(b.safety.min_angle_deg < b.safety.max_angle_deg)) r.fail("safety", "needs min_angle_deg < max_angle_deg");

  b.quality.fs_hz = b.fs_hz;
  if (j.contains("quality") && !j["quality"].is_null()) {
    const json& q = j["quality"];
    const double flat_s = r.number_or(q, "quality", "flat_s", 0.0);
    b.quality.flat_samples = static_cast<int>(std::lround(flat_s * b.fs_hz));
    b.quality.flat_eps = r.number_or(q, "quality", "flat_eps", 0.0);
    b.quality.saturation_abs = r.number_or(q, "quality", "saturation_abs", 0.0);
    b.quality.gap_tolerance = r.number_or(q, "quality", "gap_tolerance_samples", 0.5);
    if (b.quality.flat_samples < 0 || b.quality.flat_eps < 0 || b.quality.saturation_abs < 0 ||
        !(b.quality.gap_tolerance > 0))
      r.fail("quality", "needs flat_s, flat_eps, saturation_abs >= 0 and gap_tolerance_samples > 0");
  }

  if (j.contains("quantization") && !j["quantization"].is_null())
    b.precision = r.string(r.node(j, "", "quantization"), "quantization", "kind");
  if (j.contains("precision_choice") && !j["precision_choice"].is_null()) {
    const std::string chosen = r.string(r.node(j, "", "precision_choice"), "precision_choice", "chosen");
    if (chosen != b.precision)
      r.fail("precision_choice.chosen", "is '" + chosen + "' but the models are '" + b.precision +
                                            "' (quantization.kind); re-export the bundle");
    b.precision_measured = true;
  }

  // Every file is checked before the caller builds anything from the bundle.
  if (b.has_timing) check_file(dir, b.timing);
  check_file(dir, b.model);
  return b;
}

}  // namespace gaitcast
