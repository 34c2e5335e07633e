// The online session (python/gaitcast/online/session.py) without Python: source -> the runtime's
// FixedPeriodLoop (woken by data) -> link -> telemetry, with the same fault policy, safety seeding
// at ENABLE and session log.
//   reader (the calling thread)  reads the source, stamps arrival and hand-over, pushes to the
//                                loop's queue; runs the policy clock (stalls, holds, re-enable)
//   loop                         the runtime's C++ loop: each prediction is stamped ready, sent,
//                                stamped written
//   telemetry                    poll()s the link, matches TELEMETRY to targets, watches for a
//                                silent or faulted device, asks STATUS once a second
#pragma once

#include <atomic>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "gaitcast/fixed_period_loop.hpp"
#include "gaitcast/runtime.hpp"
#include "link.hpp"
#include "policy.hpp"
#include "session_log.hpp"
#include "source.hpp"
#include "steal_sampler.hpp"

namespace gaitcast::rt {

struct SessionConfig {
  double duration_s = -1;   // < 0: until the source ends or a signal
  double margin_ms = 5.0;   // the loop's watchdog slack (docs/online.md)
  int realtime_priority = 80;
  bool pin_cpus = true;
  bool progress = true;
  std::string device_log;   // the simulator's --target-log: adds device apply times at the end
  nlohmann::json meta;
  FaultPolicy policy;
};

class Session {
 public:
  // Checks the source against the bundle first (throws std::runtime_error naming the fix).
  Session(Runtime& rt, Source& source, Link& link, const std::string& log_dir, SessionConfig cfg);
  ~Session();
  // Runs until the source ends, the duration passes or `stop` becomes true. Returns the summary.
  nlohmann::json run(const std::atomic<bool>& stop);

 private:
  struct BlockStamp {
    std::int64_t end_index, t_arrival, t_handover, t_data;
  };
  double warm_up();
  std::int64_t data_time(std::int64_t end_index, std::int64_t t_arrival, std::int64_t t_capture);
  void event(const std::string& kind, nlohmann::json detail = nlohmann::json::object());
  void finish(Row row);
  void on_prediction(const Prediction& p);
  void send(Row& row, double angle);  // the row keeps the runtime's flags; the wire gets 0
  void send_hold();
  bool send_probe(double angle);
  void telemetry_loop();
  void telemetry_step();
  void check_link_errors();
  void probe_device(double timeout_s);
  void on_status(const DeviceStatus& st, std::int64_t t_us);
  void on_reply(const Telemetry& t);
  void check_device(int state, int faults);
  void backoff(const std::string& why);
  void enable(const std::string& why);
  std::optional<std::pair<double, std::string>> device_angle(double timeout_s = 0.03);
  void policy_tick(std::int64_t now, bool stalled);
  void disable_quietly();
  void merge_device_log();
  nlohmann::json summary(const std::string& end_reason);

  Runtime& rt_;
  Source& src_;
  Link& link_;
  SessionConfig cfg_;
  FaultPolicy pol_;
  double fs_, speed_, horizon_stream_s_, horizon_ms_, period_ms_;
  int L_, S_;
  std::int64_t period_us_;
  int loop_cpu_ = -1;
  std::vector<int> other_cpus_;
  double warmup_ms_ = 0;
  std::unique_ptr<SessionLogWriter> log_;
  std::unique_ptr<SampleQueue> queue_;
  std::unique_ptr<FixedPeriodLoop> loop_;
  std::unique_ptr<StealSampler> steal_;  // hypervisor steal, for the summary's attribution

  std::recursive_mutex mu_;  // state, pending, counters (taken before link_mu_, never after)
  std::mutex link_mu_;       // every link call
  std::mutex log_mu_;
  std::mutex blocks_mu_;
  HostState state_ = HostState::kWarmup;
  std::deque<BlockStamp> blocks_;
  std::deque<std::pair<std::int64_t, double>> offsets_;
  std::map<std::uint16_t, Row> pending_;
  std::vector<Row> rows_;
  std::map<std::string, std::int64_t> counters_;
  std::optional<double> last_angle_, last_measured_, probe_angle_;
  std::int64_t last_sent_us_ = 0, last_reply_us_ = 0, t_first_send_ = 0, hold_since_ = 0, lost_probe_us_ = 0;
  std::int64_t next_recovery_us_ = 0;
  bool want_enable_ = false, status_wanted_ = false;
  int crc_seen_ = 0, device_faults_seen_ = 0, storms_ = 0;
  std::map<std::string, std::uint64_t> link_errors_seen_;
  std::deque<std::int64_t> recoveries_;
  std::set<std::uint16_t> probe_seqs_;
  std::mutex probe_mu_;
  std::condition_variable probe_cv_;
  bool probe_done_ = false;
  std::atomic<bool> tele_stop_{false};
  std::thread tele_;
  nlohmann::json threads_ = nlohmann::json::object();
};

}  // namespace gaitcast::rt
