#include "session.hpp"

#include <pthread.h>
#include <poll.h>
#include <sched.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <cstring>
#include <stdexcept>
#include <unistd.h>

#include "clock.hpp"
#include "device_log.hpp"

namespace gaitcast::rt {
namespace {

// Runtime flag bits (docs/bundle.md): any of these means the prediction is not from a clean window.
constexpr std::uint32_t kNotClean = 4 | 8 | 16 | 32 | 64 | 128;
constexpr std::uint32_t kHeldFlag = 8;
// The runtime's flags go to the session log only: protocol v1 reserves SET_TARGET's flags byte
// ("send 0", docs/protocol.md §2), as gaitcast run's sink does.
constexpr std::uint8_t kWireFlags = 0;
constexpr int kReportedFaults = 1 | 8 | 16 | 32;  // clamp bits are routine, reported through counters

const char* device_state_name(int s) {
  switch (s) {
    case 0: return "IDLE";
    case 1: return "ACTIVE";
    case 2: return "SAFE";
    case 3: return "FAULT";
    default: return "unknown";
  }
}

std::string fault_names(int faults) {
  static const std::pair<int, const char*> names[] = {{1, "watchdog"},          {2, "joint_clamp"},
                                                      {4, "rate_clamp"},        {8, "link_errors"},
                                                      {16, "over_temperature"}, {32, "tracking_error"}};
  std::string out;
  for (const auto& [b, n] : names)
    if (faults & b) out += (out.empty() ? "" : ",") + std::string(n);
  return out;
}

// SCHED_FIFO at prio for the calling thread, and pin it to cpus; returns what was applied.
nlohmann::json place_thread(int prio, const std::vector<int>& cpus) {
  if (prio > 0) {
    sched_param sp{};
    sp.sched_priority = prio;
    pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
  }
  if (!cpus.empty()) {
    cpu_set_t set;
    CPU_ZERO(&set);
    for (int c : cpus) CPU_SET(c, &set);
    pthread_setaffinity_np(pthread_self(), sizeof set, &set);
  }
  int pol = 0;
  sched_param sp{};
  pthread_getschedparam(pthread_self(), &pol, &sp);
  cpu_set_t got;
  CPU_ZERO(&got);
  nlohmann::json c = nlohmann::json::array();
  if (pthread_getaffinity_np(pthread_self(), sizeof got, &got) == 0)
    for (int i = 0; i < CPU_SETSIZE; ++i)
      if (CPU_ISSET(i, &got)) c.push_back(i);
  return {{"policy", pol == SCHED_FIFO ? "SCHED_FIFO" : "SCHED_OTHER"}, {"priority", sp.sched_priority}, {"cpus", c}};
}

}  // namespace

Session::Session(Runtime& rt, Source& source, Link& link, const std::string& log_dir, SessionConfig cfg)
    : rt_(rt), src_(source), link_(link), cfg_(std::move(cfg)), pol_(cfg_.policy) {
  const Bundle& b = rt.bundle();
  fs_ = b.fs_hz;
  check_against_bundle(source, b.channels, fs_);
  L_ = b.window_length;
  S_ = b.stride;
  speed_ = source.speed > 0 ? source.speed : 1.0;
  period_us_ = std::llround(S_ / fs_ / speed_ * 1e6);
  horizon_stream_s_ = b.horizon / fs_;
  horizon_ms_ = horizon_stream_s_ / speed_ * 1000.0;
  period_ms_ = static_cast<double>(period_us_) / 1000.0;
  if (cfg_.pin_cpus) {
    cpu_set_t set;
    CPU_ZERO(&set);
    if (sched_getaffinity(0, sizeof set, &set) == 0) {
      std::vector<int> allowed;
      for (int i = 0; i < CPU_SETSIZE; ++i)
        if (CPU_ISSET(i, &set)) allowed.push_back(i);
      if (allowed.size() >= 2) {  // the loop gets the last CPU to itself
        loop_cpu_ = allowed.back();
        other_cpus_.assign(allowed.begin(), allowed.end() - 1);
      }
    }
  }
  warmup_ms_ = warm_up();
  nlohmann::json meta = {{"bundle", b.dir},
                         {"source", source.name},
                         {"sink", link.spec()},
                         {"channels", source.channels},
                         {"fs_hz", fs_},
                         {"horizon_ms", horizon_ms_},
                         {"period_ms", period_ms_},
                         {"speed", speed_},
                         {"policy",
                          {{"stall_s", pol_.stall_s},
                           {"hold_max_s", pol_.hold_max_s},
                           {"silent_s", pol_.silent_s},
                           {"reconnect_s", pol_.reconnect_s},
                           {"telemetry_wait_s", pol_.telemetry_wait_s},
                           {"status_every_s", pol_.status_every_s},
                           {"fault_cooldown_s", pol_.fault_cooldown_s},
                           {"storm_recoveries", pol_.storm_recoveries},
                           {"storm_window_s", pol_.storm_window_s},
                           {"storm_backoff_s", pol_.storm_backoff_s}}},
                         {"warmup_worst_hop_ms", warmup_ms_},
                         {"host", "gaitcast-rt"}};
  for (auto& [k, v] : cfg_.meta.items()) meta[k] = v;
  log_ = std::make_unique<SessionLogWriter>(log_dir, meta);
}

Session::~Session() {
  tele_stop_ = true;
  if (tele_.joinable()) tele_.join();
}

double Session::warm_up() {
  // ONNX Runtime's first inferences allocate and are many times slower; a slow first cycle after
  // ENABLE would trip the device's watchdog. Noise in, then back to the constructed state.
  const int C = rt_.channels();
  const std::size_t n = static_cast<std::size_t>(L_ + 4 * S_);
  std::mt19937 gen(0);
  std::normal_distribution<float> nd(0.f, 1e-3f);
  std::vector<float> x(n * static_cast<std::size_t>(C));
  for (auto& v : x) v = nd(gen);
  std::vector<Prediction> out;
  out.reserve(rt_.max_predictions(n));
  rt_.process(x.data(), n, out);
  std::int64_t worst = 0;
  for (const auto& p : out) worst = std::max(worst, p.times.total_ns);
  rt_.reset();
  rt_.reset_histograms();
  return static_cast<double>(worst) / 1e6;
}

std::int64_t Session::data_time(std::int64_t end_index, std::int64_t t_arrival, std::int64_t t_capture) {
  // When the block's last sample should have arrived: the sliding minimum (10 s) of arrival minus
  // stream time, plus its stream time; a backlog released after a stall is recognised as old.
  // Stream time is the sample count over the rate, or, where the source stamps its samples (LSL),
  // their capture time: then a stream that stops and comes back with fresh samples is on time at
  // once, which a count cannot tell (it would call the fresh samples as late as the gap was long).
  const double stream_us =
      t_capture ? static_cast<double>(t_capture) : static_cast<double>(end_index) / fs_ / speed_ * 1e6;
  const double off = static_cast<double>(t_arrival) - stream_us;
  while (!offsets_.empty() && offsets_.back().second >= off) offsets_.pop_back();
  offsets_.emplace_back(t_arrival, off);
  while (offsets_.front().first < t_arrival - 10000000) offsets_.pop_front();
  return static_cast<std::int64_t>(offsets_.front().second + stream_us);
}

void Session::event(const std::string& kind, nlohmann::json detail) {
  std::lock_guard<std::recursive_mutex> g(mu_);
  counters_["event_" + kind] += 1;
  detail["state"] = state_name(state_);
  std::lock_guard<std::mutex> lg(log_mu_);
  log_->event(kind, now_us(), std::move(detail));
}

void Session::finish(Row row) {
  std::lock_guard<std::recursive_mutex> g(mu_);
  {
    std::lock_guard<std::mutex> lg(log_mu_);
    log_->row(row);
  }
  rows_.push_back(std::move(row));
}

// ---- loop thread ------------------------------------------------------------------------------

void Session::on_prediction(const Prediction& p) {
  const std::int64_t t_ready = now_us();
  const std::int64_t s = p.sample_index;
  BlockStamp b{0, t_ready, t_ready, t_ready};
  {
    std::lock_guard<std::mutex> g(blocks_mu_);
    while (blocks_.size() > 1 && blocks_.front().end_index <= s) blocks_.pop_front();
    if (!blocks_.empty()) b = blocks_.front();
  }
  Row row;
  row.t_arrival_us = b.t_arrival;
  row.t_handover_us = b.t_handover;
  row.t_ready_us = t_ready;
  row.t_data_us = b.t_data;
  const std::uint32_t flags = p.flags;
  const double angle = p.angle_deg;
  {
    std::lock_guard<std::recursive_mutex> g(mu_);
    if (t_ready - std::min(b.t_arrival, b.t_data) > period_us_) {
      row.action = "stale";  // its data is more than a period old (judged by when it should have come)
      counters_["stale"] += 1;
    } else if (state_ == HostState::kRun || state_ == HostState::kHold) {
      if (state_ == HostState::kHold) {
        state_ = HostState::kRun;
        hold_since_ = 0;
      }
      send(row, angle);
    } else {
      row.action = "safe";
      counters_["not_sent_safe"] += 1;
      if (state_ == HostState::kSafe && !(flags & kNotClean)) want_enable_ = true;  // the reader re-enables
    }
    row.sample_index = s;
    row.t_stream_s = static_cast<double>(s) / fs_;
    row.angle_deg = angle;
    row.pattern = p.pattern;
    row.mu = p.mu;
    row.sigma = p.sigma;
    row.phase_start = p.phase_start;
    row.phase_end = p.phase_end;
    row.flags = flags;
    row.compute_us = p.times.total_ns / 1000;
    row.true_deg = src_.true_angle_at(static_cast<double>(s) / fs_ + horizon_stream_s_);
    if (flags & 16) counters_["predictions_nonfinite_input"] += 1;
    if (flags & kHeldFlag) counters_["predictions_held_by_runtime"] += 1;
    if (row.action == "sent") {
      pending_[static_cast<std::uint16_t>(*row.seq)] = row;
      return;
    }
  }
  finish(std::move(row));
}

void Session::send(Row& row, double angle) {
  const double vel = last_angle_ ? (angle - *last_angle_) / (static_cast<double>(period_us_) / 1e6) : 0.0;
  const auto t_emg = static_cast<std::uint32_t>(*row.t_arrival_us);
  row.t_emg = t_emg;
  std::uint16_t seq;
  std::int64_t t_w;
  try {
    std::lock_guard<std::mutex> g(link_mu_);
    seq = link_.send_target(angle, vel, t_emg, kWireFlags);
    t_w = now_us();
  } catch (const std::exception& e) {  // a broken port: the device is lost, the policy takes over
    row.action = "safe";
    counters_["not_sent_safe"] += 1;
    state_ = HostState::kLost;
    event("send_failed", {{"error", e.what()}});
    return;
  }
  row.seq = seq;
  row.t_written_us = t_w;
  row.action = "sent";
  last_angle_ = angle;
  last_sent_us_ = t_w;
  if (!t_first_send_) t_first_send_ = t_w;
  counters_["targets_sent"] += 1;
}

// ---- telemetry thread -------------------------------------------------------------------------

void Session::telemetry_loop() {
  threads_["telemetry"] = place_thread(cfg_.realtime_priority > 2 ? cfg_.realtime_priority - 2 : 0, other_cpus_);
  while (!tele_stop_) {
    try {
      telemetry_step();
    } catch (const std::exception& e) {  // this thread must outlive any bad reply
      std::int64_t n;
      {
        std::lock_guard<std::recursive_mutex> g(mu_);
        n = ++counters_["telemetry_thread_errors"];
      }
      if (n <= 3) event("telemetry_error", {{"error", e.what()}});
      usleep(10000);
    }
  }
}

void Session::telemetry_step() {
  {
    std::lock_guard<std::recursive_mutex> g(mu_);
    counters_["telemetry_wakeups"] += 1;
  }
  const int fd = link_.fd();
  if (fd >= 0) {
    pollfd p{fd, POLLIN, 0};
    ::poll(&p, 1, 20);  // wakes on a reply
  } else {
    usleep(2000);
  }
  std::vector<Telemetry> replies;
  try {
    std::lock_guard<std::mutex> g(link_mu_);
    replies = link_.poll();
  } catch (const std::exception& e) {
    std::int64_t n;
    {
      std::lock_guard<std::recursive_mutex> g(mu_);
      n = ++counters_["poll_errors"];
    }
    if (n == 1) event("poll_failed", {{"error", e.what()}});
    usleep(20000);  // a vanished port reads as readable at once: do not spin
  }
  for (const auto& r : replies) on_reply(r);
  check_link_errors();
  const std::int64_t now = now_us();
  std::vector<Row> done;
  bool probe, routine;
  {
    std::lock_guard<std::recursive_mutex> g(mu_);
    for (auto it = pending_.begin(); it != pending_.end();) {
      if (now - *it->second.t_written_us > pol_.telemetry_wait_s * 1e6) {
        done.push_back(std::move(it->second));
        it = pending_.erase(it);
        counters_["telemetry_missing"] += 1;
      } else {
        ++it;
      }
    }
    if (link_.has_device() && state_ == HostState::kRun && last_sent_us_ &&
        last_sent_us_ - std::max(last_reply_us_, t_first_send_) > pol_.silent_s * 1e6) {
      state_ = HostState::kLost;
      event("device_silent", {{"silent_ms", static_cast<double>(now - std::max(last_reply_us_, t_first_send_)) / 1000}});
    }
    probe = state_ == HostState::kLost && now - lost_probe_us_ > pol_.reconnect_s * 1e6;
    // Routine STATUS just after a reply: the next target is about a period away.
    routine = link_.has_device() && state_ == HostState::kRun && now - lost_probe_us_ > pol_.status_every_s * 1e6 &&
              now - last_reply_us_ >= 0 && now - last_reply_us_ < 5000;
    if (status_wanted_) {  // the device refused a target: ask it why
      routine = true;
      status_wanted_ = false;
    }
  }
  if (routine) {
    lost_probe_us_ = now;
    probe_device(0.02);  // holds the link at most 20 ms
  }
  for (auto& row : done) finish(std::move(row));
  if (probe) {
    lost_probe_us_ = now;
    probe_device(-1);
  }
}

void Session::check_link_errors() {
  std::map<std::string, std::uint64_t> errs;
  {
    std::lock_guard<std::mutex> g(link_mu_);
    errs = link_.errors;
  }
  for (const auto& [kind, n] : errs) {
    const std::uint64_t seen = link_errors_seen_.count(kind) ? link_errors_seen_[kind] : 0;
    if (n <= seen) continue;
    if (kind == "nack_3") {  // a target refused because the device is not ACTIVE
      std::lock_guard<std::recursive_mutex> g(mu_);
      if (state_ == HostState::kRun || state_ == HostState::kHold) {
        state_ = HostState::kSafe;
        event("safe_state", {{"reason", "device refused targets: not active (NACK 3)"}});
        status_wanted_ = true;
      }
    }
    if (kind == "bus_off") {  // the CAN controller left the bus: nothing reaches the motor
      std::lock_guard<std::recursive_mutex> g(mu_);
      if (state_ == HostState::kRun || state_ == HostState::kHold) {
        state_ = HostState::kLost;
        event("device_silent", {{"reason", "CAN bus-off"}});
      }
    }
    bool report;
    {
      std::lock_guard<std::recursive_mutex> g(mu_);
      report = counters_["reported_" + kind] < 20;  // the log keeps the first 20 of each kind
      if (report) counters_["reported_" + kind] += 1;
    }
    if (report)
      event("link_errors", {{"error", kind}, {"new", n - seen}, {"total", n}});
  }
  link_errors_seen_ = errs;
}

void Session::probe_device(double timeout_s) {
  DeviceStatus st;
  try {
    std::lock_guard<std::mutex> g(link_mu_);
    const double old = link_.timeout_s;
    if (timeout_s > 0) link_.timeout_s = timeout_s;
    try {
      st = link_.get_status();
    } catch (...) {
      link_.timeout_s = old;
      throw;
    }
    link_.timeout_s = old;
  } catch (const std::exception& e) {
    std::int64_t n;
    {
      std::lock_guard<std::recursive_mutex> g(mu_);
      n = ++counters_["status_probe_failed"];
    }
    if (n == 1) event("status_probe_failed", {{"error", e.what()}});
    return;
  }
  on_status(st, now_us());
}

void Session::on_status(const DeviceStatus& st, std::int64_t t_us) {
  last_reply_us_ = t_us;
  const int crc = st.rx_crc_errors + st.rx_frame_errors;
  if (crc > crc_seen_) {
    event("device_rx_errors", {{"total", crc}, {"new", crc - crc_seen_}});
    crc_seen_ = crc;
  }
  {
    std::lock_guard<std::recursive_mutex> g(mu_);
    if (state_ == HostState::kLost) {
      state_ = HostState::kSafe;
      event("device_back", {{"device_state", device_state_name(st.state)}});
    }
  }
  check_device(st.state, st.faults);
}

void Session::on_reply(const Telemetry& t) {
  last_reply_us_ = t.t_host_us;
  std::optional<Row> row;
  {
    std::lock_guard<std::recursive_mutex> g(mu_);
    if (probe_seqs_.count(t.seq)) {  // an angle probe at ENABLE (device_angle)
      probe_seqs_.erase(t.seq);
      {
        std::lock_guard<std::mutex> pg(probe_mu_);
        probe_angle_ = t.angle_deg;
        probe_done_ = true;
      }
      probe_cv_.notify_all();
      return;
    }
    auto it = pending_.find(t.seq);
    if (it != pending_.end()) {
      row = std::move(it->second);
      pending_.erase(it);
    }
    if (state_ == HostState::kLost) {
      state_ = t.state != 1 ? HostState::kSafe : HostState::kRun;
      event("device_back", {{"device_state", device_state_name(t.state)}});
    }
    if (!row) {
      counters_["telemetry_unmatched"] += 1;
    } else {
      if (t.t_rx_us) row->t_rx_us = unwrap32(*t.t_rx_us, *row->t_written_us);
      last_measured_ = t.angle_deg;
      row->t_reply_us = t.t_host_us;
      row->measured_deg = t.angle_deg;
      row->measured_vel_dps = t.velocity_dps;
      row->torque_nm = t.torque_nm;
      row->device_state = t.state;
      row->device_faults = t.faults;
      counters_["telemetry_received"] += 1;
    }
  }
  if (row) finish(std::move(*row));
  check_device(t.state, t.faults);
}

void Session::check_device(int state, int faults) {
  std::lock_guard<std::recursive_mutex> g(mu_);
  const int fresh = faults & ~device_faults_seen_ & kReportedFaults;
  if (fresh) {
    event("device_fault", {{"faults", fault_names(fresh)}, {"device_state", device_state_name(state)}});
    if (fresh & 1) counters_["watchdog_trips"] += 1;
  }
  device_faults_seen_ = faults;
  if (state == 3)  // FAULT (over-temperature, tracking error): let the device cool down
    next_recovery_us_ = std::max(next_recovery_us_, now_us() + static_cast<std::int64_t>(pol_.fault_cooldown_s * 1e6));
  if (state != 1 && (state_ == HostState::kRun || state_ == HostState::kHold)) {
    state_ = HostState::kSafe;
    event("safe_state", {{"reason", std::string("device reports ") + device_state_name(state)}});
  }
}

// ---- reader (main) thread ---------------------------------------------------------------------

void Session::backoff(const std::string& why) {
  ++storms_;
  const double wait = std::min(60.0, pol_.storm_backoff_s * std::pow(2.0, storms_ - 1));
  next_recovery_us_ = now_us() + static_cast<std::int64_t>(wait * 1e6);
  event("recovery_backoff", {{"reason", why}, {"wait_s", wait}});
}

void Session::enable(const std::string& why) {
  DeviceStatus st;
  try {
    std::lock_guard<std::mutex> g(link_mu_);
    link_.clear_faults();  // CLEAR_FAULTS then ENABLE: the device starts from its measured angle
    st = link_.enable();
  } catch (const std::exception& e) {
    const std::string msg = e.what();
    const bool refused = msg.find("refused") != std::string::npos || msg.find("NACK") != std::string::npos;
    {
      std::lock_guard<std::recursive_mutex> g(mu_);
      state_ = refused ? HostState::kSafe : HostState::kLost;
      want_enable_ = false;
    }
    event(refused ? "enable_refused" : "enable_failed", {{"error", msg}});
    if (refused) {
      status_wanted_ = true;
      backoff("the device refused ENABLE");
    }
    return;
  }
  if (st.state != 1) {
    {
      std::lock_guard<std::recursive_mutex> g(mu_);
      state_ = HostState::kSafe;
      want_enable_ = false;
    }
    event("enable_refused", {{"device_state", device_state_name(st.state)}, {"faults", fault_names(st.faults)}});
    backoff("the device refused ENABLE");
    return;
  }
  const auto seed = device_angle();
  {
    std::lock_guard<std::recursive_mutex> g(mu_);
    if (seed) {
      rt_.seed_safety(seed->first);  // the next target is rate limited from the joint's angle
      counters_["safety_seeded"] += 1;
    } else {
      counters_["safety_not_seeded"] += 1;
    }
    state_ = HostState::kRun;
    last_angle_.reset();       // the device starts from its measured angle
    last_sent_us_ = now_us();  // the hold clock starts at ENABLE
    want_enable_ = false;
    last_reply_us_ = std::max(last_reply_us_, now_us());
    counters_["enables"] += 1;
  }
  nlohmann::json d = {{"reason", why}};
  if (seed) {
    d["seed_deg"] = std::round(seed->first * 100) / 100;
    d["seed_from"] = seed->second;
  } else {
    d["seed_from"] = "none";
  }
  event("enabled", d);
  if (why != "session start") {
    const std::int64_t now = now_us();
    recoveries_.push_back(now);
    while (!recoveries_.empty() && recoveries_.front() < now - static_cast<std::int64_t>(pol_.storm_window_s * 1e6))
      recoveries_.pop_front();
    if (static_cast<int>(recoveries_.size()) >= pol_.storm_recoveries) {
      recoveries_.clear();
      char buf[96];
      std::snprintf(buf, sizeof buf, "%d recoveries within %g s", pol_.storm_recoveries, pol_.storm_window_s);
      backoff(buf);
    }
  }
}

std::optional<std::pair<double, std::string>> Session::device_angle(double timeout_s) {
  // CAN's ENTER reply carries the joint's angle. UART's STATUS does not: one probe target goes
  // out (the device rate-limits it from where the joint is), then a target at the measured angle.
  {
    std::lock_guard<std::mutex> g(link_mu_);
    if (auto a = link_.angle_at_enable()) return std::make_pair(*a, std::string("enable reply"));
  }
  if (!link_.has_device()) return std::nullopt;
  const double probe = last_measured_ ? *last_measured_ : rt_.bundle().safety.hold_angle_deg;
  {
    std::lock_guard<std::mutex> pg(probe_mu_);
    probe_done_ = false;
  }
  if (!send_probe(probe)) return std::nullopt;
  {
    std::lock_guard<std::recursive_mutex> g(mu_);
    counters_["angle_probes"] += 1;
  }
  std::unique_lock<std::mutex> pl(probe_mu_);
  if (!probe_cv_.wait_for(pl, std::chrono::microseconds(static_cast<std::int64_t>(timeout_s * 1e6)),
                          [&] { return probe_done_; })) {
    pl.unlock();
    char buf[64];
    std::snprintf(buf, sizeof buf, "no TELEMETRY within %g ms", timeout_s * 1000);
    event("angle_probe_failed", {{"error", buf}});
    return std::nullopt;
  }
  const double m = *probe_angle_;
  pl.unlock();
  send_probe(m);
  return std::make_pair(m, std::string("probe telemetry"));
}

bool Session::send_probe(double angle) {
  // A held target whose TELEMETRY is taken as the joint's angle, not as a session row.
  try {
    std::lock_guard<std::recursive_mutex> g(mu_);  // the telemetry thread matches only once the seq is known
    std::lock_guard<std::mutex> lg(link_mu_);
    probe_seqs_.insert(link_.send_target(angle, 0.0, static_cast<std::uint32_t>(now_us()), kWireFlags));
    return true;
  } catch (const std::exception& e) {
    event("angle_probe_failed", {{"error", e.what()}});
    return false;
  }
}

void Session::send_hold() {
  Row row;
  row.angle_deg = *last_angle_;
  row.flags = kHeldFlag;
  row.action = "held";
  const auto t = static_cast<std::uint32_t>(now_us());
  row.t_emg = t;
  try {
    std::lock_guard<std::mutex> g(link_mu_);
    row.seq = link_.send_target(*last_angle_, 0.0, t, kWireFlags);
    row.t_written_us = now_us();
  } catch (const std::exception& e) {
    state_ = HostState::kLost;
    event("send_failed", {{"error", e.what()}});
    return;
  }
  last_sent_us_ = *row.t_written_us;
  pending_[static_cast<std::uint16_t>(*row.seq)] = row;
  counters_["targets_held"] += 1;
}

void Session::policy_tick(std::int64_t now, bool stalled) {
  // A target missing for 1.5 periods is replaced by the last safe one (HOLD) well before the
  // device's watchdog (3 periods) trips; holding lasts at most hold_max_s, then SAFE.
  bool disable = false, want;
  {
    std::lock_guard<std::recursive_mutex> g(mu_);
    if (state_ == HostState::kRun && last_sent_us_ && now - last_sent_us_ > 1.5 * static_cast<double>(period_us_)) {
      state_ = HostState::kHold;
      hold_since_ = now;
      event("hold", {{"reason", stalled ? "source stalled" : "no prediction in time"}});
    }
    if (state_ == HostState::kHold) {
      if (now - hold_since_ > pol_.hold_max_s * 1e6) {
        state_ = HostState::kSafe;
        char buf[96];
        std::snprintf(buf, sizeof buf, "no fresh prediction for more than %g s%s", pol_.hold_max_s,
                      stalled ? " (source stalled)" : "");
        event("safe_state", {{"reason", buf}});
        disable = true;
      } else if (now - last_sent_us_ >= period_us_ && last_angle_) {
        send_hold();
      }
    }
    want = want_enable_;
  }
  if (disable) disable_quietly();
  if (want && now >= next_recovery_us_) enable("clean prediction after a safe state");
}

void Session::disable_quietly() {
  try {
    std::lock_guard<std::mutex> g(link_mu_);
    link_.disable();
  } catch (const std::exception& e) {
    event("disable_failed", {{"error", e.what()}});
  }
}

nlohmann::json Session::run(const std::atomic<bool>& stop) {
  const std::string rt_note = [&]() -> std::string {
    if (cfg_.realtime_priority <= 1) return "not requested";
    sched_param sp{};
    sp.sched_priority = cfg_.realtime_priority - 1;
    const int e = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
    return e == 0 ? "" : "SCHED_FIFO refused for the reader (" + std::string(std::strerror(e)) +
                             "); needs CAP_SYS_NICE or an rtprio limit: expect occasional late cycles under load";
  }();
  threads_["reader"] = place_thread(0, other_cpus_);
  counters_["reader_realtime"] = rt_note.empty();
  if (!rt_note.empty()) event("reader_not_realtime", {{"note", rt_note}});

  queue_ = std::make_unique<SampleQueue>(rt_.channels(), static_cast<std::size_t>(30.0 * fs_));
  LoopConfig lc;
  lc.period = std::chrono::microseconds(period_us_);
  lc.realtime_priority = cfg_.realtime_priority;
  lc.lock_memory = false;
  lc.wake_on_data = true;
  lc.cpu = loop_cpu_;
  lc.watchdog_margin = std::chrono::microseconds(static_cast<std::int64_t>(cfg_.margin_ms * 1000));
  loop_ = std::make_unique<FixedPeriodLoop>(rt_, *queue_, [this](const Prediction& p) { on_prediction(p); }, lc);
  tele_stop_ = false;
  tele_ = std::thread([this] { telemetry_loop(); });
  steal_ = std::make_unique<StealSampler>(log_->folder() + "/steal.txt", loop_cpu_, other_cpus_);
  steal_->start();

  const std::size_t C = static_cast<std::size_t>(rt_.channels());
  bool started = false, stalled = false;
  std::int64_t t_first = 0, last_data = 0, last_progress = 0;
  std::string end_reason = "source ended";
  try {
    while (true) {
      if (stop) {
        end_reason = "stopped by signal";
        break;
      }
      auto blk = src_.read(0.02);
      const std::int64_t now = now_us();
      if (blk) {
        const std::size_t n = blk->rows(C);
        const std::int64_t end_index = blk->start_index + static_cast<std::int64_t>(n);
        // Recorded before the push: the loop wakes on it and its sink looks it up.
        const std::int64_t t_data = data_time(end_index, blk->t_arrival_us, blk->t_capture_us);
        const std::int64_t t_hand = now_us();
        {
          std::lock_guard<std::mutex> g(blocks_mu_);
          blocks_.push_back({end_index, blk->t_arrival_us, t_hand, t_data});
        }
        const std::size_t acc = queue_->push(blk->samples.data(), n);
        if (acc < n) {
          std::lock_guard<std::recursive_mutex> g(mu_);
          counters_["queue_dropped_samples"] += static_cast<std::int64_t>(n - acc);
        }
        if (stalled) {
          event("source_resumed", {{"gap_ms", static_cast<double>(blk->t_arrival_us - last_data) / 1000}});
          stalled = false;
        }
        last_data = blk->t_arrival_us;
        if (!t_first) t_first = blk->t_arrival_us;
        if (!started && end_index >= L_ - S_) {
          usleep(static_cast<useconds_t>(cfg_.margin_ms * 1000));
          loop_->start();
          started = true;
          enable("session start");
        }
      } else if (src_.finished) {
        if (!src_.end_reason.empty()) end_reason = src_.end_reason;
        break;
      }
      if (started && !stalled && last_data && now - last_data > pol_.stall_s * 1e6) {
        stalled = true;
        {
          std::lock_guard<std::recursive_mutex> g(mu_);
          counters_["source_stalls"] += 1;
        }
        event("source_stall", {{"no_data_ms", static_cast<double>(now - last_data) / 1000}});
      }
      if (started) policy_tick(now, stalled);
      if (cfg_.duration_s >= 0 && t_first && now - t_first > cfg_.duration_s * 1e6) {
        end_reason = "duration reached";
        break;
      }
      if (cfg_.progress && now - last_progress > 1000000) {
        last_progress = now;
        std::lock_guard<std::recursive_mutex> g(mu_);
        std::fprintf(stdout, "  %6.1f s  state %-6s targets %5lld  telemetry %5lld  stale %lld\n",
                     t_first ? static_cast<double>(now - t_first) / 1e6 : 0.0, state_name(state_),
                     static_cast<long long>(counters_["targets_sent"]),
                     static_cast<long long>(counters_["telemetry_received"]), static_cast<long long>(counters_["stale"]));
        std::fflush(stdout);
      }
    }
  } catch (...) {
    loop_->stop();
    disable_quietly();
    throw;
  }
  loop_->stop();
  disable_quietly();
  {
    std::lock_guard<std::recursive_mutex> g(mu_);
    state_ = HostState::kSafe;
  }
  const std::int64_t t_end = now_us() + static_cast<std::int64_t>(pol_.telemetry_wait_s * 1e6);
  while (now_us() < t_end) {
    {
      std::lock_guard<std::recursive_mutex> g(mu_);
      if (pending_.empty()) break;
    }
    usleep(5000);
  }
  tele_stop_ = true;
  tele_.join();
  std::vector<Row> rest;
  {
    std::lock_guard<std::recursive_mutex> g(mu_);
    for (auto& [seq, row] : pending_) rest.push_back(std::move(row));
    pending_.clear();
    counters_["telemetry_missing"] += static_cast<std::int64_t>(rest.size());
  }
  for (auto& row : rest) finish(std::move(row));
  auto key = [](const Row& r) { return r.t_ready_us ? *r.t_ready_us : (r.t_written_us ? *r.t_written_us : 0); };
  std::stable_sort(rows_.begin(), rows_.end(), [&](const Row& a, const Row& b) { return key(a) < key(b); });
  if (!cfg_.device_log.empty()) merge_device_log();
  steal_->stop();
  nlohmann::json s = summary(end_reason);
  if (auto si = src_.info(); !si.is_null()) s["source"] = si;
  log_->meta["counters"] = s["counters"];
  log_->close(s);
  return s;
}

void Session::merge_device_log() {
  const auto recs = read_target_log(cfg_.device_log);
  counters_["device_log_matched"] = merge_target_log(rows_, recs, !link_.is_can());
  log_->rewrite(rows_);
}

}  // namespace gaitcast::rt
