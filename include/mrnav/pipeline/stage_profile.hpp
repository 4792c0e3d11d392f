#pragma once
// Per-stage timings of the running daemon (StageProfile), for the periodic summary line, the SIGUSR1
// dump and the profiler. Not the profiler itself: `mrnav profile` is harness::Profiler
// (harness/profile.hpp), which measures frames one by one and writes a harness::ProfileReport.
//
// Contract: record*() is called by the stage threads (each stage by one thread, several stages by
// different threads), snapshot() by any thread. Each stage keeps its last kWindow samples in a fixed
// ring: nothing is allocated per frame once a stage has been seen; a short mutex guards the table.
// record_latency() is the motor thread's and takes no lock: its ring is atomics (one writer).
#include <array>
#include <atomic>
#include <cstdint>
#include <mutex>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "mrnav/core/time.hpp"

namespace mrnav::pipeline {

// CPU time of named parts of one frame's work, in order: the host side of the GPU stage ("upload",
// "record", "collect"), the CPU stages ("grid", "lines", "matcher", "controller") and the parts a stage
// times inside itself. Fixed capacity: nothing is allocated; names are string literals (kept by pointer).
// While disabled, begin() reads no clock and nothing is kept (profiling off).
//
// Contract: used by one thread at a time (the stage's); read after the stage returns.
struct CpuTime {
  const char* name;
  double cpu_ms;
};

class StageTimes {
 public:
  static constexpr size_t kMax = 24;
  void clear() { n_ = 0; }
  void set_enabled(bool on) { enabled_ = on; }
  bool enabled() const { return enabled_; }
  void add(const char* name, double ms) {
    if (enabled_ && n_ < kMax) v_[n_++] = {name, ms};
  }
  // A part begins: the clock now (0 while disabled).
  int64_t begin() const { return enabled_ ? monotonic_ns() : 0; }
  // The part `name` that began at t0 ends now; returns its time (0 while disabled).
  double end(const char* name, int64_t t0) {
    if (!enabled_) return 0.0;
    const double ms = ns_to_ms(monotonic_ns() - t0);
    add(name, ms);
    return ms;
  }
  std::span<const CpuTime> items() const { return {v_.data(), n_}; }
  double total() const {
    double t = 0;
    for (size_t i = 0; i < n_; ++i) t += v_[i].cpu_ms;
    return t;
  }

 private:
  std::array<CpuTime, kMax> v_{};
  size_t n_ = 0;
  bool enabled_ = true;
};

struct Percentiles {
  double p50 = 0, p90 = 0, p99 = 0, max = 0;
};
// Of the samples (all zero for none).
Percentiles percentiles(std::vector<double> samples);

struct StageSummary {
  std::string name;  // "capture", "gpu", "gpu.convert", "gpu.pyramid", "matcher", "controller", "motor", ...
  uint64_t count = 0;  // samples ever recorded
  Percentiles cpu_ms;  // over the window; zero for GPU-only stages (has_cpu false)
  Percentiles gpu_ms;  // GPU timestamp time; zero for CPU stages
  bool has_cpu = false;
  bool has_gpu = false;
};

struct StageProfileSnapshot {
  std::vector<StageSummary> stages;  // in the order first seen
  Percentiles latency_ms;            // capture to motor command
  uint64_t latency_count = 0;
  double fps = 0;                    // frames through the GPU stage per second over the window
  uint64_t frames = 0;               // captured
  uint64_t processed = 0;            // through the matcher
  uint64_t dropped_source = 0;       // lost by the source (sequence gaps)
  uint64_t dropped_queue = 0;        // dropped by the hand-offs (a stage was slower than its input)
  uint64_t errors = 0;               // frames that failed a stage
};

class StageProfile {
 public:
  static constexpr size_t kWindow = 512;
  static constexpr size_t kMaxStages = 48;
  StageProfile() { stages_.reserve(kMaxStages); }

  // `name` is copied once, the first time it is seen. A negative time is "not measured": a GPU-only
  // stage (a timestamp mark) passes cpu_ms = -1.
  void record(std::string_view stage, double cpu_ms, double gpu_ms = -1.0);
  void record_latency(double ms);
  void frame_processed_by_gpu(int64_t t_ns);

  std::atomic<uint64_t> frames{0};
  std::atomic<uint64_t> processed{0};
  std::atomic<uint64_t> dropped_source{0};
  std::atomic<uint64_t> dropped_queue{0};
  std::atomic<uint64_t> errors{0};

  StageProfileSnapshot snapshot() const;

 private:
  struct Ring {
    std::array<float, kWindow> v{};
    uint64_t n = 0;
    void push(double x) { v[n++ % kWindow] = static_cast<float>(x); }
    Percentiles percentiles() const;
  };
  struct Stage {
    std::string name;
    Ring cpu, gpu;
    uint64_t count = 0;
    bool has_cpu = false, has_gpu = false;
  };
  // One writer (the motor thread), any readers: each sample is an atomic, the count is published after it.
  struct AtomicRing {
    std::array<std::atomic<float>, kWindow> v{};
    std::atomic<uint64_t> n{0};
    void push(double x) {
      const uint64_t i = n.load(std::memory_order_relaxed);
      v[i % kWindow].store(static_cast<float>(x), std::memory_order_relaxed);
      n.store(i + 1, std::memory_order_release);
    }
    Percentiles percentiles() const;
  };
  mutable std::mutex mutex_;
  std::vector<Stage> stages_;  // reserved to kMaxStages
  AtomicRing latency_;
  std::array<int64_t, kWindow> gpu_times_{};
  uint64_t gpu_count_ = 0;
};

// Every stage's p50/p99 on one line, sub-stages ("gpu.<mark>") in brackets after their stage:
// "9.8 fps, latency p50 101.2 p99 120.3 ms; stage p50/p99 ms: capture 0.01/0.02, gpu 95.0/110.1 (GPU
// 93.1/108.0: convert 0.20/0.31, pyramid 1.10/1.32, ...; host: upload 0.02/0.03, ...), grid 0.50/0.61,
// matcher ..., controller ...; frames 120 processed 118 dropped 0+2 errors 0". Used by the summary line.
std::string summary_line(const StageProfileSnapshot& s);
// One line per stage with p50/p90/p99/max, for the SIGUSR1 dump.
std::vector<std::string> dump_lines(const StageProfileSnapshot& s);

}  // namespace mrnav::pipeline
