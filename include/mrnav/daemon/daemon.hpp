#pragma once
// mrnavd's core: setup in order (the caller's pathway, GPU up, source open, robot synced), then four
// threads and the main loop.
//
//   capture thread   source.capture() into a frame-pool slot -> IndexQueue (oldest dropped)
//   GPU thread       FrameStep::process() (the GPU stage) into a GpuOutput slot -> IndexQueue (oldest dropped)
//   matcher thread   FrameStep::decide() (the CPU stage: matcher, controller) -> Latest<MotorCommand>
//   motor thread     MotorLoop on the serial port; odometry back through Latest<RobotState>
//   main thread      signals (SIGTERM/SIGINT stop, SIGUSR1 dumps the profile, SIGUSR2 confirms the
//                    motors after an unclean exit), the systemd watchdog
//                    (WATCHDOG=1 only while every thread made progress within watchdog.stall_ms),
//                    the periodic summary line
//
// Shutdown: the motor thread stops the robot first (zero velocity, STOP, CLOSE), then the pipeline
// threads are asked to finish and joined. Any exception in a thread, a lost robot link, a stalled thread
// or a persistently failing GPU stops the robot at once and ends the daemon with status 1.
//
// Motors: enabled only when robot.enable_motors says so, and not after an unclean exit: a run that enables
// them writes robot.state_dir/motors-armed and removes it when it ends cleanly (exit 0, STOP and CLOSE
// sent). Found at start, the marker keeps the motors disabled until the operator confirms (SIGUSR2 to the
// running mrnavd, or `mrnavd --confirm-motors` and a restart).
//
// Contract: construct and run() on the main thread, with SIGTERM, SIGINT, SIGUSR1, SIGUSR2 and SIGHUP blocked in
// every thread (block_signals() before anything starts a thread). request_stop() from any thread.
#include <atomic>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "mrnav/pipeline/config.hpp"
#include "mrnav/pipeline/handoff.hpp"
#include "mrnav/pipeline/motor.hpp"
#include "mrnav/pipeline/cpu_stage.hpp"
#include "mrnav/pipeline/frame_step.hpp"
#include "mrnav/pipeline/stage_profile.hpp"

namespace mrnav::gpu {
class Context;
}

namespace mrnav::daemon {

// Blocks the daemon's signals in the calling thread (and so in every thread it starts later).
void block_signals();

// What must be recent for WATCHDOG=1: every thread's heartbeat (its loop runs), and the work itself: a
// frame from the source, a command from the pipeline, a whole packet to the robot.
struct FlowTimes {
  int64_t capture = 0, gpu = 0, matcher = 0, motor = 0;  // heartbeats
  int64_t frame = 0, command = 0, sent = 0;
};
struct FlowLimits {
  int64_t stall_ns = 0;  // heartbeats, and frames and commands (at least a few frame periods)
  int64_t frame_ns = 0;
  int64_t sent_ns = 0;   // the motor thread sends at least every pulse period
};
// "" while everything flows, else what does not ("no frame from the source for 1200 ms").
std::string flow_problem(int64_t now, const FlowTimes& t, const FlowLimits& limits);

class Daemon {
 public:
  // Setup: throws InputError (bad config, device or path; exit 2) or Error (the GPU, the source or the
  // robot failed; exit 1). Returns with the robot synced and READY sent to systemd. `pathway`: the
  // stages the frame step plugs in (mrnavd: pathways::pathway_for_goal with a goal); without a matcher the
  // robot stands still.
  Daemon(pipeline::DaemonConfig config, const Clock& clock, pipeline::Pathway pathway = {});
  ~Daemon();
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  // Runs until a signal or a fatal fault; returns the exit status (0 on a signal or a finished source,
  // 1 on a fault), having logged why it stopped.
  int run();
  // Ends run() with this reason (any thread).
  void request_stop(const std::string& why, int exit_status);

  const pipeline::StageProfile& profile() const { return profile_; }

 private:
  void capture_loop();
  void gpu_loop();
  void matcher_loop();
  void guarded(const char* name, void (Daemon::*body)());
  void fatal(const std::string& why);
  bool threads_healthy(int64_t now, std::string& stalled) const;
  void record_gpu_stages(const pipeline::GpuOutput& out, double cpu_ms);
  const std::string& gpu_stage_name(const char* mark);

  pipeline::DaemonConfig config_;
  const Clock& clock_;
  pipeline::StageProfile profile_;
  std::unique_ptr<gpu::Context> gpu_ctx_;
  std::unique_ptr<pipeline::FrameStep> step_;
  std::unique_ptr<pipeline::FrameSource> source_;
  std::unique_ptr<robot::ArcosClient> robot_;

  pipeline::IndexQueue frame_queue_;
  std::vector<pipeline::Frame> frames_;
  pipeline::IndexQueue output_queue_;
  std::vector<pipeline::GpuOutput> outputs_;
  pipeline::Latest<pipeline::MotorCommand> commands_;
  pipeline::Latest<robot::RobotState> odometry_;
  pipeline::Latest<robot::RobotState> gpu_odometry_;  // the same, read by the GPU thread
  pipeline::Latest<robot::RobotState> main_state_;    // the same, read by the main thread (summary line)
  pipeline::Latest<robot::ArcosClient::Counters> robot_counters_;  // the driver's counters, read by the main thread
  pipeline::LogQueue motor_log_;                      // the motor thread's log lines, drained by the main thread
  pipeline::Waker gpu_waker_, matcher_waker_, motor_waker_;
  std::unique_ptr<pipeline::MotorLoop> motor_loop_;
  std::unique_ptr<pipeline::MotorThread> motor_thread_;

  // The motors marker (robot.state_dir): armed_ when this run enabled the motors and wrote it (a clean
  // exit removes it); held_ when an earlier run left it, so the motors stay disabled until SIGUSR2.
  std::filesystem::path motors_marker_;
  bool motors_armed_ = false, motors_held_ = false;
  bool arm_motors();

  std::atomic<bool> stop_{false};
  std::mutex stop_mutex_;
  std::string stop_reason_;
  int exit_status_ = 0;
  std::atomic<int64_t> heartbeat_capture_{0}, heartbeat_gpu_{0}, heartbeat_matcher_{0};
  std::atomic<int64_t> last_frame_{0}, last_command_{0};  // a frame captured, a command made
  std::vector<std::thread> threads_;
  // Names of GPU sub-stages as "gpu.<mark>" (and of the host's parts), made once per name (string literals).
  std::vector<std::pair<const char*, std::string>> gpu_stage_names_;
};

}  // namespace mrnav::daemon
