#include "mrnav/pipeline/motor.hpp"

#include <poll.h>
#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include "mrnav/pipeline/stage_profile.hpp"

namespace mrnav::pipeline {

const char* to_string(StopReason r) {
  switch (r) {
    case StopReason::None: return "driving";
    case StopReason::NoCommand: return "no command yet";
    case StopReason::Stale: return "stale command";
    case StopReason::PipelineFault: return "pipeline fault";
    case StopReason::Stall: return "wheel stall";
    case StopReason::Bumper: return "bumper pressed";
    case StopReason::WriteFault: return "a write to the robot failed";
    case StopReason::Shutdown: return "shutdown";
  }
  return "?";
}

MotorLoop::MotorLoop(robot::ArcosClient& robot, Latest<MotorCommand>& commands, Latest<robot::RobotState>& odometry,
                     const MotorOptions& options, StageProfile* profile)
    : robot_(robot), commands_(commands), odometry_(odometry), options_(options), profile_(profile) {}

namespace {
// Stamps up to this far ahead of the motor thread's clock are rounding between threads, not the future.
constexpr int64_t kFutureSlackNs = 1'000'000;
double fastest_wheel(const robot::RobotState& s) { return std::max(std::abs(s.left_mps), std::abs(s.right_mps)); }
}  // namespace

MotorLoop::Step MotorLoop::step(int64_t now_ns) {
  using spdlog::level::debug, spdlog::level::info, spdlog::level::warn, spdlog::level::err;
  if (!link_failure_.empty()) return {false, now_ns};
  if (!robot_.poll(now_ns)) {
    link_failure_ = robot_.link_error();
    return {false, now_ns};
  }
  const int64_t last_rx = std::max(robot_.last_rx_ns(), robot_.state().t_ns);
  if (last_rx > 0 && now_ns - last_rx > options_.sip_timeout_ns) {
    link_failure_ = fmt::format("the robot has sent nothing for {:.0f} ms", ns_to_ms(now_ns - last_rx));
    return {false, now_ns};
  }
  if (robot_.last_tx_ns() > 0 && now_ns - robot_.last_tx_ns() > options_.sip_timeout_ns) {
    link_failure_ = fmt::format("no command has gone out whole to the robot for {:.0f} ms ({} writes failed)",
                                ns_to_ms(now_ns - robot_.last_tx_ns()), robot_.counters().write_failures);
    return {false, now_ns};
  }
  const robot::RobotState& state = robot_.state();
  if (state.sips != published_sips_) {
    odometry_.write(state);
    if (odometry2_) odometry2_->write(state);
    if (state3_) state3_->write(state);
    if (counters_) counters_->write(robot_.counters());
    published_sips_ = state.sips;
  }
  if (options_.sonar_stop_m > 0.0 && !sonar_checked_ && state.sips >= kSonarCheckSips) {
    // At start-up, once: a robot without sonars (or with its rings off) is named, since the guard will
    // hold every translation for it.
    sonar_checked_ = true;
    const bool echoed = std::any_of(state.sonar.begin(), state.sonar.end(), [](const auto& e) { return e.t_ns != 0; });
    if (echoed)
      log(log_, info, "motor: robot '{}' reports sonars: the sonar guard is on (stop {:.2f} m from an echo)",
          robot_.info().name, options_.sonar_stop_m);
    else
      log(log_, warn, "motor: robot '{}' (subclass '{}') reports no sonars: none of its first {} SIPs carried a reading; "
          "the sonar guard holds every translation (set robot.sonar = false for a robot without sonars)",
          robot_.info().name, robot_.info().subclass, kSonarCheckSips);
  }

  const uint64_t generation = commands_.read(command_);
  const bool fresh = generation != command_generation_;
  command_generation_ = generation;
  if (fresh && profile_ && command_.source.t_ns > 0) profile_->record_latency(ns_to_ms(now_ns - command_.source.t_ns));

  StopReason reason = StopReason::None;
  if (faults_.load(std::memory_order_acquire) != 0) reason = StopReason::PipelineFault;
  else if (owe_stop_) reason = StopReason::WriteFault;
  else if (generation == 0) reason = StopReason::NoCommand;
  else if (now_ns - command_.issued_ns > options_.command_timeout_ns || command_.issued_ns > now_ns + kFutureSlackNs ||
           (command_.source.t_ns > 0 && (now_ns - command_.source.t_ns > options_.frame_age_ns ||
                                         command_.source.t_ns > now_ns + kFutureSlackNs)))
    reason = StopReason::Stale;
  else if (options_.stop_on_stall && (state.left_stall || state.right_stall)) reason = StopReason::Stall;
  else if (options_.has_bumpers && (state.front_bumpers || state.rear_bumpers)) reason = StopReason::Bumper;

  if (reason != reason_ || !reason_logged_) {
    // One line per change of state, not per step.
    if (reason == StopReason::None) {
      if (reason_ == StopReason::NoCommand) log(log_, info, "motor: first command from the pipeline");
      else log(log_, info, "motor: commands flowing again after the stop ({})", to_string(reason_));
    } else if (reason == StopReason::Stale) {
      log(log_, warn, "motor: stop: the newest command is {:.0f} ms old (timeout {:.0f} ms), its frame {:.0f} ms "
          "(limit {:.0f} ms)", ns_to_ms(now_ns - command_.issued_ns), ns_to_ms(options_.command_timeout_ns),
          command_.source.t_ns > 0 ? ns_to_ms(now_ns - command_.source.t_ns) : 0.0, ns_to_ms(options_.frame_age_ns));
    } else if (reason == StopReason::NoCommand) {
      log(log_, debug, "motor: holding still until the first command");
    } else {
      log(log_, warn, "motor: stop: {}", to_string(reason));
    }
    if (reason != StopReason::None && reason_ == StopReason::None) ++stops_;
    reason_ = reason;
    reason_logged_ = true;
  }

  double v = 0.0, w = 0.0;
  if (reason == StopReason::None) {
    v = std::clamp(std::isfinite(command_.v_mps) ? command_.v_mps : 0.0, -options_.max_v_mps, options_.max_v_mps);
    w = std::clamp(std::isfinite(command_.w_radps) ? command_.w_radps : 0.0, -options_.max_w_radps, options_.max_w_radps);
  }
  // The sonar guard: only while translating (a stop or a turn in place keeps its last state).
  if (options_.sonar_stop_m > 0.0 && v != 0.0) v = sonar_guard(v, w, state, now_ns);
  target_v_ = v, target_w_ = w;

  const auto units = robot_.velocity_units(v, w);
  const auto& sent = robot_.last_velocity();
  const bool zero = units.first == 0 && units.second == 0;
  const bool changed = owe_stop_ || !sent.valid || units.first != sent.a || units.second != sent.b;
  const bool stopping = reason != StopReason::None || (holds(sonar_hold_) && v == 0.0);
  // A zero in force while a SIP newer than the last check still reports a wheel turning: send it again.
  const bool stop_unfollowed = zero && !changed && stop_sent_ns_ >= 0 && state.sips != stop_checked_sips_ &&
                               fastest_wheel(state) > 0.0;
  if (zero && !changed && stop_sent_ns_ >= 0) stop_checked_sips_ = state.sips;
  if (stop_unfollowed) {
    const double allowed_s = stop_speed_mps_ / std::max(options_.stop_decel_mps2, 0.05) + ns_to_s(options_.stop_slack_ns);
    if (now_ns - stop_sent_ns_ > static_cast<int64_t>(allowed_s * 1e9)) {
      robot_.send(robot::arcos::command(robot::arcos::Cmd::EStop), now_ns);
      link_failure_ = fmt::format("the robot did not follow the stop: wheels at {:.0f}/{:.0f} mm/s {:.0f} ms after the "
                                  "zero setpoint (it stops from {:.0f} mm/s within {:.0f} ms); E_STOP sent",
                                  state.left_mps * 1e3, state.right_mps * 1e3, ns_to_ms(now_ns - stop_sent_ns_),
                                  stop_speed_mps_ * 1e3, allowed_s * 1e3);
      return {false, now_ns};
    }
  }
  if (enable_request_.exchange(false, std::memory_order_acq_rel)) {
    robot_.send(robot::arcos::command_int(robot::arcos::Cmd::Enable, 1), now_ns);
    log(log_, info, "motor: ENABLE 1 sent (confirmed by the operator)");
  }
  int64_t next = now_ns + 100'000'000;
  if (changed) {
    if (stopping || zero || now_ns - sent.t_ns >= options_.min_interval_ns) robot_.send_velocity(v, w, now_ns);
    else next = std::min(next, sent.t_ns + options_.min_interval_ns);
  } else if (stop_unfollowed) {
    // Wheels that slow down as the robot brakes are not a fault: the stop goes out again all the same,
    // but only wheels faster than the braking curve are worth a warning.
    ++stop_resends_;
    if (!braking(state, now_ns)) {
      if (stop_warnings_++ % 100 == 0)
        log(log_, warn, "motor: the wheels report {:.0f}/{:.0f} mm/s {:.0f} ms after the stop, faster than braking "
            "from {:.0f} mm/s: stop sent again ({} times)", state.left_mps * 1e3, state.right_mps * 1e3,
            ns_to_ms(now_ns - stop_sent_ns_), stop_speed_mps_ * 1e3, stop_resends_);
    } else {
      log(log_, debug, "motor: the wheels report {:.0f}/{:.0f} mm/s while braking after the stop: stop sent again",
          state.left_mps * 1e3, state.right_mps * 1e3);
    }
    robot_.send_velocity(v, w, now_ns);
  } else if (now_ns - sent.t_ns >= options_.refresh_ns) {
    robot_.send_velocity(v, w, now_ns);
  } else if (now_ns - robot_.last_tx_ns() >= options_.pulse_ns) {
    robot_.pulse(now_ns);
  }
  if (!robot_.link_ok()) {
    link_failure_ = robot_.link_error();
    return {false, now_ns};
  }
  if (robot_.take_write_fault()) {
    // The robot may hold half a packet and has not got the command: a whole stop goes out next, soon.
    if (!owe_stop_) log(log_, warn, "motor: a write to the robot timed out: stopping, retrying in {:.0f} ms",
                        ns_to_ms(options_.write_retry_ns));
    owe_stop_ = true;
    return {true, now_ns + options_.write_retry_ns};
  }
  if (owe_stop_ && zero) {
    owe_stop_ = false;
    log(log_, info, "motor: a whole stop went out after the write fault");
  }
  // Track the zero setpoint in force (its time and the speed the robot had to stop from).
  const auto& after = robot_.last_velocity();
  if (after.valid && after.a == 0 && after.b == 0) {
    if (stop_sent_ns_ < 0) {
      stop_sent_ns_ = after.t_ns;
      stop_speed_mps_ = fastest_wheel(state);
      stop_v_mps_ = std::abs(state.v_mps), stop_w_radps_ = std::abs(state.w_radps);
      stop_checked_sips_ = state.sips;
    }
  } else {
    stop_sent_ns_ = -1;
  }
  next = std::min(next, robot_.last_tx_ns() + options_.pulse_ns);
  next = std::min(next, robot_.last_velocity().t_ns + options_.refresh_ns);
  if (reason == StopReason::None) next = std::min(next, command_.issued_ns + options_.command_timeout_ns + 1);
  return {true, std::max(next, now_ns)};
}

bool MotorLoop::braking(const robot::RobotState& state, int64_t now_ns) const {
  // The braking curves of translation and rotation from the speeds the robot had at the stop, one SIP
  // period late (a SIP's speeds are up to one period old), with a wheel's unit of rounding (1 mm/s, and
  // what 1 mm/s of each wheel makes of the turn rate: (R - L) / 2 * DiffConvFactor, 0.0056 on a P3-DX).
  constexpr double kSipPeriodS = 0.1, kUnitMps = 0.001, kUnitRadps = 0.006;
  const double a = std::max(options_.stop_decel_mps2, 0.05), alpha = std::max(options_.stop_turn_decel_radps2, 0.05);
  const double late_s = ns_to_s(now_ns - stop_sent_ns_) - kSipPeriodS;
  return std::abs(state.v_mps) <= std::max(stop_v_mps_ - a * late_s, 0.0) + kUnitMps &&
         std::abs(state.w_radps) <= std::max(stop_w_radps_ - alpha * late_s, 0.0) + kUnitRadps;
}

double MotorLoop::sonar_guard(double v, double w, const robot::RobotState& state, int64_t now_ns) {
  const int dir = v > 0.0 ? 1 : -1;
  const char* way = dir > 0 ? "forward" : "backward";
  const robot::Chassis& chassis = robot::chassis_for_subclass(robot_.params().subclass);
  const robot::SonarClearance c =
      robot::sonar_clearance(state.sonar, chassis, dir, w / v, options_.sonar_margin_m, now_ns,
                             options_.sonar_max_age_ns);
  double cap = std::abs(v);
  SonarHold hold = SonarHold::None;
  if (c.stale >= 0) {
    hold = SonarHold::NoEcho, cap = 0.0;
  } else if (std::isfinite(c.free_m)) {
    // v T + v^2 / (2 a) = d: the speed from which the robot stops within d after the delay T.
    const double a = std::max(options_.sonar_decel_mps2, 0.05), t = kSonarDelayS;
    const double d = std::max(c.free_m - options_.sonar_stop_m, 0.0);
    cap = -a * t + std::sqrt(a * a * t * t + 2.0 * a * d);
    if (cap < 0.01) hold = SonarHold::Blocked, cap = 0.0;  // under 1 cm/s (ARCOS's unit is 1 mm/s): hold
    else if (cap < std::abs(v)) hold = SonarHold::Slowed;
  }
  const bool was_held = holds(sonar_hold_);
  if (hold != sonar_hold_) {
    if (hold == SonarHold::NoEcho) {
      const robot::SonarEcho& e = state.sonar[size_t(c.stale)];
      // Before the ring's first cycle the hold is the normal start, not a fault.
      if (e.t_ns == 0)
        log(log_, spdlog::level::info, "motor: sonar: holding {} motion: sonar {} has not echoed yet", way, c.stale);
      else
        log(log_, spdlog::level::warn, "motor: sonar: holding {} motion: sonar {} has not echoed for {:.0f} ms (limit {:.0f})", way,
                     c.stale, ns_to_ms(now_ns - e.t_ns), ns_to_ms(options_.sonar_max_age_ns));
    } else if (hold == SonarHold::Blocked) {
      log(log_, spdlog::level::warn, "motor: sonar: holding {} motion: an echo {:.2f} m {} (sonar {}; stop at {:.2f} m)", way, c.free_m,
                   dir > 0 ? "ahead" : "behind", c.nearest, options_.sonar_stop_m);
    } else if (was_held) {
      log(log_, spdlog::level::info, "motor: sonar: {} motion free again ({:.2f} m)", way, c.free_m);
    }
    if (holds(hold) && !was_held) ++sonar_holds_;
    sonar_hold_ = hold;
  }
  return dir * std::min(std::abs(v), cap);
}

bool MotorLoop::shutdown(int64_t now_ns) {
  reason_ = StopReason::Shutdown;
  target_v_ = target_w_ = 0.0;
  // A robot that reset still takes the stop sequence; only a failed write path makes it pointless.
  if (!robot_.can_write()) return false;
  return robot_.shutdown(now_ns);
}

// ---------------------------------------------------------------------------------------------------

std::string set_realtime_priority(int priority) {
  sched_param p{};
  p.sched_priority = priority;
  const int e = ::pthread_setschedparam(::pthread_self(), SCHED_FIFO, &p);
  if (e == 0) return "";
  return fmt::format("{}{}", std::strerror(e),
                     e == EPERM ? " (no CAP_SYS_NICE or RLIMIT_RTPRIO, or an RT-group-scheduled cgroup without budget)" : "");
}

MotorThread::MotorThread(MotorLoop& loop, robot::ArcosClient& robot, const Clock& clock, Waker& waker, int realtime_priority)
    : loop_(loop), robot_(robot), clock_(clock), waker_(waker), priority_(realtime_priority) {}

MotorThread::~MotorThread() {
  stop();
  join();
}

void MotorThread::start(std::function<void(const std::string& why)> on_link_lost) {
  running_ = true;
  heartbeat_ = clock_.now_ns();
  sent_ = std::max(robot_.last_tx_ns(), heartbeat_.load());
  thread_ = std::thread([this, cb = std::move(on_link_lost)] { run(cb); });
}

void MotorThread::stop() {
  stop_.store(true);
  waker_.notify();
}

void MotorThread::join() {
  if (thread_.joinable()) thread_.join();
}

void MotorThread::run(std::function<void(const std::string&)> on_link_lost) {
  pthread_setname_np(pthread_self(), "mrnav-motor");
  LogQueue* q = loop_.log_queue();
  if (priority_ > 0) {
    if (const std::string why = set_realtime_priority(priority_); why.empty())
      log(q, spdlog::level::info, "motor thread: real-time priority SCHED_FIFO {}", priority_);
    else
      log(q, spdlog::level::warn, "motor thread: real-time priority {} refused: {}; running at normal priority", priority_, why);
  }
  std::string lost;
  try {
    while (!stop_.load()) {
      const int64_t now = clock_.now_ns();
      heartbeat_.store(now, std::memory_order_relaxed);
      const MotorLoop::Step s = loop_.step(now);
      sent_.store(robot_.last_tx_ns(), std::memory_order_relaxed);
      if (!s.link_ok) {
        lost = loop_.link_failure();
        break;
      }
      const int timeout_ms = static_cast<int>(std::clamp<int64_t>((s.next_ns - clock_.now_ns() + 999'999) / 1'000'000, 0, 100));
      pollfd fds[2] = {{robot_.stream().poll_fd(), POLLIN, 0}, {waker_.fd(), POLLIN, 0}};
      const int r = ::poll(fds, 2, timeout_ms);
      if (r > 0 && (fds[1].revents & POLLIN)) waker_.clear();
    }
  } catch (const std::exception& e) {
    lost = fmt::format("motor thread failed: {}", e.what());
  }
  if (lost.empty()) {
    clean_shutdown_ = loop_.shutdown(clock_.now_ns());
    if (clean_shutdown_) log(q, spdlog::level::info, "motor: robot stopped, STOP and CLOSE sent");
    else log(q, spdlog::level::warn, "motor: could not send STOP/CLOSE: {}", robot_.link_error());
  } else if (loop_.shutdown(clock_.now_ns())) {
    log(q, spdlog::level::info, "motor: robot stopped, STOP and CLOSE sent after: {}", lost);
  }
  running_ = false;
  if (!lost.empty() && on_link_lost) on_link_lost(lost);
}

}  // namespace mrnav::pipeline
