#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "gaitcast/ort_session.hpp"

namespace {
bool have_library() {
  const char* p = std::getenv("GAITCAST_ORT_LIBRARY");
  return p && *p;
}

std::vector<std::vector<float>> read_io(const std::string& path) {
  std::ifstream f(path);
  std::vector<std::vector<float>> rows;
  std::string line;
  while (std::getline(f, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream is(line);
    rows.emplace_back();
    float v;
    while (is >> v) rows.back().push_back(v);
  }
  return rows;
}
}  // namespace

TEST(Telemetry, LoaderSetsDisableVariableUnlessUserSetIt) {
  ::unsetenv("ORT_DISABLE_TELEMETRY");
  gaitcast::ort::disable_telemetry_env();
  ASSERT_NE(std::getenv("ORT_DISABLE_TELEMETRY"), nullptr);
  EXPECT_STREQ(std::getenv("ORT_DISABLE_TELEMETRY"), "1");
  ::setenv("ORT_DISABLE_TELEMETRY", "0", 1);
  gaitcast::ort::disable_telemetry_env();
  EXPECT_STREQ(std::getenv("ORT_DISABLE_TELEMETRY"), "0");
}

TEST(Telemetry, LoadingTheLibrarySetsItBeforeDlopen) {
  if (!have_library()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set: no ONNX Runtime library found at configure time";
  ::unsetenv("ORT_DISABLE_TELEMETRY");
  auto lib = gaitcast::ort::Library::load();
  EXPECT_STREQ(std::getenv("ORT_DISABLE_TELEMETRY"), "1");
}

TEST(OrtSession, TinyModelMatchesPythonOnnxRuntime) {
  if (!have_library()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set: no ONNX Runtime library found at configure time";
  auto lib = gaitcast::ort::Library::load();
  EXPECT_FALSE(lib->version().empty());
  gaitcast::ort::Session s(lib, "tests/models/tiny.onnx", {{2, 8}});
  auto io = read_io("tests/models/tiny_io.txt");
  ASSERT_EQ(io.size(), 2u);
  ASSERT_EQ(s.input_size(0), io[0].size());
  ASSERT_EQ(s.output_size(0), io[1].size());
  EXPECT_EQ(s.output_shape(0), (std::vector<int64_t>{2, 4}));
  std::copy(io[0].begin(), io[0].end(), s.input(0));
  s.run();
  for (std::size_t i = 0; i < io[1].size(); ++i) EXPECT_NEAR(s.output(0)[i], io[1][i], 1e-6);
  // Buffers are bound once: a second run with new input reuses them.
  std::fill(s.input(0), s.input(0) + s.input_size(0), 0.0f);
  s.run();
  EXPECT_NE(s.output(0)[0], io[1][0]);
}

TEST(OrtSession, RefusesWrongShapeAndMissingFile) {
  if (!have_library()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  auto lib = gaitcast::ort::Library::load();
  EXPECT_THROW(gaitcast::ort::Session(lib, "tests/models/tiny.onnx", {{3, 8}}), std::invalid_argument);
  EXPECT_THROW(gaitcast::ort::Session(lib, "tests/models/missing.onnx", {{2, 8}}), std::runtime_error);
}

TEST(OrtLibrary, BadPathGivesAClearError) {
  try {
    gaitcast::ort::Library::load("/nonexistent/libonnxruntime.so");
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("GAITCAST_ORT_LIBRARY"), std::string::npos);
  }
}
