#include "mrnav/harness/mission.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/pipeline/gpu_stage.hpp"
#include "mrnav/pipeline/handoff.hpp"
#include "mrnav/pipeline/motor.hpp"
#include "mrnav/pipeline/cpu_stage.hpp"
#include "mrnav/gpu/context.hpp"
#include "mrnav/match/advice.hpp"
#include "mrnav/pathways/flow_grid.hpp"
#include "mrnav/pathways/pathways.hpp"
#include "mrnav/harness/pictures.hpp"
#include "mrnav/robot/arcos_client.hpp"
#include "mrnav/robot/stream.hpp"
#include "mrnav/sim/clock.hpp"
#include "mrnav/sim/generator.hpp"
#include "mrnav/sim/random.hpp"
#include "mrnav/sim/kinect.hpp"
#include "mrnav/sim/renderer.hpp"
#include "mrnav/sim/robot_model.hpp"
#include "mrnav/sim/scene.hpp"
#include "mrnav/sim/pioneer_pty.hpp"

namespace mrnav::harness {

using namespace nav;
using namespace pathways;

namespace fs = std::filesystem;

namespace {

constexpr int64_t kMs = 1'000'000;
constexpr auto kPtyTimeout = std::chrono::milliseconds(2000);

int64_t to_ns(double s) { return static_cast<int64_t>(std::llround(s * 1e9)); }

// Renders the camera at a robot pose into a daemon Frame (grey, and Kinect-style depth when asked).
class Camera {
 public:
  Camera(const sim::Scene& scene, const sim::Scenario& s, const pipeline::DaemonConfig& c, bool depth)
      : mount_(s.camera.mount),
        renderer_(scene, c.camera.intrinsics.scaled(c.pipeline.shape.width, c.pipeline.shape.height),
                  sim::RenderOptions{s.render.supersample, s.render.threads, s.noise, s.seed}),
        kinect_(c.source.kinect.max_depth_m),
        sensor_(s.kinect, c.camera.intrinsics.scaled(c.pipeline.shape.width, c.pipeline.shape.height), s.seed),
        depth_(depth) {}

  void capture(const Pose2& pose, uint64_t id, int64_t t_ns, pipeline::Frame& f) {
    renderer_.render(sim::camera_pose(pose, mount_), id, false, rendered_);
    const int w = rendered_.grey.width(), h = rendered_.grey.height();
    f.shape(w, h, vision::PixelFormat::Grey, w);
    std::memcpy(f.pixels.data(), rendered_.grey.data(), size_t(w) * size_t(h));
    f.stamp = {id, t_ns};
    f.dropped_before = 0;
    if (depth_) {
      // The device's errors (scenario [kinect]), then metres -> what the Kinect's 11-bit raw value would
      // be -> back through the Kinect source's table.
      if (sensor_.ideal()) {
        kinect_.apply(rendered_.depth, f.depth_m);
      } else {
        sensor_.apply(rendered_, id, sensed_);
        kinect_.apply(sensed_, f.depth_m);
      }
      f.depth_t_ns = t_ns;
    } else if (!f.depth_m.empty()) {
      f.depth_m = ImageF();
    }
  }
  const sim::RenderedFrame& last() const { return rendered_; }

 private:
  CameraMount mount_;
  sim::Renderer renderer_;
  KinectDepthModel kinect_;
  sim::KinectSensor sensor_;
  bool depth_;
  sim::RenderedFrame rendered_;
  ImageF sensed_;  // the Kinect's depth in metres before its raw quantisation
};

// The driver's side of the pty in lockstep with the simulated robot.
class Link {
 public:
  Link(sim::PioneerPty& sim, robot::ArcosClient& driver) : sim_(sim), driver_(driver) {}

  // Delivers the driver's new bytes, steps the robot to t, and waits until the driver has read every
  // byte the robot sent. Throws Error when the pty loses or withholds bytes.
  void exchange(int64_t t) {
    const uint64_t sent = driver_.counters().bytes_sent;
    if (sent > delivered_) {
      const size_t want = size_t(sent - delivered_);
      const size_t got = sim_.receive(want, kPtyTimeout);
      if (got != want)
        throw Error(fmt::format("mission: the pty delivered {} of {} bytes to the simulated robot within {} ms", got,
                                want, kPtyTimeout.count()));
      delivered_ = sent;
    }
    sim_.step(t);
    const auto st = sim_.status();
    const uint64_t expected = st.counters.bytes_sent - st.bytes_not_sent;
    const auto deadline = std::chrono::steady_clock::now() + kPtyTimeout;
    while (driver_.counters().bytes_received < expected) {
      if (!driver_.poll(t))
        throw Error(fmt::format("mission: the robot link failed: {}", driver_.link_error()));
      if (driver_.counters().bytes_received >= expected) break;
      if (std::chrono::steady_clock::now() > deadline)
        throw Error(fmt::format("mission: the driver received {} of {} bytes from the simulated robot within {} ms",
                                driver_.counters().bytes_received, expected, kPtyTimeout.count()));
      driver_.stream().wait_readable(5);
    }
  }

 private:
  sim::PioneerPty& sim_;
  robot::ArcosClient& driver_;
  uint64_t delivered_ = 0;
};

double heading_error_deg(const Pose2& a, const Pose2& b) { return rad2deg(std::abs(wrap_angle(a.theta - b.theta))); }

}  // namespace

pipeline::DaemonConfig mission_config(pipeline::DaemonConfig c, const sim::Scenario& s, int width, int height) {
  c.camera.intrinsics = s.camera.intrinsics;
  c.camera.mount = s.camera.mount;
  if (width > 0 && height > 0) {
    c.pipeline.shape.width = width;
    c.pipeline.shape.height = height;
    const auto sizes = pipeline::pyramid_sizes(c.pipeline.shape);
    if (sizes.back().width < 4 || sizes.back().height < 4)
      throw InputError(fmt::format("size {}x{}: {} pyramid levels at zoom {:g} shrink it below 4x4", width, height,
                                   c.pipeline.shape.levels, c.pipeline.shape.zoom));
  }
  c.source.spec = fmt::format("sim:{}", s.source.string());
  return c;
}

MissionRunner::MissionRunner(const sim::Scenario& scenario, const pipeline::DaemonConfig& config,
                             const MissionOptions& options, gpu::Context* ctx)
    : scenario_(scenario), config_(config), options_(options), ctx_(ctx) {
  check_pathway(options_.pathway);
  if (!(options_.fps > 0 && options_.fps <= 1000)) throw InputError(fmt::format("fps {}: expected (0, 1000]", options_.fps));
  if (!(options_.tick_s > 0 && options_.tick_s <= 0.1)) throw InputError(fmt::format("tick {} s: expected (0, 0.1]", options_.tick_s));
  if (!(options_.latency_s >= 0 && options_.latency_s <= 5))
    throw InputError(fmt::format("latency {} s: expected [0, 5]", options_.latency_s));
  if (options_.latency_s > 1e-3 * config_.motor.command_timeout_ms &&
      1.0 / options_.fps > 1e-3 * config_.motor.command_timeout_ms)
    spdlog::warn("mission: a command every {:.0f} ms is slower than motor.command_timeout_ms = {}: the motor loop will "
                 "stop the robot between commands",
                 1e3 * std::max(1.0 / options_.fps, options_.latency_s), config_.motor.command_timeout_ms);
  if (!ctx_) {
    own_ctx_ = std::make_unique<gpu::Context>(pipeline::gpu_options(config_));
    ctx_ = own_ctx_.get();
  }
  scene_ = std::make_unique<sim::Scene>(scenario_);
  if (!options_.goal_file.empty()) {
    goal_ = load_goal(options_.goal_file, config_.representation.cell_m);
    spdlog::info("mission: goal {} ({}; pathways {})", options_.goal_file.string(), goal_.kind, goal_.pathways());
  } else {
    // Record the goal as mrnavd --record-goal would, driving up to the goal pose: kApproachFrames
    // frames kApproachStepM apart along the goal's heading (the optic-flow depth needs the motion;
    // the odometry is exact), the last at the goal; then frames standing there until the flow depth
    // belongs to the goal pose (the depth of a pair belongs to its first frame, a keyframe: standing,
    // a keyframe pair with the last one, then one with no motion), which is the goal; and one more
    // frame there for the residual at the goal itself (a different noise draw where the scenario has
    // camera noise).
    constexpr int kApproachFrames = 80;
    constexpr int kMaxRestFrames = 10;
    constexpr double kApproachStepM = 0.03;
    sim::SimulatedClock clock(0);
    pipeline::FrameStep step(*ctx_, config_.pipeline.shape, config_.camera.intrinsics,
                           pipeline::Pathway{.gpu = all_gpu_extensions(config_)}, clock);
    Camera camera(*scene_, scenario_, config_, true);
    pipeline::Frame f;
    pipeline::GpuOutput out[2];
    ImageU8 view;
    const int64_t period = to_ns(1.0 / options_.fps);
    const uint64_t first_id = 1'000'000, at_goal_id = first_id + kApproachFrames - 1;
    robot::RobotState odometry;
    bool have_goal = false;
    for (int i = 0; i < kApproachFrames + kMaxRestFrames + 1; ++i) {
      const int k = std::min(i, kApproachFrames - 1);
      const Pose2 pose = scenario_.robot.goal * Pose2{-kApproachStepM * (kApproachFrames - 1 - k), 0.0, 0.0};
      const int64_t t = int64_t(i) * period;
      odometry.t_ns = t;
      odometry.sips = uint64_t(i + 1);
      odometry.odometry = pose;
      odometry.v_mps = i < kApproachFrames - 1 ? kApproachStepM / ns_to_s(period) : 0.0;
      camera.capture(pose, first_id + uint64_t(i), t, f);
      pipeline::GpuOutput& o = out[have_goal ? 1 : 0];
      if (auto r = step.process(f, o, &odometry); !r) throw Error(fmt::format("mission: recording the goal: {}", r.error()));
      if (have_goal) break;  // the residual frame
      if (i == kApproachFrames - 1) view = camera.last().grey;
      have_goal = i >= kApproachFrames - 1 && out[0].output<FlowDepthOutput>() &&
                  out[0].output<FlowDepthOutput>()->stamp.id >= at_goal_id;
    }
    if (!have_goal)
      throw Error(fmt::format("mission: recording the goal: the optic-flow depth did not reach the goal pose in {} frames "
                              "standing there", kMaxRestFrames));
    goal_ = goal_from_frames(config_, out[0], &out[1]);
    goal_.view = std::move(view);
    goal_.world_pose = scenario_.robot.goal;
    spdlog::info("mission: goal recorded at ({:.2f}, {:.2f}, {:.1f} deg): {}", scenario_.robot.goal.x,
                 scenario_.robot.goal.y, rad2deg(scenario_.robot.goal.theta), goal_.pathways());
  }
  if (!options_.record_goal.empty()) save_goal(options_.record_goal, goal_);
  if (options_.change_seed) {
    // The drive happens in the room as it is later: the goal was recorded before the change.
    scenario_ = sim::changed_room(scenario_, *options_.change_seed);
    scene_ = std::make_unique<sim::Scene>(scenario_);
  }
}

MissionRunner::~MissionRunner() = default;

MissionResult MissionRunner::run(const Pose2& start, const fs::path& dump_dir) {
  const auto wall0 = std::chrono::steady_clock::now();
  MissionResult res;
  res.pathway = options_.pathway;
  res.start = start;
  res.goal = scenario_.robot.goal;

  sim::Scenario s = scenario_;
  s.robot.start = start;
  sim::PioneerPty world(s);
  robot::ArcosClient driver(robot::open_serial(world.device(), config_.robot.baud), pipeline::pioneer_options(config_));
  Link link(world, driver);

  NavPathway pathway = make_pathway(options_.pathway, config_, goal_);
  GoToPoseController& controller = *pathway.controller;
  sim::SimulatedClock clock(0);
  pipeline::FrameStep step(*ctx_, config_.pipeline.shape, config_.camera.intrinsics, std::move(pathway.parts), clock);
  pipeline::Latest<pipeline::MotorCommand> commands;
  pipeline::Latest<robot::RobotState> odometry;
  pipeline::MotorLoop motor(driver, commands, odometry, pipeline::motor_options(config_));
  Camera camera(*scene_, s, config_, options_.pathway == "depth-grid");

  std::ofstream log;
  if (!dump_dir.empty()) {
    std::error_code ec;
    fs::create_directories(dump_dir, ec);
    if (ec) throw Error(fmt::format("--dump {}: {}", dump_dir.string(), ec.message()));
    log.open(dump_dir / "frames.csv");
    log << "frame,t,true_x,true_y,true_theta_deg,odom_x,odom_y,odom_theta_deg,match_valid,confidence,residual,"
           "match_x,match_y,match_theta_deg,match_frame,estimate,est_x,est_y,est_theta_deg,v,w_deg,carried\n";
  }

  const int64_t tick = to_ns(options_.tick_s);
  const int64_t period = std::max(to_ns(1.0 / options_.fps), tick);
  const int64_t latency = to_ns(options_.latency_s);
  const int64_t limit = to_ns(config_.controller.timeout_s + 30.0);
  int64_t t = 0;

  // Handshake on simulated time.
  driver.start_connect(t);
  while (driver.connect_state() != robot::ConnectState::Connected) {
    t += tick;
    clock.set(t);
    link.exchange(t);
    if (driver.step_connect(t) == robot::ConnectState::Failed)
      throw Error(fmt::format("mission: the simulated robot did not connect: {}", driver.failure()));
    if (t > 30'000 * kMs) throw Error("mission: no connection to the simulated robot in 30 s of simulated time");
  }
  const int64_t t_start = t;

  pipeline::Frame frame;
  pipeline::GpuOutput out;
  bool pending = false;
  int64_t next_capture = t, due = 0;
  int64_t done_at = -1;
  double cpu_ms = 0.0;
  uint64_t frame_id = 0;
  std::string stopped;
  while (true) {
    t += tick;
    clock.set(t);
    link.exchange(t);
    const auto st = world.status();
    if (st.counters.collisions > 0) {
      stopped = fmt::format("collided at ({:.2f}, {:.2f}) after {:.1f} s", st.true_pose.x, st.true_pose.y,
                            ns_to_s(t - t_start));
      break;
    }
    if (!pending && t >= next_capture) {
      const auto c0 = std::chrono::steady_clock::now();
      camera.capture(st.true_pose, ++frame_id, t, frame);
      robot::RobotState latest;
      const bool have_odometry = odometry.read(latest) != 0;
      if (auto r = step.process(frame, out, have_odometry ? &latest : nullptr); !r)
        throw Error(fmt::format("mission: GPU stage: {}", r.error()));
      cpu_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - c0).count();
      pending = true;
      due = t + latency;
      next_capture = t + std::max(period, latency);
    }
    if (pending && t >= due) {
      const auto c0 = std::chrono::steady_clock::now();
      robot::RobotState state;
      odometry.read(state);
      const pipeline::MotorCommand cmd = step.decide(out, state);
      cpu_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - c0).count();
      commands.write(cmd);
      pending = false;
      ++res.frames;
      const pipeline::MatchResult& m = step.last_match();
      const ControllerStatus& cs = controller.status();
      PathSample ps;
      ps.t = ns_to_s(t - t_start);
      ps.truth = st.true_pose;
      ps.odometry = state.odometry;
      ps.v = cmd.v_mps, ps.w = cmd.w_radps;
      ps.confident = m.valid && m.confidence >= controller.params().min_confidence;
      ps.has_estimate = pathway.tracker->has_goal();
      if (ps.has_estimate) {
        // World from odometry at this moment (truth and the odometry the controller used), then the goal.
        const Pose2 world_from_odom = st.true_pose * state.odometry.inverse();
        ps.goal_estimate = world_from_odom * pathway.tracker->goal_in_odometry();
      }
      res.path.push_back(ps);
      if (log.is_open()) {
        const Pose2& e = ps.goal_estimate;
        log << fmt::format("{},{:.3f},{:.4f},{:.4f},{:.2f},{:.4f},{:.4f},{:.2f},{},{:.3f},{:.4f},{:.4f},{:.4f},{:.2f},{},{},{:.4f},"
                           "{:.4f},{:.2f},{:.3f},{:.2f},{}\n",
                           out.stamp.id, ps.t, ps.truth.x, ps.truth.y, rad2deg(ps.truth.theta), ps.odometry.x,
                           ps.odometry.y, rad2deg(ps.odometry.theta), int(m.valid), m.confidence, m.residual,
                           m.goal_in_robot.x, m.goal_in_robot.y, rad2deg(m.goal_in_robot.theta), m.stamp.id,
                           int(ps.has_estimate),
                           e.x, e.y, rad2deg(e.theta), cmd.v_mps, rad2deg(cmd.w_radps), int(m.carried));
        if (options_.dump_every > 0 && res.frames % options_.dump_every == 1) {
          // Pictures (harness/pictures.hpp): the camera image, then what the frame step's stages built.
          PictureInputs in;
          in.input = &camera.last().grey;
          in.caption = fmt::format("pathway {}, t {:.1f} s", options_.pathway, ps.t);
          step.add_pictures(out, in);
          if (in.goal_lines && !goal_.view.empty()) in.goal_view = &goal_.view;
          write_pictures(dump_dir, res.frames, in);
        }
      }
      if (cs.outcome != Outcome::Running && done_at < 0) done_at = t;
    }
    const pipeline::MotorLoop::Step ms = motor.step(t);
    if (!ms.link_ok) throw Error(fmt::format("mission: robot link lost: {}", motor.link_failure()));
    if (done_at >= 0 && t - done_at >= to_ns(options_.settle_s) && std::abs(st.v) < 1e-3 && std::abs(st.w) < 1e-3) {
      stopped = controller.status().reason;
      break;
    }
    if (t - t_start > limit) {
      stopped = fmt::format("no outcome after {:.0f} s of simulated time", ns_to_s(t - t_start));
      break;
    }
  }
  motor.shutdown(t);
  t += tick;
  link.exchange(t);

  const auto st = world.status();
  const ControllerStatus& cs = controller.status();
  res.final_pose = st.true_pose;
  res.sim_time_s = ns_to_s((done_at >= 0 ? done_at : t) - t_start);
  res.position_error_m = std::hypot(st.true_pose.x - res.goal.x, st.true_pose.y - res.goal.y);
  res.heading_error_deg = heading_error_deg(st.true_pose, res.goal);
  res.confident_frames = cs.confident_frames;
  res.collisions = st.counters.collisions;
  res.motor_stops = motor.stops();
  res.bytes_to_robot = st.counters.bytes_received;
  res.bytes_from_robot = driver.counters().bytes_received;
  res.rejected_by_robot = st.counters.rejected();
  const bool within = res.position_error_m <= options_.tolerance_m && res.heading_error_deg <= options_.tolerance_deg;
  if (cs.outcome == Outcome::Reached && within) {
    res.reached = true;
    res.stopped = "goal reached";
  } else if (cs.outcome == Outcome::Reached) {
    res.stopped = fmt::format("stopped {:.2f} m and {:.1f} deg from the goal, outside {:g} m and {:g} deg (the controller "
                              "believed: {})",
                              res.position_error_m, res.heading_error_deg, options_.tolerance_m, options_.tolerance_deg,
                              cs.reason);
  } else {
    res.stopped = stopped.empty() ? cs.reason : stopped;
  }
  res.cpu_ms_per_frame = res.frames ? cpu_ms / res.frames : 0.0;
  res.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return res;
}

std::vector<Pose2> sweep_starts(const sim::Scenario& s, int n, double radius_m, double heading_deg, uint64_t seed) {
  const sim::CollisionWorld world(s);
  std::vector<Pose2> starts;
  for (int i = 0; starts.size() < size_t(n) && i < 1000 * n; ++i) {
    using sim::rnd::hash;
    using sim::rnd::uniform;
    const double r = radius_m * std::sqrt(uniform(hash({seed, 0x5357ull, uint64_t(i), 1})));
    const double a = 2.0 * kPi * uniform(hash({seed, 0x5357ull, uint64_t(i), 2}));
    const double h = deg2rad(heading_deg) * (2.0 * uniform(hash({seed, 0x5357ull, uint64_t(i), 3})) - 1.0);
    const Pose2 p{s.robot.start.x + r * std::cos(a), s.robot.start.y + r * std::sin(a), wrap_angle(s.robot.start.theta + h)};
    if (world.collision(p).empty()) starts.push_back(p);
  }
  return starts;
}

}  // namespace mrnav::harness
