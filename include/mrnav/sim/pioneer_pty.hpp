#pragma once
// The simulated Pioneer on a pseudo-terminal: a client opens device() (e.g. /dev/pts/7, or the optional
// symlink) as it would the robot's serial port and speaks ARCOS; the ArcosServer behind it runs on
// simulated time.
//
// Two ways to run it:
//  - lockstep (a deterministic closed loop): the runner writes the client's bytes, calls receive(n, ...)
//    with the number of bytes the client wrote (pty bytes cross the kernel asynchronously, so this is
//    what makes delivery deterministic), then step(t) with the simulated time;
//  - free-running (start(clock)): a thread pumps the pty and steps on the clock until stop(), for
//    `mrnav sim pioneer` and testing mrnavd by hand.
//
// Contract: the lockstep calls (receive, pump, step) come from one thread and not while free-running.
// status() and capture() may be called from any thread at any time (a mutex guards the server). The
// pty is created in the constructor and closed (and the symlink removed) in the destructor, which also
// stops the thread.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <mutex>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include "mrnav/core/time.hpp"
#include "mrnav/sim/arcos_server.hpp"

namespace mrnav::sim {

// The master side of a pty whose slave is in raw mode. Keeps a slave descriptor open itself so that the
// master stays readable while no client has the device open (and between client sessions).
class PtyLink {
 public:
  // link: optional symlink to create to the slave (an existing symlink there is replaced; anything else
  // there is an InputError). Throws Error when no pty can be had.
  explicit PtyLink(const std::filesystem::path& link = {});
  ~PtyLink();
  PtyLink(const PtyLink&) = delete;
  PtyLink& operator=(const PtyLink&) = delete;

  const std::string& slave_path() const { return slave_path_; }
  const std::filesystem::path& link() const { return link_; }
  int fd() const { return master_; }
  // Appends what has arrived (non-blocking); returns the byte count.
  size_t read_some(std::vector<uint8_t>& into);
  // Waits up to timeout_ms (0: no wait) for bytes to read.
  bool wait_readable(int timeout_ms) const;
  // Writes without blocking; what the kernel does not take is lost, as on a serial line nobody reads.
  // Returns the bytes written.
  size_t write(std::span<const uint8_t> bytes);

 private:
  int master_ = -1;
  int slave_ = -1;
  std::string slave_path_;
  std::filesystem::path link_;
};

class PioneerPty {
 public:
  struct Status {
    int64_t now_ns = 0;
    bool open = false, motors = false, halted = false, stalled = false;
    Pose2 true_pose;  // world
    Pose2 odometry;   // the robot's own odometry frame (what the SIPs report)
    double v = 0.0, w = 0.0;
    ArcosServer::Counters counters;
    uint64_t bytes_not_sent = 0;  // output the pty refused (no client reading)
  };

  explicit PioneerPty(const Scenario& scenario, const std::filesystem::path& link = {});
  ~PioneerPty();

  const std::string& device() const { return pty_.slave_path(); }
  const std::filesystem::path& link() const { return pty_.link(); }

  // Lockstep: reads until `expected_bytes` bytes have arrived or wall_timeout passed (each byte goes to
  // the server at once, at its current time); returns the bytes read.
  size_t receive(size_t expected_bytes, std::chrono::milliseconds wall_timeout);
  // Whatever has arrived, without waiting.
  size_t pump();
  // Advances simulated time and sends the server's output to the pty.
  void step(int64_t now_ns);

  // Free-running on `clock` (which must outlive the run): simulated time = now() at this call + the
  // clock's advance since this call.
  void start(const Clock& clock);
  void stop();
  bool running() const { return thread_.joinable(); }

  Status status() const;
  std::vector<uint8_t> capture() const;

 private:
  void run(const Clock& clock, int64_t base, int64_t t0);
  void flush_locked();

  mutable std::mutex mutex_;
  ArcosServer server_;
  PtyLink pty_;
  std::vector<uint8_t> in_, out_;
  uint64_t bytes_not_sent_ = 0;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace mrnav::sim
