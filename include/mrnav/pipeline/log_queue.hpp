#pragma once
// A lock-free queue of log lines from the motor thread to an ordinary thread, so that the SCHED_FIFO
// thread never waits on spdlog's sink mutex or on a stderr pipe that nobody reads (journald stalled, a
// terminal on hold).
//
// push() formats into a fixed slot (no allocation, no lock) and drops the line, counting it, when the
// queue is full; drain() passes the queued lines to spdlog and says how many were dropped.
//
// Contract: one producer thread (push), one consumer thread (drain). `log()` is the producer's helper:
// with no queue it logs directly (single-threaded users: the closed-loop simulation, tests).
#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

namespace mrnav::pipeline {

class LogQueue {
 public:
  static constexpr size_t kSlots = 64;  // a motor thread logs one line per change of state
  static constexpr size_t kText = 200;

  template <typename... Args>
  void push(spdlog::level::level_enum level, fmt::format_string<Args...> format, Args&&... args) {
    const uint64_t w = write_.load(std::memory_order_relaxed);
    if (w - read_.load(std::memory_order_acquire) >= kSlots) {
      dropped_.fetch_add(1, std::memory_order_relaxed);
      return;
    }
    Line& line = lines_[w % kSlots];
    const auto r = fmt::format_to_n(line.text.data(), kText, format, std::forward<Args>(args)...);
    line.size = std::min<size_t>(r.size, kText);
    line.level = level;
    write_.store(w + 1, std::memory_order_release);
  }

  // Logs every queued line (and, once, how many were dropped); returns how many were logged.
  size_t drain() {
    size_t n = 0;
    uint64_t r = read_.load(std::memory_order_relaxed);
    const uint64_t w = write_.load(std::memory_order_acquire);
    for (; r != w; ++r, ++n) {
      const Line& line = lines_[r % kSlots];
      spdlog::log(line.level, "{}", std::string_view(line.text.data(), line.size));
      read_.store(r + 1, std::memory_order_release);
    }
    const uint64_t dropped = dropped_.exchange(0, std::memory_order_relaxed);
    if (dropped > 0) spdlog::warn("motor: {} log lines dropped (the log queue was full)", dropped);
    return n;
  }

  uint64_t queued() const { return write_.load(std::memory_order_acquire) - read_.load(std::memory_order_acquire); }

 private:
  struct Line {
    std::array<char, kText> text{};
    size_t size = 0;
    spdlog::level::level_enum level = spdlog::level::info;
  };
  std::array<Line, kSlots> lines_{};
  alignas(64) std::atomic<uint64_t> write_{0};
  alignas(64) std::atomic<uint64_t> read_{0};
  std::atomic<uint64_t> dropped_{0};
};

// Through the queue when there is one, else straight to spdlog.
template <typename... Args>
void log(LogQueue* queue, spdlog::level::level_enum level, fmt::format_string<Args...> format, Args&&... args) {
  if (queue) queue->push(level, format, std::forward<Args>(args)...);
  else spdlog::log(level, format, std::forward<Args>(args)...);
}

}  // namespace mrnav::pipeline
