#include "gaitcast/fixed_period_loop.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <time.h>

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
  return take;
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
    if (rc == 0) {
      stats_.realtime = true;
    } else {
      stats_.realtime_note = std::string("SCHED_FIFO priority ") + std::to_string(cfg_.realtime_priority) +
                             " refused: " + std::strerror(rc) +
                             " (needs CAP_SYS_NICE or an rtprio limit: /etc/security/limits.conf)";
    }
  } else {
    stats_.realtime_note = "not requested";
  }
}

void FixedPeriodLoop::cycle_once() {
  std::uint64_t first = 0;
  const std::size_t n = queue_.pop(block_.data(), queue_.capacity(), first);
  BlockMeta meta;
  meta.first_counter = &first;
  rt_.process(block_.data(), n, preds_, n ? meta : BlockMeta{});
  std::lock_guard<std::mutex> lock(stats_mu_);
  for (const Prediction& p : preds_) {
    const std::int64_t t0 = mono_ns();
    if (sink_) sink_(p);
    stats_.output.record(mono_ns() - t0);
    stats_.stages.record(p.times);
  }
  stats_.predictions += preds_.size();
  stats_.samples += n;
}

void FixedPeriodLoop::run(std::uint64_t cycles) {
  running_ = true;
  // run() may be called on the caller's own thread: give its scheduling and memory locking back.
  int old_policy = SCHED_OTHER;
  sched_param old_param{};
  ::pthread_getschedparam(::pthread_self(), &old_policy, &old_param);
  setup_realtime();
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
  if (stats_.realtime) ::pthread_setschedparam(::pthread_self(), old_policy, &old_param);
  if (stats_.memory_locked) ::munlockall();
  running_ = false;
}

void FixedPeriodLoop::start() {
  if (thread_.joinable()) throw std::logic_error("FixedPeriodLoop: already started");
  stop_ = false;
  thread_ = std::thread([this] { run(0); });
}

void FixedPeriodLoop::stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

LoopStats FixedPeriodLoop::stats() const {
  std::lock_guard<std::mutex> lock(stats_mu_);
  return stats_;
}

}  // namespace gaitcast
