#include "gaitcast/fixed_period_loop.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <time.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace gaitcast {

namespace {
std::int64_t mono_ns() {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

void sleep_until_ns(std::int64_t t) {
  timespec ts{};
  ts.tv_sec = t / 1000000000LL;
  ts.tv_nsec = t % 1000000000LL;
  while (::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}
}  // namespace

SampleQueue::SampleQueue(int channels, std::size_t capacity)
    : C_(channels), cap_(capacity), buf_(static_cast<std::size_t>(channels > 0 ? channels : 0) * capacity) {
  if (channels < 1 || capacity < 1) throw std::invalid_argument("SampleQueue: channels and capacity must be >= 1");
}

std::size_t SampleQueue::push(const float* rows, std::size_t n) {
  std::lock_guard<std::mutex> lock(mu_);
  if (count_ == 0) head_index_ = next_index_;
  const std::size_t take = std::min(n, cap_ - count_);
  for (std::size_t i = 0; i < take; ++i) {
    const std::size_t slot = (head_ + count_ + i) % cap_;
    std::memcpy(&buf_[slot * C_], rows + i * C_, sizeof(float) * C_);
  }
  count_ += take;
  dropped_ += n - take;
  next_index_ += n;  // dropped samples consume their indices: the consumer sees the jump
  last_push_ns_ = mono_ns();
  cv_.notify_all();  // under the lock: a waiter cannot miss it between its check and its wait
  return take;
}

std::uint64_t SampleQueue::offered() const {
  std::lock_guard<std::mutex> lock(mu_);
  return next_index_;
}

std::int64_t SampleQueue::last_push_ns() const {
  std::lock_guard<std::mutex> lock(mu_);
  return last_push_ns_;
}

bool SampleQueue::wait_for_index(std::uint64_t index, std::int64_t deadline_ns, const std::atomic<bool>& cancel) {
  std::unique_lock<std::mutex> lock(mu_);
  // libstdc++'s steady_clock is CLOCK_MONOTONIC, the clock of every deadline here.
  const std::chrono::steady_clock::time_point tp{std::chrono::nanoseconds(deadline_ns)};
  cv_.wait_until(lock, tp, [&] { return next_index_ >= index || cancel.load(); });
  return next_index_ >= index;
}

void SampleQueue::wake() {
  std::lock_guard<std::mutex> lock(mu_);
  cv_.notify_all();
}

std::size_t SampleQueue::pop(float* dst, std::size_t max_samples, std::uint64_t& first_index) {
  std::lock_guard<std::mutex> lock(mu_);
  first_index = head_index_;
  const std::size_t take = std::min(max_samples, count_);
  for (std::size_t i = 0; i < take; ++i)
    std::memcpy(dst + i * C_, &buf_[((head_ + i) % cap_) * C_], sizeof(float) * C_);
  head_ = (head_ + take) % cap_;
  count_ -= take;
  head_index_ += take;
  return take;
}

std::uint64_t SampleQueue::dropped() const {
  std::lock_guard<std::mutex> lock(mu_);
  return dropped_;
}

std::size_t SampleQueue::size() const {
  std::lock_guard<std::mutex> lock(mu_);
  return count_;
}

FixedPeriodLoop::FixedPeriodLoop(Runtime& runtime, SampleQueue& queue, Sink sink, const LoopConfig& cfg)
    : rt_(runtime), queue_(queue), sink_(std::move(sink)), cfg_(cfg),
      block_(queue.capacity() * static_cast<std::size_t>(queue.channels())) {
  if (queue.channels() != runtime.channels())
    throw std::invalid_argument("FixedPeriodLoop: the queue has " + std::to_string(queue.channels()) +
                                " channels, the runtime's bundle " + std::to_string(runtime.channels()));
  if (cfg.period.count() <= 0) throw std::invalid_argument("FixedPeriodLoop: period must be > 0");
  preds_.reserve(runtime.max_predictions(queue.capacity()));
  sink_ns_.resize(preds_.capacity());
}

FixedPeriodLoop::~FixedPeriodLoop() { stop(); }

void FixedPeriodLoop::setup_realtime() {
  std::lock_guard<std::mutex> lock(stats_mu_);
  if (cfg_.lock_memory) {
    if (::mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
      stats_.memory_locked = true;
    } else {
      stats_.memory_note = std::string("mlockall failed: ") + std::strerror(errno) +
                           " (needs CAP_IPC_LOCK or a higher RLIMIT_MEMLOCK: ulimit -l)";
    }
  } else {
    stats_.memory_note = "not requested";
  }
  if (cfg_.realtime_priority > 0) {
    sched_param sp{};
    sp.sched_priority = cfg_.realtime_priority;
    const int rc = ::pthread_setschedparam(::pthread_self(), SCHED_FIFO, &sp);
    int pol = SCHED_OTHER;
    sched_param now{};
    if (rc == 0 && ::pthread_getschedparam(::pthread_self(), &pol, &now) == 0 && pol == SCHED_FIFO) {
      stats_.realtime = true;  // read back: what the kernel applied, not what was asked
      stats_.policy_priority = now.sched_priority;
    } else {
      stats_.realtime_note = std::string("SCHED_FIFO priority ") + std::to_string(cfg_.realtime_priority) +
                             " refused: " + std::strerror(rc) +
                             " (needs CAP_SYS_NICE or an rtprio limit: /etc/security/limits.conf)";
    }
  } else {
    stats_.realtime_note = "not requested";
  }
  if (cfg_.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cfg_.cpu, &set);
    const int rc = ::pthread_setaffinity_np(::pthread_self(), sizeof(set), &set);
    if (rc == 0) {
      stats_.cpu = cfg_.cpu;
    } else {
      stats_.cpu_note = "pinning to CPU " + std::to_string(cfg_.cpu) + " refused: " + std::strerror(rc);
    }
  }
}

std::uint64_t FixedPeriodLoop::next_boundary() const {
  // The runtime predicts at samples L-1, L-1+S, ...: the first of them not yet processed.
  const std::uint64_t L = static_cast<std::uint64_t>(rt_.window_length());
  const std::uint64_t S = static_cast<std::uint64_t>(rt_.stride());
  const std::uint64_t seen = rt_.samples_seen();
  const std::uint64_t k = seen + 1 > L ? (seen + 1 - L + S - 1) / S : 0;
  return L - 1 + k * S;
}

void FixedPeriodLoop::cycle_once() {
  std::uint64_t first = 0;
  const std::size_t n = queue_.pop(block_.data(), queue_.capacity(), first);
  BlockMeta meta;
  meta.first_counter = &first;
  rt_.process(block_.data(), n, preds_, n ? meta : BlockMeta{});
  if (n) consumed_ = first + n;
  // The sink runs without stats_mu_: a sink may take other locks (Python's GIL), and stats() is
  // called under them, so holding stats_mu_ here would order the two locks both ways.
  const std::size_t np = std::min(preds_.size(), sink_ns_.size());
  for (std::size_t i = 0; i < preds_.size(); ++i) {
    const std::int64_t t0 = mono_ns();
    if (sink_) sink_(preds_[i]);
    if (i < np) sink_ns_[i] = mono_ns() - t0;
  }
  std::lock_guard<std::mutex> lock(stats_mu_);
  for (std::size_t i = 0; i < np; ++i) {
    stats_.output.record(sink_ns_[i]);
    stats_.stages.record(preds_[i].times);
  }
  stats_.predictions += preds_.size();
  stats_.samples += n;
}

void FixedPeriodLoop::run(std::uint64_t cycles) {
  running_ = true;
  // run() may be called on the caller's own thread: give its scheduling, affinity and memory
  // locking back.
  int old_policy = SCHED_OTHER;
  sched_param old_param{};
  ::pthread_getschedparam(::pthread_self(), &old_policy, &old_param);
  cpu_set_t old_set;
  CPU_ZERO(&old_set);
  const bool have_old_set = ::pthread_getaffinity_np(::pthread_self(), sizeof(old_set), &old_set) == 0;
  setup_realtime();
  if (cfg_.wake_on_data) {
    run_on_data(cycles);
  } else {
    run_on_grid(cycles);
  }
  if (stats_.realtime) ::pthread_setschedparam(::pthread_self(), old_policy, &old_param);
  if (stats_.cpu >= 0 && have_old_set) ::pthread_setaffinity_np(::pthread_self(), sizeof(old_set), &old_set);
  if (stats_.memory_locked) ::munlockall();
  running_ = false;
}

void FixedPeriodLoop::run_on_data(std::uint64_t cycles) {
  const std::int64_t period = cfg_.period.count();
  const std::int64_t margin = cfg_.watchdog_margin.count();
  // The first boundary is due one period from now. After that each boundary is due a period plus
  // the margin after the block that completed the previous one, so the deadlines follow the
  // source's clock (an amplifier's drifts against ours) and stay an upper bound.
  std::int64_t next_due = mono_ns() + period;
  for (std::uint64_t k = 0; (cycles == 0 || k < cycles) && !stop_.load(); ++k) {
    const std::uint64_t nb = next_boundary();
    const std::int64_t wake_at = next_due;
    const std::uint64_t need = consumed_ + (nb + 1 - rt_.samples_seen());
    const bool got = queue_.wait_for_index(need, wake_at, stop_);
    if (stop_.load()) break;
    const std::int64_t woke = mono_ns();
    const std::int64_t trigger = got ? std::min(queue_.last_push_ns(), woke) : wake_at;
    cycle_once();
    const std::int64_t done = mono_ns();
    const bool progress = next_boundary() > nb;
    std::lock_guard<std::mutex> lock(stats_mu_);
    ++stats_.cycles;
    stats_.wake_late.record(woke - trigger);
    stats_.cycle.record(done - woke);
    if (got) {
      ++stats_.data_wakeups;
      if (progress) next_due = trigger + period + margin;
    } else {
      ++stats_.late_data;           // the deadline came before the boundary's block
      next_due = wake_at + period;  // wait for it (and the next) at most another period
    }
    if (progress && done > next_due) {
      // Overrun: this cycle's own work ran past the next boundary's deadline.
      ++stats_.overruns;
      stats_.missed_cycles += static_cast<std::uint64_t>((done - next_due) / period + 1);
    }
  }
}

void FixedPeriodLoop::run_on_grid(std::uint64_t cycles) {
  const std::int64_t period = cfg_.period.count();
  std::int64_t deadline = mono_ns() + period;
  for (std::uint64_t k = 0; (cycles == 0 || k < cycles) && !stop_.load(); ++k) {
    sleep_until_ns(deadline);
    const std::int64_t woke = mono_ns();
    cycle_once();
    const std::int64_t done = mono_ns();
    std::lock_guard<std::mutex> lock(stats_mu_);
    ++stats_.cycles;
    stats_.wake_late.record(woke - deadline);
    stats_.cycle.record(done - woke);
    deadline += period;
    if (done > deadline) {
      // Overrun: the next deadline has passed. Skip the deadlines already missed, keep the phase.
      ++stats_.overruns;
      const std::int64_t missed = (done - deadline) / period + 1;
      stats_.missed_cycles += static_cast<std::uint64_t>(missed);
      deadline += missed * period;
    }
  }
}

void FixedPeriodLoop::start() {
  if (thread_.joinable()) throw std::logic_error("FixedPeriodLoop: already started");
  stop_ = false;
  thread_ = std::thread([this] { run(0); });
}

void FixedPeriodLoop::stop() {
  stop_ = true;
  queue_.wake();
  if (thread_.joinable()) thread_.join();
}

LoopStats FixedPeriodLoop::stats() const {
  std::lock_guard<std::mutex> lock(stats_mu_);
  return stats_;
}

}  // namespace gaitcast
