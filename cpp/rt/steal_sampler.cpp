#include "steal_sampler.hpp"

#include <fcntl.h>
#include <pthread.h>
#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>

#include "clock.hpp"

namespace gaitcast::rt {
namespace {

std::int64_t thread_cpu_ns() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

}  // namespace

StealSampler::StealSampler(std::string path, int loop_cpu, std::vector<int> cpus, double period_s,
                           std::string stat_path)
    : out_(std::move(path)), stat_(std::move(stat_path)), loop_cpu_(loop_cpu), cpus_(std::move(cpus)),
      period_s_(period_s) {}

StealSampler::~StealSampler() { stop(); }

void StealSampler::start() {
  if (th_.joinable()) return;
  stop_ = false;
  th_ = std::thread([this] { run(); });
}

void StealSampler::stop() {
  if (!th_.joinable()) return;
  stop_ = true;
  th_.join();
  std::FILE* f = std::fopen(out_.c_str(), "w");
  if (!f) return;
  std::fprintf(f, "# policy %s\n# start_cpu_ns %lld\n", policy_.c_str(), static_cast<long long>(start_cpu_ns_));
  for (const auto& s : samples_)
    std::fprintf(f, "%lld %lld %lld\n", static_cast<long long>(s.t_us), static_cast<long long>(s.total_ticks),
                 static_cast<long long>(s.loop_ticks));
  if (!error_.empty()) std::fprintf(f, "# error %s\n", error_.c_str());
  std::fprintf(f, "# cpu_ns %lld\n", static_cast<long long>(cpu_ns_));
  std::fclose(f);
}

void StealSampler::run() {
  sched_param sp{};
  sp.sched_priority = 1;  // below every session thread: a gap in its samples is time real-time work lost
  policy_ = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp) == 0 ? "SCHED_FIFO 1" : "SCHED_OTHER";
  if (!cpus_.empty()) {
    cpu_set_t set;
    CPU_ZERO(&set);
    for (int c : cpus_) CPU_SET(c, &set);
    pthread_setaffinity_np(pthread_self(), sizeof set, &set);
  }
  const int fd = ::open(stat_.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    error_ = "cannot read " + stat_;
    return;
  }
  std::string buf(1 << 16, '\0');
  samples_.reserve(4096);
  start_cpu_ns_ = thread_cpu_ns();
  const std::int64_t period_us = std::llround(period_s_ * 1e6);
  std::int64_t next = now_us();
  while (!stop_) {
    const std::int64_t t = now_us();
    const ssize_t n = ::pread(fd, buf.data(), buf.size(), 0);
    std::int64_t total = 0, loop = 0;
    if (n <= 0 || !parse_proc_stat_steal(buf.substr(0, static_cast<std::size_t>(n)), loop_cpu_, total, loop)) {
      error_ = "no steal figure";
      break;
    }
    samples_.push_back({t, total, loop});
    next += period_us;
    sleep_until_us(std::max(next, now_us()));
  }
  ::close(fd);
  cpu_ns_ = thread_cpu_ns();
}

StealRecording StealSampler::recording(bool loop_known) const {
  StealRecording r;
  r.samples = samples_;
  r.tick_ms = 1000.0 / static_cast<double>(sysconf(_SC_CLK_TCK));
  r.period_ms = period_s_ * 1000;
  r.loop_known = loop_known && loop_cpu_ >= 0;
  const std::size_t n = samples_.size();
  double gap = 0;
  for (std::size_t i = 1; i < n; ++i) gap = std::max(gap, static_cast<double>(samples_[i].t_us - samples_[i - 1].t_us));
  auto r3 = [](double x) { return std::round(x * 1000) / 1000; };
  r.cost = {{"period_ms", r.period_ms},
            {"samples", n},
            {"loop_cpu", loop_cpu_ >= 0 ? nlohmann::json(loop_cpu_) : nlohmann::json(nullptr)},
            {"policy", policy_},
            {"cpus", cpus_.empty() ? nlohmann::json(nullptr) : nlohmann::json(cpus_)},
            {"cpu_ms", r3(static_cast<double>(cpu_ns_) / 1e6)},
            {"startup_cpu_ms", r3(static_cast<double>(start_cpu_ns_) / 1e6)},
            {"cpu_us_per_sample",
             n ? nlohmann::json(std::round(static_cast<double>(cpu_ns_ - start_cpu_ns_) / 1e3 / n * 100) / 100)
               : nlohmann::json(nullptr)},
            {"max_gap_ms", n > 1 ? nlohmann::json(std::round(gap / 100) / 10) : nlohmann::json(nullptr)},
            {"thread", true}};
  if (!error_.empty()) r.cost["error"] = error_;
  return r;
}

}  // namespace gaitcast::rt
