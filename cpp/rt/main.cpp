// gaitcast-rt: a bundle online without Python (docs/rt.md). Source -> the runtime's fixed-period
// loop -> the exoskeleton over UART (protocol v1) or CAN (MIT mode), with `gaitcast run`'s safety
// and fault policy and session log. Exit status: 0 done (also after SIGINT/SIGTERM), 2 usage,
// 3 refused before anything was enabled (bundle, source, device), 1 failed while running.
#include <cmath>
#include <csignal>
#include <cstdio>
#include <ctime>
#include <iostream>

#include "args.hpp"
#include "gaitcast/runtime.hpp"
#include "open.hpp"
#include "preflight.hpp"
#include "session.hpp"

namespace {

std::atomic<bool> g_stop{false};
extern "C" void on_signal(int) { g_stop = true; }

void print_summary(const nlohmann::json& s) {
  auto f = [](const nlohmann::json& v, int nd) {
    if (!v.is_number()) return std::string("n/a");
    char b[32];
    std::snprintf(b, sizeof b, "%.*f", nd, v.get<double>());
    return std::string(b);
  };
  std::printf("session: %lld targets sent, %lld telemetry, %lld held, %lld stale (%s)\n",
              s["targets_sent"].get<long long>(), s["telemetry_received"].get<long long>(),
              s["targets_held"].get<long long>(), s["stale"].get<long long>(), s["end_reason"].get<std::string>().c_str());
  std::printf("  end-to-end latency (arrival -> %s): p50 %s ms, p99 %s ms, max %s ms\n",
              s["e2e_ends_at"].get<std::string>().c_str(), f(s["e2e_p50_ms"], 3).c_str(), f(s["e2e_p99_ms"], 3).c_str(),
              f(s["e2e_max_ms"], 3).c_str());
  std::printf("  lead time (horizon %g ms - latency): p50 %s ms, worst %s ms\n", s["horizon_ms"].get<double>(),
              f(s["lead_time_ms"], 2).c_str(), f(s["lead_time_min_ms"], 2).c_str());
  const auto& lp = s["loop"];
  // As gaitcast run's steal_note: how many misses fell where the hypervisor stole CPU time.
  std::string note;
  if (s["missed_deadlines"].get<long long>() > 0 && s.contains("missed_deadlines_during_steal")) {
    const long long unknown = s["missed_deadlines_steal_unknown"].get<long long>();
    note = " (" + std::to_string(s["missed_deadlines_during_steal"].get<long long>()) +
           " while the hypervisor stole the loop's CPU, " +
           std::to_string(s["missed_deadlines_during_host_steal"].get<long long>()) + " with steal on any CPU, " +
           std::to_string(s["missed_deadlines_during_stall"].get<long long>()) + " in a stall of the sampler's CPU; " +
           std::to_string(s["missed_deadlines_unexplained"].get<long long>()) + " with neither" +
           (unknown ? ", " + std::to_string(unknown) + " not placed" : std::string()) + ")";
  }
  std::printf("  missed deadlines %lld%s; loop: %s, %llu cycles, %llu overruns\n", s["missed_deadlines"].get<long long>(),
              note.c_str(), lp["realtime"].get<bool>() ? "SCHED_FIFO" : "not real-time",
              lp["cycles"].get<unsigned long long>(), lp["overruns"].get<unsigned long long>());
  const auto& c = s["counters"];
  if (c.contains("host_steal_ms")) {
    std::string loop = c.contains("loop_cpu_steal_ms") ? ", " + f(c["loop_cpu_steal_ms"], 1) + " ms of it on the loop's CPU" : "";
    std::printf("  hypervisor steal during the session: %s ms%s\n", f(c["host_steal_ms"], 1).c_str(), loop.c_str());
  }
  std::string ev;
  for (auto& [k, v] : s["counters"].items())
    if (k.rfind("event_", 0) == 0) ev += (ev.empty() ? "" : ", ") + k.substr(6) + " " + std::to_string(v.get<long long>());
  if (!ev.empty()) std::printf("  events: %s\n", ev.c_str());
  if (s.contains("source") && s["source"].contains("capture_to_arrival_ms")) {
    const auto& src = s["source"];
    const auto& d = src["capture_to_arrival_ms"];
    std::printf("  LSL %s: capture -> arrival p50 %s ms, p99 %s ms, max %s ms (time correction %s ms)\n",
                src["library_version"].get<std::string>().c_str(), f(d["p50"], 3).c_str(), f(d["p99"], 3).c_str(),
                f(d["max"], 3).c_str(),
                src.contains("time_correction_ms") ? f(src["time_correction_ms"]["last"], 3).c_str() : "n/a");
  }
}

int refuse(const std::string& what) {
  std::cerr << "gaitcast-rt: refused: " << what << "\n";
  return 3;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace gaitcast::rt;
  Args args;
  try {
    args = parse_args(std::vector<std::string>(argv + 1, argv + argc));
  } catch (const UsageError& e) {
    std::cerr << "gaitcast-rt: " << e.what() << "\n" << usage_text();
    return 2;
  }
  if (args.help) {
    std::cout << usage_text();
    return 0;
  }
  struct sigaction sa{};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  std::signal(SIGPIPE, SIG_IGN);

  std::string log = args.log;
  if (log.empty()) {
    char b[64];
    const std::time_t t = std::time(nullptr);
    std::strftime(b, sizeof b, "runs/session-%Y%m%d-%H%M%S", std::localtime(&t));
    log = b;
  }
  // Each check before anything is enabled: bundle (hashes), source (channels, rate), device (it
  // answers; UART: it holds the bundle's limits, read back).
  std::unique_ptr<gaitcast::Runtime> rt;
  try {
    rt = gaitcast::Runtime::open(args.bundle, args.ort);
  } catch (const gaitcast::BundleError& e) {
    return refuse(e.what());
  } catch (const std::exception& e) {
    return refuse(std::string("cannot run the bundle: ") + e.what() +
                  " (point --ort or GAITCAST_ORT_LIBRARY at libonnxruntime.so)");
  }
  std::unique_ptr<Source> source;
  try {
    const SourceSpec spec = parse_source_spec(args.source);
    if (spec.kind == "lsl") std::system(("mkdir -p '" + log + "'").c_str());
    source = open_source(spec, LslSettings{args.lsl_library, args.lsl_config, log});
    check_against_bundle(*source, rt->bundle().channels, rt->bundle().fs_hz);
  } catch (const std::exception& e) {
    return refuse(e.what());
  }
  std::unique_ptr<Link> link;
  try {
    const SinkSpec sink = parse_sink_spec(args.sink);
    std::string can_log;
    if (sink.kind == "slcan" || sink.kind == "socketcan") {
      std::system(("mkdir -p '" + log + "'").c_str());
      can_log = log + "/can.log";
    }
    link = open_link(sink, args.link_options, args.timeout_ms / 1000.0, can_log);
  } catch (const std::exception& e) {
    return refuse(std::string("the device does not answer or cannot be opened: ") + e.what());
  }
  // The bundle's limits: UART to the device (read back), CAN to the host-side link. session.json's
  // "preflight" says what holds them, as gaitcast run's PreflightReport.as_dict().
  const auto& lim = rt->bundle().safety;
  auto limits_json = [](double lo, double hi, double rate) {
    return nlohmann::json{{"min_angle_deg", lo}, {"max_angle_deg", hi}, {"max_rate_deg_s", rate}};
  };
  nlohmann::json preflight = {{"limits", limits_json(lim.min_angle_deg, lim.max_angle_deg, lim.max_rate_deg_s)}};
  try {
    if (auto* uart = dynamic_cast<UartLink*>(link.get())) write_limits(*uart, lim);
    if (auto* can = dynamic_cast<CanLink*>(link.get())) {
      write_limits(*can, lim);
      preflight["device_limits"] = limits_json(can->min_deg(), can->max_deg(), can->max_rate_dps());
      const auto [lo, hi] = can->motor_knee_range();
      preflight["motor_knee_range_deg"] = {std::round(lo * 100) / 100, std::round(hi * 100) / 100};
      if (can->last_measured_deg()) preflight["first_angle_deg"] = std::round(*can->last_measured_deg() * 100) / 100;
    }
  } catch (const std::exception& e) {
    return refuse(e.what());
  }
  try {
    SessionConfig cfg;
    cfg.duration_s = args.duration_s;
    cfg.margin_ms = args.margin_ms;
    cfg.realtime_priority = args.realtime ? 80 : 0;
    cfg.progress = !args.quiet;
    cfg.device_log = args.device_log;
    std::string cmd;
    for (int i = 0; i < argc; ++i) cmd += (i ? " " : "") + std::string(argv[i]);
    cfg.meta = {{"command", cmd}, {"preflight", preflight}};
    Session session(*rt, *source, *link, log, cfg);
    std::printf("gaitcast-rt: %s (%zu ch at %g Hz) -> %s -> %s; log %s\n", source->name.c_str(),
                source->channels.size(), source->fs_hz, args.bundle.c_str(), link->spec().c_str(), log.c_str());
    std::fflush(stdout);
    const auto s = session.run(g_stop);
    print_summary(s);
  } catch (const std::exception& e) {
    std::cerr << "gaitcast-rt: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
