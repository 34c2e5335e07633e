#include <gtest/gtest.h>

#include "args.hpp"

using namespace gaitcast::rt;

TEST(Args, ParsesTheOptionsOfARun) {
  Args a = parse_args({"--bundle", "b", "--source", "replay:r.csv?speed=2&stall=1:0.5", "--sink", "uart:/dev/ttyS1@115200",
                       "--duration", "3", "--link-option", "profile=cubemars_v3", "--no-realtime", "--quiet"});
  EXPECT_EQ(a.bundle, "b");
  EXPECT_EQ(a.duration_s, 3.0);
  EXPECT_FALSE(a.realtime);
  EXPECT_TRUE(a.quiet);
  EXPECT_EQ(a.link_options.at("profile"), "cubemars_v3");
  const SourceSpec s = parse_source_spec(a.source);
  EXPECT_EQ(s.kind, "replay");
  EXPECT_EQ(s.target, "r.csv");
  EXPECT_EQ(s.params.at("speed"), "2");
  EXPECT_EQ(s.params.at("stall"), "1:0.5");
  const SinkSpec k = parse_sink_spec(a.sink);
  EXPECT_EQ(k.kind, "uart");
  EXPECT_EQ(k.target, "/dev/ttyS1");
  EXPECT_EQ(k.baud, 115200);
}

TEST(Args, SinksAndRawSources) {
  EXPECT_EQ(parse_sink_spec("uart:/tmp/exo").baud, 921600);
  EXPECT_EQ(parse_sink_spec("can:slcan:/tmp/x").kind, "slcan");
  EXPECT_EQ(parse_sink_spec("can:socketcan:can0").target, "can0");
  EXPECT_EQ(parse_sink_spec("none").kind, "none");
  const SourceSpec r = parse_source_spec("raw:tcp:5555?channels=3&fs=500&names=RF,VL,BF");
  EXPECT_EQ(r.kind, "raw");
  EXPECT_EQ(r.target, "5555");
  EXPECT_EQ(r.params.at("names"), "RF,VL,BF");
  EXPECT_EQ(parse_source_spec("raw:stdin?channels=2&fs=1000").target, "stdin");
  EXPECT_EQ(parse_source_spec("lsl:emg").target, "emg");
}

TEST(Args, BadInputIsRefusedWithTheFix) {
  auto msg = [](std::vector<std::string> v) {
    try {
      parse_args(v);
    } catch (const UsageError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(msg({"--source", "replay:x.csv"}).find("--bundle DIR is required"), std::string::npos);
  EXPECT_NE(msg({"--bundle", "b", "--source", "raw:stdin"}).find("declare ?channels=C&fs=HZ"), std::string::npos);
  EXPECT_NE(msg({"--bundle", "b", "--source", "raw:tcp:99999?channels=3&fs=500"}).find("port"), std::string::npos);
  EXPECT_NE(msg({"--bundle", "b", "--source", "replay:x?speeed=2"}).find("unknown option 'speeed'"), std::string::npos);
  EXPECT_NE(msg({"--bundle", "b", "--source", "replay:x", "--sink", "serial:/dev/x"}).find("uart:PORT"),
            std::string::npos);
  EXPECT_NE(msg({"--bundle", "b", "--source", "replay:x", "--sink", "uart:/dev/x@fast"}).find("not a number"),
            std::string::npos);
  EXPECT_NE(msg({"--bundle", "b", "--source", "replay:x", "--duration", "-1"}).find("> 0"), std::string::npos);
  EXPECT_NE(msg({"--bundle", "b", "--source", "replay:x", "--link-option", "profile"}).find("KEY=VALUE"),
            std::string::npos);
  EXPECT_NE(msg({"--bundle"}).find("needs a value"), std::string::npos);
  EXPECT_NE(msg({"--frobnicate"}).find("unknown option"), std::string::npos);
}

TEST(Args, TheLslSourceAndItsLibrary) {
  const Args a = parse_args({"--bundle", "B", "--source", "lsl:emg?timeout=2.5", "--lsl-library", "/opt/liblsl.so.2",
                             "--lsl-config", "my.cfg"});
  EXPECT_EQ(a.lsl_library, "/opt/liblsl.so.2");
  EXPECT_EQ(a.lsl_config, "my.cfg");
  const SourceSpec s = parse_source_spec(a.source);
  EXPECT_EQ(s.kind, "lsl");
  EXPECT_EQ(s.target, "emg");
  EXPECT_EQ(s.params.at("timeout"), "2.5");
  EXPECT_THROW(parse_source_spec("lsl:emg?timeout=0"), UsageError);
  EXPECT_THROW(parse_source_spec("lsl:emg?channels=3"), UsageError);  // the stream describes itself
  EXPECT_THROW(parse_source_spec("lsl:"), UsageError);
  EXPECT_THROW(parse_args({"--bundle", "B", "--source", "lsl:emg", "--lsl-library"}), UsageError);
}
