#include "mrnav/daemon/daemon.hpp"

#include <pthread.h>
#include <signal.h>
#include <sys/mman.h>
#include <unistd.h>
#include <systemd/sd-daemon.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <map>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include "mrnav/core/error.hpp"
#include "mrnav/gpu/context.hpp"

namespace mrnav::daemon {

using namespace pipeline;

namespace {

constexpr int64_t kMs = 1'000'000;
constexpr int kPollMs = 100;  // longest a pipeline thread waits before showing progress again
constexpr int kMaxGpuFailures = 30;

void notify(const std::string& state) { sd_notify(0, state.c_str()); }

}  // namespace

void block_signals() {
  sigset_t s;
  sigemptyset(&s);
  for (int sig : {SIGTERM, SIGINT, SIGUSR1, SIGUSR2, SIGHUP}) sigaddset(&s, sig);
  pthread_sigmask(SIG_BLOCK, &s, nullptr);
  // A write to a closed socket must come back as EPIPE, not kill the process.
  signal(SIGPIPE, SIG_IGN);
}

Daemon::Daemon(DaemonConfig config, const Clock& clock, Pathway pathway)
    : config_(std::move(config)), clock_(clock), frame_queue_(size_t(config_.pipeline.queue)),
      output_queue_(1) {
  spdlog::info("mrnavd {}: config {}", MRNAV_VERSION_STRING, config_.file);
  // The pathway is the caller's (a goal that cannot be used is a usage error, found before any device
  // is opened); without a matcher the robot stands still.
  if (!pathway.matcher) spdlog::info("no goal: the robot stands still while the pipeline runs");
  notify("STATUS=starting: GPU");
  // Device choice is logged by the Context; pipelines compile here.
  gpu_ctx_ = std::make_unique<gpu::Context>(gpu_options(config_));
  step_ = std::make_unique<FrameStep>(*gpu_ctx_, config_.pipeline.shape, config_.camera.intrinsics, std::move(pathway),
                                      clock_, &profile_);

  notify("STATUS=starting: source");
  source_ = open_source(config_.source, clock_);
  spdlog::info("source: {}", source_->describe());
  frames_.resize(frame_queue_.pool_size());
  for (auto& f : frames_) f.pixels.reserve(source_->max_frame_bytes());
  outputs_.resize(output_queue_.pool_size());

  notify("STATUS=starting: robot handshake");
  robot::ArcosClientOptions popt = pioneer_options(config_);
  if (popt.enable_motors) {
    const std::filesystem::path dir = state_dir(config_);
    if (dir.empty()) {
      spdlog::warn("robot: no state directory (robot.state_dir or $STATE_DIRECTORY): an unclean exit will not keep "
                   "the motors disabled at the next start");
    } else {
      motors_marker_ = motors_marker(dir);
      std::error_code ec;
      if (std::filesystem::exists(motors_marker_, ec)) {
        popt.enable_motors = false;
        motors_held_ = true;
        spdlog::error("robot: the last run did not end cleanly ({} is still there): the motors stay disabled until "
                      "the operator confirms them (SIGUSR2 to this mrnavd, or `mrnavd --confirm-motors` and a restart)",
                      motors_marker_.string());
      } else if (!arm_motors()) {
        popt.enable_motors = false;
        motors_held_ = true;
      }
    }
  } else {
    spdlog::info("robot: motors not enabled (robot.enable_motors = false)");
  }
  auto stream = robot::open_stream(config_.robot.port, config_.robot.baud);
  spdlog::info("robot: connecting on {}", stream->name());
  robot_ = std::make_unique<robot::ArcosClient>(std::move(stream), popt);
  if (auto connected = robot_->connect(clock_); !connected) throw Error(fmt::format("robot: {}", connected.error()));
  const auto& st = robot_->state();
  spdlog::info("robot: open, battery {:.1f} V, motors {}, odometry ({:.3f}, {:.3f}, {:.1f} deg)", st.battery_v,
               st.motors_enabled ? "enabled" : "disabled", st.odometry.x, st.odometry.y, rad2deg(st.odometry.theta));
  motor_loop_ = std::make_unique<MotorLoop>(*robot_, commands_, odometry_, motor_options(config_), &profile_);
  motor_loop_->also_publish_odometry(&gpu_odometry_);
  motor_loop_->publish_for_main(&main_state_, &robot_counters_);
  motor_loop_->set_log_queue(&motor_log_);
  motor_thread_ = std::make_unique<MotorThread>(*motor_loop_, *robot_, clock_, motor_waker_, config_.motor.realtime_priority);
}

Daemon::~Daemon() {
  stop_.store(true);
  if (motor_thread_) {
    motor_thread_->stop();
    motor_thread_->join();
  }
  for (auto& t : threads_)
    if (t.joinable()) t.join();
}

bool Daemon::arm_motors() {
  std::error_code ec;
  std::filesystem::create_directories(motors_marker_.parent_path(), ec);
  const std::string tmp = motors_marker_.string() + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "w");
  bool ok = f && std::fprintf(f, "mrnavd pid %d enabled the motors; removed when it ends cleanly\n", int(::getpid())) > 0;
  if (f) ok = std::fclose(f) == 0 && ok;
  if (ok) {
    std::filesystem::rename(tmp, motors_marker_, ec);
    ok = !ec;
  }
  if (!ok) {
    spdlog::error("robot: cannot write {} ({}): the motors stay disabled", motors_marker_.string(),
                  ec ? ec.message() : std::strerror(errno));
    return false;
  }
  motors_armed_ = true;
  return true;
}

void Daemon::request_stop(const std::string& why, int exit_status) {
  std::lock_guard lock(stop_mutex_);
  if (stop_reason_.empty()) {
    stop_reason_ = why;
    exit_status_ = exit_status;
  }
  stop_.store(true);
}

void Daemon::fatal(const std::string& why) {
  if (motor_loop_) motor_loop_->report_fault(MotorLoop::kFaultFatal);
  motor_waker_.notify();
  spdlog::error("{}", why);
  request_stop(why, kExitFailed);
}

void Daemon::guarded(const char* name, void (Daemon::*body)()) {
  pthread_setname_np(pthread_self(), name);
  try {
    (this->*body)();
  } catch (const std::exception& e) {
    fatal(fmt::format("{} thread failed: {}", name, e.what()));
  } catch (...) {
    fatal(fmt::format("{} thread failed with an unknown exception", name));
  }
}

void Daemon::capture_loop() {
  uint64_t next_id = 0;
  std::optional<uint32_t> held;
  CaptureStatus last = CaptureStatus::Frame;
  uint64_t errors = 0;
  while (!stop_.load(std::memory_order_relaxed)) {
    heartbeat_capture_.store(clock_.now_ns(), std::memory_order_relaxed);
    if (!held) held = frame_queue_.acquire();
    Frame& f = frames_[*held];
    const CaptureResult r = source_->capture(f, kPollMs);
    switch (r.status) {
      case CaptureStatus::Frame: {
        if (last == CaptureStatus::NoDevice) spdlog::info("source: frames again");
        f.stamp.id = ++next_id;
        last_frame_.store(clock_.now_ns(), std::memory_order_relaxed);
        profile_.frames.fetch_add(1, std::memory_order_relaxed);
        profile_.dropped_source.fetch_add(f.dropped_before, std::memory_order_relaxed);
        profile_.record("capture", ns_to_ms(clock_.now_ns() - f.stamp.t_ns));
        frame_queue_.publish(*held);
        held.reset();
        gpu_waker_.notify();
        break;
      }
      case CaptureStatus::Timeout: break;
      case CaptureStatus::NoDevice:
        if (last != CaptureStatus::NoDevice) spdlog::warn("source: {}", r.message);
        break;
      case CaptureStatus::Error:
        profile_.errors.fetch_add(1, std::memory_order_relaxed);
        if (errors++ % 100 == 0) spdlog::warn("source: {} ({} bad frames so far)", r.message, errors);
        break;
      case CaptureStatus::End:
        spdlog::info("source: {}", r.message);
        request_stop(fmt::format("the source ended: {}", r.message), kExitOk);
        break;
    }
    if (r.status != CaptureStatus::Timeout) last = r.status;
  }
}

const std::string& Daemon::gpu_stage_name(const char* mark) {
  auto it = std::find_if(gpu_stage_names_.begin(), gpu_stage_names_.end(), [&](const auto& e) { return e.first == mark; });
  if (it == gpu_stage_names_.end()) {
    gpu_stage_names_.emplace_back(mark, fmt::format("gpu.{}", mark));
    it = gpu_stage_names_.end() - 1;
  }
  return it->second;
}

void Daemon::record_gpu_stages(const GpuOutput& out, double cpu_ms) {
  profile_.record("gpu", cpu_ms, gpu_ctx_->has_timestamps() ? out.gpu_ms : -1.0);
  // GPU marks (GPU time) and the host's parts (CPU time) as gpu.<name>.
  for (const auto& s : out.gpu_stages) profile_.record(gpu_stage_name(s.name), -1.0, s.gpu_ms);
  for (const auto& s : out.host_stages.items()) profile_.record(gpu_stage_name(s.name), s.cpu_ms);
}

void Daemon::gpu_loop() {
  int failures = 0;
  std::optional<uint32_t> held;  // an output slot kept across a failed frame
  robot::RobotState gpu_robot;
  while (!stop_.load(std::memory_order_relaxed)) {
    heartbeat_gpu_.store(clock_.now_ns(), std::memory_order_relaxed);
    const auto index = frame_queue_.pop();
    if (!index) {
      gpu_waker_.wait(kPollMs);
      continue;
    }
    if (!held) held = output_queue_.acquire();
    const int64_t t0 = clock_.now_ns();
    const bool have_odometry = gpu_odometry_.read(gpu_robot) != 0;
    auto r = step_->process(frames_[*index], outputs_[*held], have_odometry ? &gpu_robot : nullptr);
    const int64_t t1 = clock_.now_ns();
    frame_queue_.release(*index);
    if (!r) {
      profile_.errors.fetch_add(1, std::memory_order_relaxed);
      motor_loop_->report_fault();
      motor_waker_.notify();
      if (failures++ == 0) spdlog::warn("gpu stage: {}: robot stopped", r.error());
      if (failures >= kMaxGpuFailures) {
        fatal(fmt::format("gpu stage failed {} frames in a row: {}", failures, r.error()));
        return;
      }
      continue;
    }
    if (failures > 0) {
      spdlog::info("gpu stage: working again after {} failed frames", failures);
      motor_loop_->clear_fault();
    }
    failures = 0;
    record_gpu_stages(outputs_[*held], ns_to_ms(t1 - t0));
    profile_.frame_processed_by_gpu(t1);
    output_queue_.publish(*held);
    held.reset();
    matcher_waker_.notify();
  }
}

void Daemon::matcher_loop() {
  robot::RobotState robot;
  while (!stop_.load(std::memory_order_relaxed)) {
    heartbeat_matcher_.store(clock_.now_ns(), std::memory_order_relaxed);
    const auto index = output_queue_.pop();
    if (!index) {
      matcher_waker_.wait(kPollMs);
      continue;
    }
    odometry_.read(robot);
    const MotorCommand c = step_->decide(outputs_[*index], robot);
    output_queue_.release(*index);
    commands_.write(c);
    last_command_.store(clock_.now_ns(), std::memory_order_relaxed);
    motor_waker_.notify();
    profile_.processed.fetch_add(1, std::memory_order_relaxed);
  }
}

std::string flow_problem(int64_t now, const FlowTimes& t, const FlowLimits& limits) {
  const std::pair<const char*, int64_t> beats[] = {{"capture", t.capture}, {"gpu", t.gpu}, {"matcher", t.matcher},
                                                   {"motor", t.motor}};
  for (const auto& [name, beat] : beats)
    if (now - beat > limits.stall_ns) return fmt::format("{} thread made no progress for {:.0f} ms", name, ns_to_ms(now - beat));
  if (now - t.frame > limits.frame_ns) return fmt::format("no frame from the source for {:.0f} ms", ns_to_ms(now - t.frame));
  if (now - t.command > limits.frame_ns)
    return fmt::format("no command from the pipeline for {:.0f} ms", ns_to_ms(now - t.command));
  if (now - t.sent > limits.sent_ns)
    return fmt::format("nothing went out whole to the robot for {:.0f} ms", ns_to_ms(now - t.sent));
  return "";
}

bool Daemon::threads_healthy(int64_t now, std::string& stalled) const {
  FlowTimes t;
  t.capture = heartbeat_capture_.load(), t.gpu = heartbeat_gpu_.load(), t.matcher = heartbeat_matcher_.load();
  t.motor = motor_thread_->heartbeat_ns();
  t.frame = last_frame_.load(), t.command = last_command_.load(), t.sent = motor_thread_->sent_ns();
  FlowLimits l;
  l.stall_ns = int64_t{config_.watchdog.stall_ms} * kMs;
  // A slow source (a low fps) still flows: three frame periods at least.
  l.frame_ns = std::max(l.stall_ns, static_cast<int64_t>(3e9 / config_.source.fps));
  // The motor thread sends at least every pulse period and waits at most 100 ms in poll().
  l.sent_ns = int64_t{config_.motor.pulse_ms} * kMs + 100 * kMs;
  stalled = flow_problem(now, t, l);
  return stalled.empty();
}

int Daemon::run() {
  const int64_t start = clock_.now_ns();
  heartbeat_capture_ = heartbeat_gpu_ = heartbeat_matcher_ = last_frame_ = last_command_ = start;
  // Everything is allocated and loaded by now: lock it in memory so that the motor thread never waits
  // on a page fault (best effort: a user without CAP_IPC_LOCK or a large enough RLIMIT_MEMLOCK cannot).
  if (::mlockall(MCL_CURRENT) == 0) spdlog::info("memory locked (mlockall)");
  else spdlog::warn("mlockall refused ({}): the motor thread may wait on page faults", std::strerror(errno));
  motor_thread_->start([this](const std::string& why) {
    spdlog::error("robot link lost: {}", why);
    request_stop(fmt::format("robot link lost: {}", why), kExitFailed);
  });
  threads_.emplace_back([this] { guarded("mrnav-matcher", &Daemon::matcher_loop); });
  threads_.emplace_back([this] { guarded("mrnav-gpu", &Daemon::gpu_loop); });
  threads_.emplace_back([this] { guarded("mrnav-capture", &Daemon::capture_loop); });

  uint64_t watchdog_usec = 0;
  const bool watchdog = sd_watchdog_enabled(0, &watchdog_usec) > 0 && watchdog_usec > 0;
  const int64_t watchdog_period = watchdog ? int64_t(watchdog_usec) * 1000 / 2 : 0;
  notify(fmt::format("READY=1\nSTATUS=running: {} on {}, robot '{}' ({})", source_->describe(), gpu_ctx_->device_name(),
                     robot_->info().name, robot_->info().subclass));
  spdlog::info("mrnavd running{}", watchdog ? fmt::format(" (systemd watchdog every {:.0f} ms)", ns_to_ms(watchdog_period)) : "");

  sigset_t signals;
  sigemptyset(&signals);
  for (int sig : {SIGTERM, SIGINT, SIGUSR1, SIGUSR2, SIGHUP}) sigaddset(&signals, sig);
  const int64_t summary_period = static_cast<int64_t>(config_.log.summary_s * 1e9);
  int64_t next_summary = start + summary_period;
  int64_t next_watchdog = start;
  bool withholding = false;
  while (!stop_.load()) {
    const int64_t tick_ms = watchdog ? std::clamp<int64_t>(watchdog_period / kMs / 2, 10, 100) : 100;
    timespec ts{0, static_cast<long>(tick_ms * kMs)};
    const int sig = sigtimedwait(&signals, nullptr, &ts);
    motor_log_.drain();
    if (sig == SIGTERM || sig == SIGINT) {
      spdlog::info("{} received: stopping", sig == SIGTERM ? "SIGTERM" : "SIGINT");
      request_stop(sig == SIGTERM ? "SIGTERM" : "SIGINT", kExitOk);
      break;
    }
    if (sig == SIGUSR1)
      for (const auto& line : dump_lines(profile_.snapshot())) spdlog::info("{}", line);
    if (sig == SIGUSR2) {
      if (!motors_held_) {
        spdlog::info("SIGUSR2: the motors need no confirmation");
      } else if (arm_motors()) {
        motors_held_ = false;
        spdlog::info("SIGUSR2: motors confirmed by the operator: ENABLE 1");
        motor_loop_->request_enable_motors();
        motor_waker_.notify();
      }
    }
    if (sig == SIGHUP) spdlog::info("SIGHUP: configuration reload is not supported; restart mrnavd to apply changes");

    const int64_t now = clock_.now_ns();
    std::string stalled;
    const bool healthy = threads_healthy(now, stalled);
    if (!healthy && !withholding) {
      spdlog::error("{}: robot stopped{}", stalled, watchdog ? ", watchdog withheld" : "");
      motor_loop_->report_fault(MotorLoop::kFaultStalled);
      motor_waker_.notify();
    } else if (healthy && withholding) {
      spdlog::info("frames and commands flowing again");
      motor_loop_->clear_fault(MotorLoop::kFaultStalled);
    }
    withholding = !healthy;
    if (watchdog && healthy && now >= next_watchdog) {
      notify("WATCHDOG=1");
      next_watchdog = now + watchdog_period;
    }
    if (summary_period > 0 && now >= next_summary) {
      profile_.dropped_queue.store(frame_queue_.dropped() + output_queue_.dropped());
      // The driver is the motor thread's: its state and counters come through the mailboxes.
      robot::ArcosClient::Counters c;
      robot::RobotState st;
      robot_counters_.read(c);
      main_state_.read(st);
      spdlog::info("pipeline: {}; robot: battery {:.1f} V, {} SIPs, {} bad checksums, {} resync bytes",
                   summary_line(profile_.snapshot()), st.battery_v, st.sips, c.reader.bad_checksum,
                   c.reader.garbage_bytes);
      next_summary = now + summary_period;
    }
  }

  notify("STOPPING=1");
  std::string reason;
  int status;
  {
    std::lock_guard lock(stop_mutex_);
    reason = stop_reason_;
    status = exit_status_;
  }
  // The robot first: zero velocity, STOP, CLOSE (the motor thread does it and returns).
  motor_thread_->stop();
  motor_thread_->join();
  motor_log_.drain();
  stop_.store(true);
  gpu_waker_.notify();
  matcher_waker_.notify();
  for (auto& t : threads_) t.join();
  threads_.clear();
  profile_.dropped_queue.store(frame_queue_.dropped() + output_queue_.dropped());
  spdlog::info("pipeline at exit: {}", summary_line(profile_.snapshot()));
  if (status == kExitOk && !motor_thread_->clean_shutdown()) status = kExitFailed;
  if (status == kExitOk && motors_armed_ && !motors_marker_.empty()) {
    std::error_code ec;
    std::filesystem::remove(motors_marker_, ec);
    if (ec) spdlog::warn("could not remove {}: {}", motors_marker_.string(), ec.message());
  }
  spdlog::info("mrnavd stopped ({}), exit status {}", reason, status);
  return status;
}

}  // namespace mrnav::daemon
