// The steal sampler of gaitcast-rt: a thread (off the loop's CPU, SCHED_FIFO 1 where allowed, else
// SCHED_OTHER: below every session thread) that preads /proc/stat every 20 ms and keeps
// (time, steal of all CPUs, steal of the loop's CPU); SESSION/steal.txt gets the same lines as
// gaitcast run's sampler process (python/gaitcast/online/steal_child.py). In a C++ program a
// thread is enough: there is no interpreter lock for it to hold against the loop.
#pragma once

#include <atomic>
#include <string>
#include <thread>
#include <vector>

#include "steal.hpp"

namespace gaitcast::rt {

class StealSampler {
 public:
  StealSampler(std::string path, int loop_cpu, std::vector<int> cpus, double period_s = 0.02,
               std::string stat_path = "/proc/stat");
  ~StealSampler();
  void start();
  void stop();  // joins; writes out_file
  // The recording; loop_known when the loop ran pinned on the sampled CPU.
  StealRecording recording(bool loop_known) const;
  const std::string& error() const { return error_; }

 private:
  void run();
  std::string out_, stat_;
  int loop_cpu_;
  std::vector<int> cpus_;
  double period_s_;
  std::atomic<bool> stop_{false};
  std::thread th_;
  std::vector<StealSample> samples_;
  std::string policy_, error_;
  std::int64_t cpu_ns_ = 0, start_cpu_ns_ = 0;
};

}  // namespace gaitcast::rt
