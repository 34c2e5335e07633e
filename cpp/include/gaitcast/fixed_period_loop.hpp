// The online loop, ros2_control style: every period (50 ms) on absolute deadlines of the monotonic
// clock it reads the samples queued since the last cycle, updates the runtime, and writes each
// prediction to a sink. A cycle that ends after its next deadline is an overrun; the deadlines it
// skipped are counted as missed cycles (never made up by running late cycles back to back).
// With wake_on_data a cycle starts as soon as the sample that completes the next stride boundary
// is queued, and the deadline (a period plus watchdog_margin after the previous boundary's block)
// is only a watchdog: it fires a cycle without that sample when the data is late (late_data).
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "gaitcast/latency_histogram.hpp"
#include "gaitcast/prediction.hpp"
#include "gaitcast/runtime.hpp"

namespace gaitcast {

// Thread-safe queue of raw samples (row-major rows of C floats), fixed capacity, no allocation after
// construction. Every sample offered gets an arrival index; when the queue is full the rest of a
// block is dropped (counted), so the indices the consumer sees jump and the runtime flags a gap.
class SampleQueue {
 public:
  SampleQueue(int channels, std::size_t capacity_samples);
  int channels() const { return C_; }
  std::size_t capacity() const { return cap_; }
  // Returns how many of the n samples were accepted.
  std::size_t push(const float* rows, std::size_t n);
  // Moves up to max_samples (oldest first) into dst; first_index gets the first one's arrival index.
  std::size_t pop(float* dst, std::size_t max_samples, std::uint64_t& first_index);
  std::uint64_t dropped() const;
  std::size_t size() const;
  // Arrival index the next offered sample gets (= samples offered so far).
  std::uint64_t offered() const;
  // Blocks until offered() >= index, `cancel` (after wake()) or the CLOCK_MONOTONIC time
  // deadline_ns; true when the index was reached.
  // CLOCK_MONOTONIC time (ns) of the last push.
  std::int64_t last_push_ns() const;
  bool wait_for_index(std::uint64_t index, std::int64_t deadline_ns, const std::atomic<bool>& cancel);
  // Wakes a waiter so that it sees `cancel` (stop).
  void wake();

 private:
  int C_;
  std::size_t cap_;
  std::vector<float> buf_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::int64_t last_push_ns_ = 0;
  std::size_t head_ = 0, count_ = 0;  // head_: oldest sample's slot
  std::uint64_t head_index_ = 0;       // arrival index of the oldest queued sample
  std::uint64_t next_index_ = 0;       // arrival index the next offered sample gets
  std::uint64_t dropped_ = 0;
};

struct LoopConfig {
  std::chrono::nanoseconds period = std::chrono::milliseconds(50);
  int realtime_priority = 80;  // SCHED_FIFO priority when permitted; 0 = do not ask
  bool lock_memory = true;     // mlockall(MCL_CURRENT | MCL_FUTURE) when permitted
  bool wake_on_data = false;   // start each cycle when its stride boundary's sample is queued
  // wake_on_data: a boundary is due this long after a period past the block that completed the
  // previous one; its cycle runs without it then (late_data).
  std::chrono::nanoseconds watchdog_margin = std::chrono::milliseconds(5);
  int cpu = -1;                // pin the loop's thread to this CPU (-1: leave the affinity alone)
};

struct LoopStats {
  bool realtime = false;        // SCHED_FIFO granted (read back from the thread)
  int policy_priority = 0;      // the thread's SCHED_FIFO priority as read back (0: not FIFO)
  std::string realtime_note;    // why not, when not
  int cpu = -1;                 // the CPU the thread is pinned to (-1: not pinned)
  std::string cpu_note;         // why not, when asked and refused
  std::uint64_t data_wakeups = 0;  // wake_on_data: cycles started by the boundary's sample
  std::uint64_t late_data = 0;     // wake_on_data: deadlines reached before that sample
  bool memory_locked = false;
  std::string memory_note;
  std::uint64_t cycles = 0, overruns = 0, missed_cycles = 0, predictions = 0, samples = 0;
  StageHistograms stages;       // the runtime's stages (filter ... safety, total, cpu) per prediction
  LatencyHistogram output;      // sink call per prediction
  LatencyHistogram cycle;       // read + update + write of one cycle
  LatencyHistogram wake_late;   // wake-up time after the deadline (scheduling jitter)
};

class FixedPeriodLoop {
 public:
  using Sink = std::function<void(const Prediction&)>;

  // The runtime and queue must outlive the loop. The sink runs on the loop's thread.
  FixedPeriodLoop(Runtime& runtime, SampleQueue& queue, Sink sink, const LoopConfig& cfg = {});
  ~FixedPeriodLoop();
  FixedPeriodLoop(const FixedPeriodLoop&) = delete;
  FixedPeriodLoop& operator=(const FixedPeriodLoop&) = delete;

  // Runs `cycles` cycles (0 = until stop()) on the calling thread; its scheduling policy and memory
  // locking are restored afterwards.
  void run(std::uint64_t cycles = 0);
  // Runs on a thread of its own until stop().
  void start();
  void stop();
  bool running() const { return running_.load(); }
  // Copy of the statistics; safe while running.
  LoopStats stats() const;

 private:
  void setup_realtime();
  void cycle_once();
  void run_on_data(std::uint64_t cycles);
  void run_on_grid(std::uint64_t cycles);
  std::uint64_t next_boundary() const;  // runtime sample count of the next stride boundary

  Runtime& rt_;
  SampleQueue& queue_;
  Sink sink_;
  LoopConfig cfg_;
  std::vector<float> block_;
  std::vector<Prediction> preds_;
  std::vector<std::int64_t> sink_ns_;  // per-prediction sink time, recorded after the sink returns
  std::uint64_t consumed_ = 0;  // queue arrival index after the last sample popped
  std::atomic<bool> stop_{false}, running_{false};
  std::thread thread_;
  mutable std::mutex stats_mu_;
  LoopStats stats_;
};

}  // namespace gaitcast
