// The runtime end to end on the fixture bundles: parity with the offline Python pipeline for any
// block split, the bad-sample hold policy, and refusal of bad bundles.
#include <gtest/gtest.h>

#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>

#include "gaitcast/bundle.hpp"
#include "gaitcast/runtime.hpp"
#include "runtime_fixtures.hpp"

using namespace gaitcast;
using namespace gaitcast_test;
namespace fs = std::filesystem;

namespace {
std::vector<Prediction> run_all(Runtime& rt, const std::vector<float>& raw, int C, unsigned seed, int max_block) {
  std::mt19937 gen(seed);
  std::vector<Prediction> all, out;
  const std::size_t n = raw.size() / C;
  for (std::size_t pos = 0; pos < n;) {
    const std::size_t m = std::min<std::size_t>(n - pos, std::uniform_int_distribution<int>(0, max_block)(gen));
    rt.process(&raw[pos * C], m, out);
    all.insert(all.end(), out.begin(), out.end());
    pos += m;
  }
  return all;
}

void expect_matches(const std::vector<Prediction>& got, const std::string& expected_csv) {
  std::vector<std::string> h;
  auto exp = read_csv(expected_csv, &h);
  ASSERT_EQ(got.size(), exp.size());
  // columns: sample_index,angle_deg,pattern,mu,sigma,phase_start,phase_end,flags,raw_angle_deg
  auto near = [](double a, double b) { return (std::isnan(a) && std::isnan(b)) || std::fabs(a - b) <= 1e-4 * (1 + std::fabs(b)); };
  for (std::size_t i = 0; i < got.size(); ++i) {
    const auto& p = got[i];
    const auto& e = exp[i];
    ASSERT_EQ(p.sample_index, static_cast<std::int64_t>(e[0])) << i;
    EXPECT_TRUE(near(p.angle_deg, e[1])) << i << ": " << p.angle_deg << " vs " << e[1];
    EXPECT_TRUE(near(p.pattern, e[2])) << i;
    EXPECT_TRUE(near(p.mu, e[3])) << i;
    EXPECT_TRUE(near(p.sigma, e[4])) << i;
    EXPECT_TRUE(near(p.phase_start, e[5])) << i;
    EXPECT_TRUE(near(p.phase_end, e[6])) << i;
    EXPECT_EQ(p.flags, static_cast<std::uint32_t>(e[7])) << i;
    EXPECT_TRUE(near(p.raw_angle_deg, e[8])) << i;
  }
}

// A writable copy of a fixture bundle, removed at the end of the test.
struct TempBundle {
  fs::path dir;
  explicit TempBundle(const std::string& name) {
    char tmpl[] = "/tmp/gaitcast-bundle-XXXXXX";
    dir = ::mkdtemp(tmpl);
    fs::copy(kData + "/" + name, dir, fs::copy_options::recursive);
  }
  ~TempBundle() { fs::remove_all(dir); }
  std::string str() const { return dir.string(); }
};

std::string load_error(const std::string& dir) {
  try {
    load_bundle(dir);
  } catch (const BundleError& e) {
    return e.what();
  }
  return "";
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }
}  // namespace

TEST(Bundle, LoadsTheFixture) {
  Bundle b = load_bundle(kData + "/decoupled");
  EXPECT_EQ(b.schema_version, kBundleSchemaVersion);
  EXPECT_EQ(b.channels, (std::vector<std::string>{"RF", "VL", "BF"}));
  EXPECT_EQ(b.window_length, 100);
  EXPECT_EQ(b.stride, 25);
  EXPECT_EQ(b.horizon, 25);
  EXPECT_TRUE(b.decoupled && b.activation_filter && b.has_timing);
  EXPECT_EQ(b.mask.size(), static_cast<std::size_t>(b.mask_bins) * 3);
  Bundle d = load_bundle(kData + "/direct");
  EXPECT_FALSE(d.decoupled || d.activation_filter || d.has_timing);
}

TEST(Bundle, RefusesMissingAlteredTruncatedAndOtherSchema) {
  {
    TempBundle t("decoupled");
    fs::remove(t.dir / "timing.onnx");
    const auto e = load_error(t.str());
    EXPECT_TRUE(contains(e, "'timing.onnx' is missing")) << e;
  }
  {
    TempBundle t("decoupled");
    std::fstream f(t.dir / "model.onnx", std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(200);
    f.put('\x7f');  // same size, different bytes
    f.close();
    const auto e = load_error(t.str());
    EXPECT_TRUE(contains(e, "'model.onnx' was altered: SHA-256")) << e;
  }
  {
    TempBundle t("decoupled");
    fs::resize_file(t.dir / "model.onnx", 1000);
    const auto e = load_error(t.str());
    EXPECT_TRUE(contains(e, "'model.onnx' is 1000 bytes") && contains(e, "truncated")) << e;
  }
  {
    TempBundle t("decoupled");
    std::ifstream in(t.dir / "manifest.json");
    std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    in.close();
    const auto pos = s.find("\"schema_version\": 1");
    ASSERT_NE(pos, std::string::npos);
    s.replace(pos, 19, "\"schema_version\": 2");
    std::ofstream(t.dir / "manifest.json") << s;
    const auto e = load_error(t.str());
    EXPECT_TRUE(contains(e, "schema version 2") && contains(e, "reads version 1")) << e;
  }
  {
    TempBundle t("decoupled");
    std::ofstream(t.dir / "manifest.json") << "{\"format\": \"gaitcast-bundle\", \"schema_version\": 1}";
    const auto e = load_error(t.str());
    EXPECT_TRUE(contains(e, "manifest.json: field 'channels' is missing")) << e;
  }
  {
    TempBundle t("decoupled");
    std::ofstream(t.dir / "manifest.json") << "{ not json";
    EXPECT_TRUE(contains(load_error(t.str()), "not valid JSON"));
  }
  EXPECT_TRUE(contains(load_error("/nonexistent/bundle"), "manifest.json is missing"));
}

TEST(Bundle, ReadsThePrecisionAndRefusesAChoiceThatDisagreesWithTheModels) {
  EXPECT_EQ(load_bundle(kData + "/decoupled").precision, "none");  // quantization: null = float32
  EXPECT_FALSE(load_bundle(kData + "/decoupled").precision_measured);
  auto with_choice = [](const TempBundle& t, const std::string& chosen) {
    std::ifstream in(t.dir / "manifest.json");
    std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    in.close();
    const auto pos = s.rfind('}');
    s.insert(pos, ", \"precision_choice\": {\"chosen\": \"" + chosen + "\"}");
    std::ofstream(t.dir / "manifest.json") << s;
  };
  {
    TempBundle t("decoupled");
    with_choice(t, "none");
    Bundle b = load_bundle(t.str());
    EXPECT_EQ(b.precision, "none");
    EXPECT_TRUE(b.precision_measured);
  }
  {
    TempBundle t("decoupled");
    with_choice(t, "w8c");
    const auto e = load_error(t.str());
    EXPECT_TRUE(contains(e, "precision_choice.chosen") && contains(e, "'w8c'") && contains(e, "'none'")) << e;
  }
}

TEST(Bundle, RefusesAModelThatDoesNotFitTheManifest) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set: no ONNX Runtime library found at configure time";
  // The direct bundle's model has an 'angle' output; a manifest that calls it decoupled is refused
  // while building the runtime (no half-built runtime exists afterwards).
  Bundle b = load_bundle(kData + "/direct");
  b.decoupled = true;
  try {
    Runtime rt(b, ort::Library::load());
    FAIL() << "expected BundleError";
  } catch (const BundleError& e) {
    EXPECT_TRUE(contains(e.what(), "model.onnx") && contains(e.what(), "no output named 'pattern'")) << e.what();
  }
}

TEST(Runtime, MatchesTheOfflinePipelineForAnyBlockSplit) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  int C = 0;
  const auto raw = read_recording(C);
  for (const std::string name : {"decoupled", "direct"}) {
    auto rt = Runtime::open(kData + "/" + name);
    ASSERT_EQ(rt->channels(), C);
    for (unsigned seed : {1u, 2u}) {
      rt->reset();
      SCOPED_TRACE(name + " seed " + std::to_string(seed));
      expect_matches(run_all(*rt, raw, C, seed, seed == 1 ? 7 : 300), kData + "/expected_" + name + ".csv");
    }
    EXPECT_EQ(rt->counters().predictions, rt->histograms().total.count());
    EXPECT_GT(rt->histograms().model.max_ns(), 0);
  }
}

TEST(Runtime, BadSamplesAreFlaggedAndTheLastSafeAngleHeldUntilAFullCleanWindow) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  int C = 0;
  auto raw = read_recording(C);
  auto rt = Runtime::open(kData + "/decoupled");
  const int L = rt->window_length(), S = rt->stride();
  const std::size_t bad_at = 500;  // inside the window of the prediction ending at 524
  raw[bad_at * C + 1] = std::nanf("");
  const auto preds = run_all(*rt, raw, C, 5, 60);
  float held_value = 0;
  int held = 0;
  for (std::size_t i = 0; i < preds.size(); ++i) {
    const auto& p = preds[i];
    const auto e = static_cast<std::size_t>(p.sample_index);
    const bool window_has_bad = e >= bad_at && e - static_cast<std::size_t>(L) < bad_at;
    if (e >= bad_at && e < bad_at + static_cast<std::size_t>(S)) {
      EXPECT_TRUE(p.flags & flags::kNonFiniteInput);
    }
    if (window_has_bad) {
      EXPECT_TRUE(p.flags & flags::kHeld) << e;
      if (held++ == 0) held_value = preds[i - 1].angle_deg;
      EXPECT_EQ(p.angle_deg, held_value) << "held at the last safe angle";
      EXPECT_TRUE(std::isfinite(p.raw_angle_deg));
    } else {
      EXPECT_FALSE(p.flags & flags::kHeld) << e;
    }
  }
  EXPECT_EQ(held, L / S);  // every window that contains the bad sample, and no other
  EXPECT_EQ(rt->counters().held, static_cast<std::uint64_t>(held));
  EXPECT_EQ(rt->quality().counts().nonfinite_samples, 1u);
}

TEST(Runtime, CounterGapIsFlaggedAndHeld) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  int C = 0;
  const auto raw = read_recording(C);
  auto rt = Runtime::open(kData + "/decoupled");
  std::vector<Prediction> out;
  std::uint64_t counter = 0;
  BlockMeta meta;
  meta.first_counter = &counter;
  rt->process(raw.data(), 600, out, meta);
  ASSERT_FALSE(out.empty());
  EXPECT_FALSE(out.back().flags & flags::kHeld);
  counter = 610;  // 10 samples lost between the blocks
  rt->process(&raw[600 * C], 30, out, meta);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_TRUE(out[0].flags & flags::kGap);
  EXPECT_TRUE(out[0].flags & flags::kHeld);
  EXPECT_EQ(rt->quality().counts().gaps, 1u);
  EXPECT_EQ(rt->quality().counts().missing_samples, 10u);
  counter = 640;
  rt->process(&raw[630 * C], 100, out, meta);  // a full clean window after the gap: trusted again
  EXPECT_FALSE(out.back().flags & flags::kHeld);
}
