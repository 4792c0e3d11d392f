#pragma once
// The motor side: the only code that talks to the robot once it is connected.
//
// MotorLoop::step(now) is one pass: read and decode what the robot sent, publish the newest odometry,
// take the newest command from the mailbox, decide (drive, or stop and why), clamp to the limits, send
// what is due (a changed setpoint, a periodic refresh, or a PULSE so that the robot's 2 s watchdog never
// fires), and return the time by which it must run again. It never blocks and never throws. The motor
// thread calls it in a loop, sleeping in poll() on the serial port and the command waker until that
// time; a deterministic simulation runner calls it directly on simulated time.
//
// The robot is stopped (VEL 0 + RVEL 0, or VEL2 0 0) when: no command has arrived yet; the newest
// command is older than command_timeout (the pipeline stalled or was stopped), its frame older than
// frame_age, or either stamp lies in the future; the pipeline reported a
// fault; a wheel stalled (stop_on_stall); a bumper is pressed (only when has_bumpers: some robots report
// every bumper bit set); a write to the robot timed out or went out in part (until a whole stop has
// gone out, retried every write_retry_ns); the daemon shuts down (then also STOP and CLOSE).
//
// A stop is checked against the wheels: while the SIPs report a wheel turning after a zero setpoint went
// out, the zero is sent again with every new SIP (a stop lost on the wire costs one SIP period, not a
// refresh period); wheels still turning stop_slack_ns after the time the robot needs to stop from the
// speed it had (at stop_decel_mps2) are a fault: E_STOP, and the link is declared lost (the daemon stops
// the robot, sends STOP and CLOSE and exits 1). No whole packet accepted by the robot for sip_timeout_ns
// (writes keep timing out) is a lost link too.
//
// Logging: through a LogQueue when one is attached (the motor thread's; drained by the main thread), so
// that a blocked stderr never holds the motor thread; else directly.
//
// Contract: one MotorLoop per Pioneer, both used by one thread. report_fault()/clear_fault() may be
// called from any thread. The command mailbox's writer is the matcher thread; the odometry mailbox's
// reader is the matcher thread.
#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <thread>

#include "mrnav/core/time.hpp"
#include "mrnav/pipeline/handoff.hpp"
#include "mrnav/pipeline/log_queue.hpp"
#include "mrnav/pipeline/cpu_stage.hpp"
#include "mrnav/robot/arcos_client.hpp"

namespace mrnav::pipeline {

class StageProfile;

struct MotorOptions {
  int64_t command_timeout_ns = 200'000'000;  // stop when the newest command is older
  // ... or made from a frame captured longer ago than this (the pipeline fell behind), or stamped in the
  // future (a clock that jumped, a producer's bug: such a command would never go stale).
  int64_t frame_age_ns = 1'000'000'000;
  int64_t pulse_ns = 400'000'000;            // send something at least this often (<= 500 ms)
  int64_t refresh_ns = 1'000'000'000;        // re-send the current setpoint this often
  int64_t min_interval_ns = 20'000'000;      // between setpoint changes (a stop is never delayed)
  int64_t sip_timeout_ns = 2'000'000'000;    // no packet from or to the robot for this long: the link is lost
  int64_t write_retry_ns = 10'000'000;       // after a failed write, the stop is tried again this soon
  // How fast the robot is expected to stop (the configured deceleration, or a low guess at the robot's
  // own default), and the slack on top for SIP delay and rounding before a stop that is not followed is
  // a fault.
  double stop_decel_mps2 = 0.3;
  double stop_turn_decel_radps2 = 1.0;  // the same for turning (a stop from a turn brakes at this rate)
  int64_t stop_slack_ns = 1'000'000'000;
  double max_v_mps = 0.5;
  double max_w_radps = 1.0;
  bool stop_on_stall = true;
  bool has_bumpers = false;
  // Sonar guard (0: off; needs the robot's sonar on). Translation towards an echo nearer than
  // sonar_stop_m to the body's front or rear edge (in its corridor, sonar_margin_m wider either side,
  // bent with the arc that w / v drives) is held; before that the speed is capped so that the robot, after a sonar cycle's delay
  // (kSonarDelayS), can still stop there at sonar_decel_mps2. Rotation stays allowed. Every transducer
  // that faces the way of travel must have echoed within sonar_max_age_ns, else that way is held too.
  double sonar_stop_m = 0.0;
  double sonar_margin_m = 0.05;
  double sonar_decel_mps2 = 0.5;
  int64_t sonar_max_age_ns = 1'000'000'000;
};

// What the sonar guard does to the commanded translation.
enum class SonarHold : uint8_t { None, Slowed, Blocked, NoEcho };
// Blocked or NoEcho: no translation that way.
constexpr bool holds(SonarHold h) { return h == SonarHold::Blocked || h == SonarHold::NoEcho; }

enum class StopReason : uint8_t { None, NoCommand, Stale, PipelineFault, Stall, Bumper, WriteFault, Shutdown };
const char* to_string(StopReason r);

class MotorLoop {
 public:
  MotorLoop(robot::ArcosClient& robot, Latest<MotorCommand>& commands, Latest<robot::RobotState>& odometry,
            const MotorOptions& options, StageProfile* profile = nullptr);

  struct Step {
    bool link_ok = true;
    int64_t next_ns = 0;  // run step() again by then (earlier when input arrives)
  };
  Step step(int64_t now_ns);
  // A second odometry mailbox (its own reader: the GPU thread, for the optic-flow pathway's scale),
  // written with the first. Setup only.
  void also_publish_odometry(Latest<robot::RobotState>* second) { odometry2_ = second; }
  // The robot's state and the driver's counters after each SIP, for one more thread (the daemon's main
  // thread, for its summary line): the driver itself is the motor thread's alone. Setup only.
  void publish_for_main(Latest<robot::RobotState>* state, Latest<robot::ArcosClient::Counters>* counters) {
    state3_ = state;
    counters_ = counters;
  }
  // Log lines go through this queue (the motor thread's owner drains it). Setup only.
  void set_log_queue(LogQueue* queue) { log_ = queue; }
  LogQueue* log_queue() const { return log_; }
  // Stops the robot, then STOP and CLOSE. Returns false if the link failed on the way.
  bool shutdown(int64_t now_ns);

  // Faults are bits, one per reporter, so that one clearing its own does not clear another's. The robot
  // stays stopped while any bit is set.
  static constexpr uint32_t kFaultPipeline = 1;  // a stage failed a frame (the GPU stage, say)
  static constexpr uint32_t kFaultStalled = 2;   // a thread made no progress
  static constexpr uint32_t kFaultFatal = 4;     // the daemon is going down
  void report_fault(uint32_t bits = kFaultPipeline) { faults_.fetch_or(bits, std::memory_order_acq_rel); }
  void clear_fault(uint32_t bits = kFaultPipeline) { faults_.fetch_and(~bits, std::memory_order_acq_rel); }
  // ENABLE 1 at the next step (the operator confirmed the motors after an unclean exit). Any thread.
  void request_enable_motors() { enable_request_.store(true, std::memory_order_release); }
  StopReason stop_reason() const { return reason_; }
  // Why the link is considered lost (the driver's reason, or silence).
  const std::string& link_failure() const { return link_failure_; }
  double commanded_v() const { return target_v_; }
  double commanded_w() const { return target_w_; }
  uint64_t stops() const { return stops_; }
  // Zero setpoints sent again because a SIP still reported a wheel turning.
  uint64_t stop_resends() const { return stop_resends_; }
  // Of those, the ones sent while the wheels were faster than braking at stop_decel_mps2 allows (each
  // a warning; the others are logged at debug: wheels slowing down after a stop are no fault).
  uint64_t stop_warnings() const { return stop_warnings_; }
  // The sonar guard's state at the last step with a translation command, and how often it began to
  // hold (Blocked or NoEcho).
  SonarHold sonar_hold() const { return sonar_hold_; }
  uint64_t sonar_holds() const { return sonar_holds_; }
  // Delay from an obstacle's appearance to the speed cap that reacts to it: a ring's eight transducers
  // at about 40 ms each, and the SIP that carries the echo.
  static constexpr double kSonarDelayS = 0.4;
  // SIPs (100 ms each) after which a robot whose SIPs carried no sonar reading is named in the log:
  // every transducer of a ring fires in about 0.3 s, so each has had three chances.
  static constexpr uint64_t kSonarCheckSips = 10;

 private:
  robot::ArcosClient& robot_;
  Latest<MotorCommand>& commands_;
  Latest<robot::RobotState>& odometry_;
  Latest<robot::RobotState>* odometry2_ = nullptr;
  Latest<robot::RobotState>* state3_ = nullptr;
  Latest<robot::ArcosClient::Counters>* counters_ = nullptr;
  LogQueue* log_ = nullptr;
  MotorOptions options_;
  StageProfile* profile_;
  std::atomic<uint32_t> faults_{0};
  std::atomic<bool> enable_request_{false};
  MotorCommand command_;
  uint64_t command_generation_ = 0;
  uint64_t published_sips_ = 0;
  StopReason reason_ = StopReason::NoCommand;
  bool reason_logged_ = false;
  double target_v_ = 0.0, target_w_ = 0.0;
  std::string link_failure_;
  uint64_t stops_ = 0;
  SonarHold sonar_hold_ = SonarHold::None;
  uint64_t sonar_holds_ = 0;
  bool sonar_checked_ = false;
  bool owe_stop_ = false;          // a write failed: a whole stop must go out before anything else
  int64_t stop_sent_ns_ = -1;      // when the zero setpoint in force first went out (-1: none in force)
  double stop_speed_mps_ = 0.0;    // the fastest wheel then
  double stop_v_mps_ = 0.0, stop_w_radps_ = 0.0;  // and the robot's speeds
  uint64_t stop_checked_sips_ = 0;  // the SIP the stop was last checked against
  uint64_t stop_resends_ = 0;
  uint64_t stop_warnings_ = 0;     // re-sends while the wheels were faster than braking allows

  // Whether the wheels are within the braking curve of the zero setpoint in force.
  bool braking(const robot::RobotState& state, int64_t now_ns) const;

  // The translation v (m/s) the guard lets through while turning at w (rad/s).
  double sonar_guard(double v, double w, const robot::RobotState& state, int64_t now_ns);
};

// The motor thread: runs a MotorLoop on a real clock until asked to stop or the link is lost, then stops
// the robot and closes the connection. Tries SCHED_FIFO at `realtime_priority` (0: do not), logging
// and carrying on at normal priority where the system refuses.
//
// Contract: start() and stop()/join() from the daemon's main thread. heartbeat_ns() from any thread.
class MotorThread {
 public:
  MotorThread(MotorLoop& loop, robot::ArcosClient& robot, const Clock& clock, Waker& waker, int realtime_priority);
  ~MotorThread();
  void start(std::function<void(const std::string& why)> on_link_lost);
  // Asks the loop to finish: it stops the robot, sends STOP and CLOSE, and returns. Then join().
  void stop();
  void join();
  int64_t heartbeat_ns() const { return heartbeat_.load(std::memory_order_relaxed); }
  // When the last packet went out whole to the robot (the driver's, published after each step).
  int64_t sent_ns() const { return sent_.load(std::memory_order_relaxed); }
  bool running() const { return running_.load(); }
  bool clean_shutdown() const { return clean_shutdown_.load(); }

 private:
  void run(std::function<void(const std::string&)> on_link_lost);

  MotorLoop& loop_;
  robot::ArcosClient& robot_;
  const Clock& clock_;
  Waker& waker_;
  int priority_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> running_{false};
  std::atomic<bool> clean_shutdown_{false};
  std::atomic<int64_t> heartbeat_{0};
  std::atomic<int64_t> sent_{0};
  std::thread thread_;
};

// SCHED_FIFO for the calling thread; returns "" or why not.
std::string set_realtime_priority(int priority);

}  // namespace mrnav::pipeline
