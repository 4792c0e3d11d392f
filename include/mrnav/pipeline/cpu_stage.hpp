#pragma once
// The CPU side of the frame path and its plug-in points:
//
//   GpuOutput --> Matcher ("mental rotation": current representation vs the goal's) --> MatchResult
//             --> Controller (offset to the goal -> differential-drive command)      --> MotorCommand
//
// Matcher: implemented by the representations/matching work (occupancy grid correlation, structure
// mapping, PMHT). It reads the compact buffers of GpuOutput (depth columns, low-resolution depth, line
// support; the source's metric depth for the Kinect pathway) and the newest odometry, and returns the
// recovered pose of the goal relative to the robot with a confidence. NoMatcher (the default while no
// goal or no matcher exists) returns "no match".
// Controller: implemented by the closed-loop work. It turns a MatchResult (and odometry, to bridge frames
// without a confident match) into (v, omega), saturated to its limits, and says when the goal is reached.
// StandStill (the default without a goal) commands zero velocity every frame: the robot stands still and
// the motor thread's pulses keep the link alive.
//
// Contract: both are called from the matcher thread only (or from a simulation runner's single thread),
// once per frame, and never throw on the frame path.
#include <cstdint>
#include <memory>

#include "mrnav/core/geometry.hpp"
#include "mrnav/pipeline/gpu_stage.hpp"
#include "mrnav/pipeline/source.hpp"
#include "mrnav/pipeline/stage_profile.hpp"
#include "mrnav/robot/arcos_client.hpp"

namespace mrnav::pipeline {

// Matcher/controller -> motor thread, through a Latest<MotorCommand> mailbox.
struct MotorCommand {
  double v_mps = 0.0;       // forward velocity
  double w_radps = 0.0;     // rotational velocity, counter-clockwise positive
  FrameStamp source;        // the frame this command was computed from (latency capture -> motor)
  int64_t issued_ns = 0;    // when it was computed; the motor thread stops the robot when it is too old
  bool goal_reached = false;
};

struct MatchResult {
  bool valid = false;        // false: nothing matched (no goal, no matcher, or too little overlap)
  Pose2 goal_in_robot;       // T_robot_goal: where the goal pose lies in the current robot frame
  double confidence = 0.0;   // 0..1
  double overlap = 0.0;      // share of the representation both views saw
  int correspondences = 0;   // lines matched (line pathway)
  double residual = 0.0;     // representation residual after alignment
  FrameStamp stamp;          // the frame goal_in_robot holds at (its t_ns): the matcher may set it, else CpuStage does
  // The representation was not measured at `stamp` but carried there from an earlier pose (optic-flow
  // depth through a turn or a baseline too short to measure): a match of it repeats an older view's.
  bool carried = false;
  // Grid pathways: the free path straight ahead in the current grid (OccupancyGrid::clear_ahead, metres
  // from the robot at `stamp`, +inf: nothing in the corridor), set whether or not the goal matched;
  // negative: not measured this frame (no grid).
  double clear_ahead_m = -1.0;
  // ... and the freer side ahead (OccupancyGrid::freer_side: +1 left, -1 right, 0 neither or not measured).
  int freer_side = 0;
};

class Matcher {
 public:
  virtual ~Matcher() = default;
  virtual const char* name() const = 0;
  virtual MatchResult match(const GpuOutput& frame, const robot::RobotState& robot) = 0;

  // The parts of the last match() the matcher timed itself (parts().begin() / end("name")): the
  // representation it builds ("grid", "lines"), so that the profile's "matcher" is the matching alone.
  // CpuStage clears it before each match() and reports the parts as stages of their own.
  StageTimes& parts() { return parts_; }

 private:
  StageTimes parts_;
};

class Controller {
 public:
  virtual ~Controller() = default;
  virtual const char* name() const = 0;
  virtual MotorCommand update(const MatchResult& match, const robot::RobotState& robot, int64_t now_ns) = 0;
};

class NoMatcher final : public Matcher {
 public:
  const char* name() const override { return "none"; }
  MatchResult match(const GpuOutput&, const robot::RobotState&) override { return {}; }
};

class StandStill final : public Controller {
 public:
  const char* name() const override { return "stand-still"; }
  MotorCommand update(const MatchResult&, const robot::RobotState&, int64_t now_ns) override {
    MotorCommand c;
    c.issued_ns = now_ns;
    return c;
  }
};

// Matcher then controller for one frame. The matcher thread and a deterministic simulation runner both
// use it. Timed (unless set_timing(false)) on the monotonic clock, whatever `clock` is (the CPU's real
// cost, also under simulated time): the matcher's own parts ("grid", "lines"), "matcher" (the rest of
// match()), "controller"; last_times() has this frame's, and the profile (when given) records them.
class CpuStage {
 public:
  CpuStage(std::unique_ptr<Matcher> matcher, std::unique_ptr<Controller> controller, const Clock& clock,
           StageProfile* profile = nullptr);
  MotorCommand run(const GpuOutput& frame, const robot::RobotState& robot);
  const MatchResult& last_match() const { return match_; }
  Matcher& matcher() { return *matcher_; }
  const Matcher& matcher() const { return *matcher_; }
  Controller& controller() { return *controller_; }
  void set_timing(bool on) { timing_ = on; }
  const StageTimes& last_times() const { return times_; }

 private:
  std::unique_ptr<Matcher> matcher_;
  std::unique_ptr<Controller> controller_;
  const Clock& clock_;
  StageProfile* profile_;
  MatchResult match_;
  StageTimes times_;
  bool timing_ = true;
};

}  // namespace mrnav::pipeline
