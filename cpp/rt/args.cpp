#include "args.hpp"

#include <cmath>
#include <cstdlib>

namespace gaitcast::rt {

std::string usage_text() {
  return "usage: gaitcast-rt --bundle DIR --source SPEC [--sink SPEC] [--duration S] [--log DIR]\n"
         "                   [--device-log CSV] [--link-option KEY=VALUE]... [--margin-ms M]\n"
         "                   [--timeout-ms T] [--ort LIBONNXRUNTIME] [--no-realtime] [--quiet]\n"
         "                   [--lsl-library LIBLSL] [--lsl-config LSL_API.CFG]\n"
         "  sources: replay:FILE.csv[?speed=F&start=S&duration=S&block_ms=10&stall=AT:DUR&nan=AT:DUR]\n"
         "           raw:stdin?channels=C&fs=HZ[&names=RF,VL,...]\n"
         "           raw:tcp:PORT?channels=C&fs=HZ      (listens on 127.0.0.1:PORT, one client)\n"
         "           lsl:NAME[?timeout=S]               (liblsl loaded at run time: --lsl-library,\n"
         "                                              GAITCAST_LSL_LIBRARY or liblsl.so.2; loopback only)\n"
         "  sinks:   uart:PORT[@BAUD]  can:slcan:PORT  can:socketcan:CHANNEL  none\n"
         "  link options (CAN): profile=legacy|cubemars_v3 motor=AK80-9 motor_id=1 gear_ratio=1\n"
         "                      offset_rad=0 kp=100 kd=2\n"
         "Ctrl-C or SIGTERM: DISABLE, flush the log, exit 0. docs/rt.md has the details.\n";
}

double parse_number(const std::string& text, const std::string& what) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || !std::isfinite(v))
    throw UsageError(what + ": '" + text + "' is not a number");
  return v;
}

Args parse_args(const std::vector<std::string>& argv) {
  Args a;
  for (std::size_t i = 0; i < argv.size(); ++i) {
    const std::string& k = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argv.size()) throw UsageError(k + " needs a value; see --help");
      return argv[++i];
    };
    if (k == "--help" || k == "-h") a.help = true;
    else if (k == "--bundle") a.bundle = value();
    else if (k == "--source") a.source = value();
    else if (k == "--sink") a.sink = value();
    else if (k == "--log") a.log = value();
    else if (k == "--device-log") a.device_log = value();
    else if (k == "--ort") a.ort = value();
    else if (k == "--lsl-library") a.lsl_library = value();
    else if (k == "--lsl-config") a.lsl_config = value();
    else if (k == "--duration") {
      a.duration_s = parse_number(value(), "--duration");
      if (!(a.duration_s > 0)) throw UsageError("--duration must be > 0 seconds");
    }
    else if (k == "--margin-ms") a.margin_ms = parse_number(value(), "--margin-ms");
    else if (k == "--timeout-ms") a.timeout_ms = parse_number(value(), "--timeout-ms");
    else if (k == "--no-realtime") a.realtime = false;
    else if (k == "--quiet") a.quiet = true;
    else if (k == "--link-option") {
      const std::string kv = value();
      const auto eq = kv.find('=');
      if (eq == std::string::npos || eq == 0)
        throw UsageError("--link-option '" + kv + "': write KEY=VALUE, e.g. profile=cubemars_v3");
      a.link_options[kv.substr(0, eq)] = kv.substr(eq + 1);
    } else {
      throw UsageError("unknown option '" + k + "'; see --help");
    }
  }
  if (a.help) return a;
  if (a.bundle.empty()) throw UsageError("--bundle DIR is required (a folder written by gaitcast export)");
  if (a.source.empty()) throw UsageError("--source SPEC is required, e.g. replay:rec.csv or raw:stdin?channels=3&fs=500");
  if (!(a.margin_ms >= 0)) throw UsageError("--margin-ms must be >= 0");
  if (!(a.timeout_ms > 0)) throw UsageError("--timeout-ms must be > 0");
  parse_source_spec(a.source);
  parse_sink_spec(a.sink);
  return a;
}

SourceSpec parse_source_spec(const std::string& spec) {
  SourceSpec s;
  const auto colon = spec.find(':');
  if (colon == std::string::npos)
    throw UsageError("source '" + spec + "': write replay:FILE.csv, raw:stdin?channels=C&fs=HZ, raw:tcp:PORT?... or lsl:NAME");
  s.kind = spec.substr(0, colon);
  std::string rest = spec.substr(colon + 1);
  const auto q = rest.find('?');
  if (q != std::string::npos) {
    std::string query = rest.substr(q + 1);
    rest = rest.substr(0, q);
    std::size_t pos = 0;
    while (pos <= query.size()) {
      const auto amp = query.find('&', pos);
      const std::string kv = query.substr(pos, amp == std::string::npos ? std::string::npos : amp - pos);
      if (!kv.empty()) {
        const auto eq = kv.find('=');
        if (eq == std::string::npos || eq == 0)
          throw UsageError("source '" + spec + "': option '" + kv + "' is not KEY=VALUE");
        s.params[kv.substr(0, eq)] = kv.substr(eq + 1);
      }
      if (amp == std::string::npos) break;
      pos = amp + 1;
    }
  }
  s.target = rest;
  auto allow = [&](std::initializer_list<const char*> keys) {
    for (const auto& [k, v] : s.params) {
      bool ok = false;
      for (const char* a : keys) ok |= k == a;
      if (!ok) throw UsageError("source '" + spec + "': unknown option '" + k + "'");
    }
  };
  if (s.kind == "replay") {
    if (s.target.empty()) throw UsageError("source '" + spec + "': give the recording, replay:FILE.csv");
    allow({"speed", "start", "duration", "block_ms", "stall", "nan"});
  } else if (s.kind == "raw") {
    if (s.target.rfind("tcp:", 0) == 0) {
      const std::string port = s.target.substr(4);
      const double p = parse_number(port, "source '" + spec + "' port");
      if (p < 1 || p > 65535 || p != std::floor(p)) throw UsageError("source '" + spec + "': port must be 1..65535");
      s.target = port;
    } else if (s.target != "stdin") {
      throw UsageError("source '" + spec + "': a raw stream comes on stdin (raw:stdin?...) or TCP (raw:tcp:PORT?...)");
    }
    allow({"channels", "fs", "names"});
    if (!s.params.count("channels") || !s.params.count("fs"))
      throw UsageError("source '" + spec + "': a raw stream has no header: declare ?channels=C&fs=HZ (checked against the bundle)");
    const double c = parse_number(s.params["channels"], "channels");
    if (c < 1 || c != std::floor(c)) throw UsageError("source '" + spec + "': channels must be a positive integer");
    if (!(parse_number(s.params["fs"], "fs") > 0)) throw UsageError("source '" + spec + "': fs must be > 0");
  } else if (s.kind == "lsl") {
    if (s.target.empty()) throw UsageError("source '" + spec + "': give the stream name, lsl:NAME");
    allow({"timeout"});
    if (s.params.count("timeout") && !(parse_number(s.params["timeout"], "timeout") > 0))
      throw UsageError("source '" + spec + "': timeout must be > 0 seconds");
  } else {
    throw UsageError("unknown source kind '" + s.kind + "' in '" + spec + "': use replay, raw or lsl");
  }
  return s;
}

SinkSpec parse_sink_spec(const std::string& spec) {
  SinkSpec s;
  if (spec == "none") {
    s.kind = "none";
    return s;
  }
  if (spec.rfind("uart:", 0) == 0) {
    s.kind = "uart";
    s.target = spec.substr(5);
    const auto at = s.target.rfind('@');
    if (at != std::string::npos) {
      const double b = parse_number(s.target.substr(at + 1), "baud rate in '" + spec + "'");
      if (b <= 0 || b != std::floor(b)) throw UsageError("baud rate in '" + spec + "' must be a positive integer");
      s.baud = static_cast<int>(b);
      s.target = s.target.substr(0, at);
    }
  } else if (spec.rfind("can:slcan:", 0) == 0) {
    s.kind = "slcan";
    s.target = spec.substr(10);
  } else if (spec.rfind("can:socketcan:", 0) == 0) {
    s.kind = "socketcan";
    s.target = spec.substr(14);
  } else {
    throw UsageError("sink '" + spec + "': use uart:PORT[@BAUD], can:slcan:PORT, can:socketcan:CHANNEL or none");
  }
  if (s.target.empty()) throw UsageError("sink '" + spec + "' names no device");
  return s;
}

}  // namespace gaitcast::rt
