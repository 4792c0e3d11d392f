// GoalTracker and GoToPoseController (nav/controller.hpp): the polar law's signs and saturation, turning
// in place, backing up, the confidence gate, odometry bridging, the stop rules and the failure limits.
#include <cmath>
#include <memory>
#include <optional>

#include <gtest/gtest.h>

#include "mrnav/pipeline/config.hpp"
#include "mrnav/nav/controller.hpp"

namespace mrnav::nav {
namespace {

constexpr int64_t kS = 1'000'000'000;

// A controller with its tracker and the odometry it reads, stepped frame by frame.
class Rig {
 public:
  explicit Rig(ControllerParams p = {}, double goal_residual = std::numeric_limits<double>::quiet_NaN())
      : tracker_(std::make_shared<GoalTracker>()), controller_(p, tracker_, goal_residual) {}

  // New odometry (a new SIP) at time t.
  void odometry(const Pose2& pose, int64_t t) {
    state_.t_ns = t;
    state_.sips = ++sips_;
    state_.odometry = pose;
  }
  // One frame at time t (captured then): a match of the goal at `goal` with `confidence`, or none.
  pipeline::MotorCommand step(int64_t t, std::optional<Pose2> goal = std::nullopt, double confidence = 1.0,
                            double residual = 0.0, double clear_ahead_m = -1.0, int freer_side = 0) {
    if (state_.sips == 0) odometry(Pose2{}, t);
    pipeline::MatchResult m;
    m.clear_ahead_m = clear_ahead_m;
    m.freer_side = freer_side;
    m.stamp.t_ns = t;
    m.carried = carried;
    if (goal) {
      m.valid = true;
      m.goal_in_robot = *goal;
      m.confidence = confidence;
      m.residual = residual;
      m.stamp.t_ns = t;
    }
    return controller_.update(m, state_, t);
  }
  const ControllerStatus& status() const { return controller_.status(); }
  GoalTracker& tracker() { return *tracker_; }
  bool carried = false;  // the matches' MatchResult::carried

 private:
  std::shared_ptr<GoalTracker> tracker_;
  GoToPoseController controller_;
  robot::RobotState state_;
  uint64_t sips_ = 0;
};

// Acquisition on the first confident match (the vote count is tested on its own below).
ControllerParams immediate() {
  ControllerParams p;
  p.gate_frames = 1;
  return p;
}

// A straight creep at 0.2 m/s, no looking around (the flow-grid pathway's search before its look-around).
ControllerParams creep() {
  ControllerParams p;
  p.search_speed_mps = 0.2;
  p.search_turn_radps = 0.0;
  return p;
}

// One default per parameter: the library's are the configuration's (mrnavd's and every harness's).
TEST(GoToPose, DefaultsAreTheConfigurationsDefaults) {
  const auto config = pipeline::parse_config("", "empty.toml");
  EXPECT_TRUE(ControllerParams{} == controller_params(config));
  EXPECT_TRUE(ControllerParams{} == controller_params(config.for_pathway("depth-grid")));
  EXPECT_TRUE(ControllerParams{} == controller_params(config.for_pathway("lines")));
}

// The flow-grid pathway's parameters, once 16 flow_* keys of [controller], are its table's built-in values.
TEST(GoToPose, FlowGridParametersAreItsTablesDefaults) {
  const ControllerParams p = controller_params(pipeline::parse_config("", "empty.toml").for_pathway("flow-grid"));
  ControllerParams want;
  want.search_speed_mps = 0.2;
  want.min_confidence = 0.16;
  want.gate_frames = 6;
  want.search_s = 40.0;
  want.search_turn_radps = deg2rad(4.0);
  want.search_turn_after_s = 8.0;
  want.search_steer_confidence = 0.02;
  want.search_steer_radps = deg2rad(5.0);
  want.bridge_stop_m = 3.0;
  want.verify_back_m = 0.6;
  want.approach_m = 0.6;
  want.arrive_m = 0.02;
  want.stop_position_m = 0.03;
  want.fusion_gain = 0.2;
  want.gate_m = 0.25;
  want.gate_rad = deg2rad(8.0);
  EXPECT_TRUE(p == want);
}

TEST(GoToPose, PolarLawSigns) {
  {
    Rig r(immediate());
    const auto c = r.step(kS, Pose2{2.0, 0.5, 0.0});
    EXPECT_GT(c.v_mps, 0.0);
    EXPECT_GT(c.w_radps, 0.0) << "a goal ahead on the left turns the robot left (counter-clockwise)";
  }
  {
    Rig r(immediate());
    const auto c = r.step(kS, Pose2{2.0, -0.5, 0.0});
    EXPECT_GT(c.v_mps, 0.0);
    EXPECT_LT(c.w_radps, 0.0);
  }
  {
    // Straight ahead with the goal's heading turned left: the law swings right first (beta term), so
    // that the robot arrives aligned.
    Rig r(immediate());
    const auto c = r.step(kS, Pose2{2.0, 0.0, 0.3});
    EXPECT_GT(c.v_mps, 0.0);
    EXPECT_LT(c.w_radps, 0.0);
  }
}

TEST(GoToPose, SaturationKeepsTheCurvature) {
  const ControllerParams p = immediate();
  Rig r(p);
  const Pose2 g{10.0, 2.0, 0.0};
  const auto c = r.step(kS, g);
  const double alpha = std::atan2(g.y, g.x), beta = -alpha;
  const double v0 = p.k_rho * std::hypot(g.x, g.y) * std::cos(alpha);
  const double w0 = p.k_alpha * alpha - p.k_beta * beta;
  EXPECT_LE(c.v_mps, p.max_speed_mps + 1e-12);
  EXPECT_LE(std::abs(c.w_radps), p.max_turn_rate_radps + 1e-12);
  EXPECT_NEAR(c.v_mps, p.max_speed_mps, 1e-9) << "far away the speed is the limit";
  EXPECT_NEAR(c.w_radps / c.v_mps, w0 / v0, 1e-9) << "v and w are scaled together";
}

TEST(GoToPose, TurnsInPlaceForLargeBearings) {
  const ControllerParams p = immediate();
  Rig r(p);
  const auto c = r.step(kS, Pose2{0.5, 2.0, 0.0});
  EXPECT_EQ(c.v_mps, 0.0);
  EXPECT_NEAR(c.w_radps, p.max_turn_rate_radps, 1e-12) << "76 degrees to the left at k_alpha saturates";
  Rig right(p);
  const auto d = right.step(kS, Pose2{0.5, -2.0, 0.0});
  EXPECT_EQ(d.v_mps, 0.0);
  EXPECT_NEAR(d.w_radps, -p.max_turn_rate_radps, 1e-12);
}

TEST(GoToPose, BacksUpToAGoalJustBehind) {
  Rig r(immediate());
  const auto c = r.step(kS, Pose2{-0.2, 0.0, 0.0});
  EXPECT_LT(c.v_mps, 0.0);
  EXPECT_NEAR(c.w_radps, 0.0, 1e-9);
  // Farther behind, it turns around instead.
  Rig far(immediate());
  const auto d = far.step(kS, Pose2{-2.0, 0.1, 0.0});
  EXPECT_EQ(d.v_mps, 0.0);
  EXPECT_NE(d.w_radps, 0.0);
}

TEST(GoToPose, SmallestTurnIsTheRobotsUnit) {
  ControllerParams p = immediate();
  Rig r(p);
  // Inside the arrival radius only the heading is corrected, at least min_turn_rate.
  const auto c = r.step(kS, Pose2{0.01, 0.0, deg2rad(2.0)});
  EXPECT_EQ(c.v_mps, 0.0);
  EXPECT_NEAR(c.w_radps, p.min_turn_rate_radps, 1e-12);
}

TEST(GoToPose, ConfidenceGate) {
  ControllerParams p = immediate();
  p.min_confidence = 0.3;
  Rig r(p);
  const auto c = r.step(kS, Pose2{2.0, 0.0, 0.0}, 0.2);
  EXPECT_FALSE(r.status().has_goal) << "a match below min_confidence is not used";
  EXPECT_EQ(r.status().confident_frames, 0);
  EXPECT_EQ(c.v_mps, 0.0);
  EXPECT_NEAR(c.w_radps, p.search_turn_radps, 1e-12) << "without an estimate it looks around";
  const auto d = r.step(2 * kS, Pose2{2.0, 0.0, 0.0}, 0.31);
  EXPECT_TRUE(r.status().has_goal);
  EXPECT_EQ(r.status().confident_frames, 1);
  EXPECT_GT(d.v_mps, 0.0);
}

TEST(GoToPose, OdometryBridgesFramesWithoutAMatch) {
  ControllerParams p = immediate();
  p.bridge_s = 3.0;
  p.bridge_m = 10.0;
  Rig r(p);
  r.step(kS, Pose2{3.0, 0.0, 0.0});
  ASSERT_TRUE(r.status().has_goal);
  // The robot drove 1 m on odometry; no match since.
  r.odometry(Pose2{1.0, 0.0, 0.0}, 2 * kS);
  auto c = r.step(2 * kS);
  EXPECT_NEAR(r.status().goal_in_robot.x, 2.0, 1e-9);
  EXPECT_NEAR(c.v_mps, p.max_speed_mps, 1e-9);
  // Beyond bridge_s the robot slows down...
  r.odometry(Pose2{1.1, 0.0, 0.0}, 4 * kS + kS / 2);
  c = r.step(4 * kS + kS / 2);
  EXPECT_NEAR(c.v_mps, p.weak_speed_factor * p.max_speed_mps, 1e-9);
  EXPECT_EQ(r.status().weak_frames, 2);
  // ... and beyond twice that it stops to wait for a match.
  c = r.step(7 * kS + kS / 2);
  EXPECT_EQ(c.v_mps, 0.0);
  EXPECT_EQ(c.w_radps, 0.0);
  EXPECT_EQ(r.status().outcome, Outcome::Running);
  // A match resumes at full speed.
  c = r.step(8 * kS, Pose2{1.9, 0.0, 0.0});
  EXPECT_NEAR(c.v_mps, p.max_speed_mps, 1e-9);
}

TEST(GoToPose, BridgeDistanceSlowsDown) {
  ControllerParams p = immediate();
  p.bridge_m = 0.5;
  Rig r(p);
  r.step(kS, Pose2{3.0, 0.0, 0.0});
  r.odometry(Pose2{0.6, 0.0, 0.0}, kS + kS / 2);
  const auto c = r.step(kS + kS / 2);
  EXPECT_NEAR(c.v_mps, p.weak_speed_factor * p.max_speed_mps, 1e-9) << "0.6 m on odometry alone is beyond bridge_m";
}

TEST(GoToPose, StopsWithinToleranceOnConsecutiveConfidentFrames) {
  ControllerParams p = immediate();
  p.stop_frames = 3;
  Rig r(p);
  const Pose2 near{0.03, 0.0, deg2rad(1.0)};
  r.step(1 * kS, near);
  r.step(2 * kS, near);
  // An unconfident frame neither counts nor resets the run.
  r.step(3 * kS, near, 0.0);
  EXPECT_EQ(r.status().outcome, Outcome::Running);
  const auto c = r.step(4 * kS, near);
  EXPECT_EQ(r.status().outcome, Outcome::Reached);
  EXPECT_TRUE(c.goal_reached);
  EXPECT_EQ(c.v_mps, 0.0);
  // Once reached, the command is zero forever.
  const auto d = r.step(5 * kS, Pose2{2.0, 1.0, 0.0});
  EXPECT_TRUE(d.goal_reached);
  EXPECT_EQ(d.v_mps, 0.0);
  EXPECT_EQ(d.w_radps, 0.0);
}

TEST(GoToPose, AConfidentFrameOutsideToleranceRestartsTheCount) {
  ControllerParams p = immediate();
  p.stop_frames = 3;
  p.fusion_gain = 1.0;
  Rig r(p);
  const Pose2 near{0.03, 0.0, 0.0};
  r.step(1 * kS, near);
  r.step(2 * kS, near);
  r.step(3 * kS, Pose2{0.3, 0.0, 0.0});
  r.step(4 * kS, near);
  r.step(5 * kS, near);
  EXPECT_EQ(r.status().outcome, Outcome::Running);
  r.step(6 * kS, near);
  EXPECT_EQ(r.status().outcome, Outcome::Reached);
}

TEST(GoToPose, HeadingToleranceHolds) {
  Rig r(immediate());
  for (int i = 1; i <= 6; ++i) r.step(i * kS, Pose2{0.02, 0.0, deg2rad(8.0)});
  EXPECT_EQ(r.status().outcome, Outcome::Running) << "8 degrees off is not reached";
}

TEST(GoToPose, ResidualStopRule) {
  ControllerParams p = immediate();
  p.residual_stop = 1.5;
  Rig r(p, 0.2);
  // Far from the estimate's tolerance, but the representation looks as it does at the goal.
  r.step(1 * kS, Pose2{1.0, 0.0, 0.0}, 1.0, 0.29);
  r.step(2 * kS, Pose2{1.0, 0.0, 0.0}, 1.0, 0.29);
  EXPECT_EQ(r.status().outcome, Outcome::Running);
  r.step(3 * kS, Pose2{1.0, 0.0, 0.0}, 1.0, 0.31);
  r.step(4 * kS, Pose2{1.0, 0.0, 0.0}, 1.0, 0.29);
  r.step(5 * kS, Pose2{1.0, 0.0, 0.0}, 1.0, 0.29);
  EXPECT_EQ(r.status().outcome, Outcome::Running) << "0.31 > 1.5 x 0.2 broke the run";
  const auto c = r.step(6 * kS, Pose2{1.0, 0.0, 0.0}, 1.0, 0.29);
  EXPECT_EQ(r.status().outcome, Outcome::Reached);
  EXPECT_TRUE(c.goal_reached);
  // Without the goal's residual the rule is off.
  Rig off(p);
  for (int i = 1; i <= 5; ++i) off.step(i * kS, Pose2{1.0, 0.0, 0.0}, 1.0, 0.0);
  EXPECT_EQ(off.status().outcome, Outcome::Running);
}

TEST(GoToPose, NoProgressFailure) {
  ControllerParams p = immediate();
  p.no_progress_s = 5.0;
  Rig r(p);
  // The robot is stuck: odometry never changes, the goal stays 2 m away.
  for (int i = 1; i <= 6; ++i) r.step(i * kS, Pose2{2.0, 0.0, 0.0});
  EXPECT_EQ(r.status().outcome, Outcome::Running);
  const auto c = r.step(7 * kS, Pose2{2.0, 0.0, 0.0});
  EXPECT_EQ(r.status().outcome, Outcome::NoProgress);
  EXPECT_FALSE(c.goal_reached);
  EXPECT_EQ(c.v_mps, 0.0);
  EXPECT_NE(r.status().reason.find("no progress"), std::string::npos) << r.status().reason;
}

TEST(GoToPose, NoMatchAtAllFails) {
  ControllerParams p = immediate();
  p.search_s = 5.0;  // the limit without any goal estimate (no_progress_s is the one with one)
  Rig r(p);
  for (int i = 1; i <= 6; ++i) r.step(i * kS);
  EXPECT_EQ(r.status().outcome, Outcome::Running);
  r.step(7 * kS);
  EXPECT_EQ(r.status().outcome, Outcome::NoProgress);
  EXPECT_NE(r.status().reason.find("no confident match"), std::string::npos) << r.status().reason;
}

TEST(GoToPose, Timeout) {
  ControllerParams p = immediate();
  p.timeout_s = 10.0;
  p.fusion_gain = 1.0;
  Rig r(p);
  // Steady progress towards a goal far away, but not there in time.
  for (int i = 1; i <= 11; ++i) {
    r.odometry(Pose2{0.3 * i, 0.0, 0.0}, i * kS);
    r.step(i * kS, Pose2{100.0 - 0.3 * i, 0.0, 0.0});
    EXPECT_EQ(r.status().outcome, Outcome::Running) << i;
  }
  r.odometry(Pose2{3.6, 0.0, 0.0}, 12 * kS);
  r.step(12 * kS, Pose2{96.4, 0.0, 0.0});
  EXPECT_EQ(r.status().outcome, Outcome::TimedOut);
}

TEST(GoToPose, LooksAroundBackAndForthWithoutAnEstimate) {
  ControllerParams p;
  p.search_turn_radps = deg2rad(10.0);
  p.search_range_rad = deg2rad(20.0);
  Rig r(p);
  // The robot turns as commanded (odometry integrates w); the sign reverses beyond +-20 degrees.
  double theta = 0.0, last_w = 0.0;
  int reversals = 0;
  double lo = 0.0, hi = 0.0;
  for (int i = 1; i <= 200; ++i) {
    const int64_t t = i * kS / 10;
    r.odometry(Pose2{0.0, 0.0, theta}, t);
    const auto c = r.step(t);
    EXPECT_EQ(c.v_mps, 0.0);
    EXPECT_NEAR(std::abs(c.w_radps), p.search_turn_radps, 1e-12);
    if (last_w != 0.0 && c.w_radps * last_w < 0) ++reversals;
    last_w = c.w_radps;
    theta += c.w_radps * 0.1;
    lo = std::min(lo, theta), hi = std::max(hi, theta);
  }
  EXPECT_GE(reversals, 3);
  EXPECT_LT(hi, deg2rad(22.0));
  EXPECT_GT(lo, deg2rad(-22.0));
  EXPECT_GT(hi, deg2rad(19.0));
}

// The obstacle stop: a goal 3 m ahead, an obstacle 1.0 m ahead in the grid. The robot drives until
// the odometry since that grid leaves less than obstacle_stop_m, then only turns, and gives up after
// obstacle_wait_s. An open corridor (+inf) or no grid (negative) lets it drive.
TEST(GoToPose, ObstacleAheadStopsForwardMotionThenTheRun) {
  ControllerParams p = immediate();
  p.obstacle_stop_m = 0.5;
  p.obstacle_wait_s = 2.0;
  Rig r(p);
  EXPECT_GT(r.step(kS, Pose2{3.0, 0.0, 0.0}, 1.0, 0.0, std::numeric_limits<double>::infinity()).v_mps, 0.0);
  EXPECT_GT(r.step(2 * kS, Pose2{3.0, 0.0, 0.0}, 1.0, 0.0, 1.0).v_mps, 0.0) << "1.0 m is clear enough";
  // 0.4 m driven since that grid (no new one): 0.6 m left, still clear; 0.6 m driven: blocked.
  r.odometry(Pose2{0.4, 0.0, 0.0}, 3 * kS);
  EXPECT_GT(r.step(3 * kS).v_mps, 0.0);
  r.odometry(Pose2{0.6, 0.0, 0.0}, 4 * kS);
  EXPECT_EQ(r.step(4 * kS).v_mps, 0.0);
  EXPECT_EQ(r.status().outcome, Outcome::Running);
  EXPECT_NEAR(r.status().clear_ahead_m, 0.4, 1e-9);
  // The goal a little to the left while blocked: no forward motion, but the robot still turns.
  const auto turn = r.step(5 * kS, Pose2{2.4, 0.3, 0.0}, 1.0, 0.0, 0.4);
  EXPECT_EQ(turn.v_mps, 0.0);
  EXPECT_GT(turn.w_radps, 0.0);
  EXPECT_EQ(r.status().outcome, Outcome::Running);
  r.step(6 * kS, Pose2{2.4, 0.0, 0.0}, 1.0, 0.0, 0.4);
  EXPECT_EQ(r.status().outcome, Outcome::Blocked);
  EXPECT_NE(r.status().reason.find("obstacle 0.40 m ahead"), std::string::npos) << r.status().reason;
  EXPECT_GE(r.status().blocked_frames, 3);
  const auto after = r.step(7 * kS, Pose2{2.4, 0.0, 0.0}, 1.0, 0.0, 5.0);
  EXPECT_EQ(after.v_mps, 0.0);
  EXPECT_EQ(after.w_radps, 0.0);

  // Off: the same readings do not hold it back.
  ControllerParams off = immediate();
  off.obstacle_stop_m = 0.0;
  Rig o(off);
  EXPECT_GT(o.step(kS, Pose2{3.0, 0.0, 0.0}, 1.0, 0.0, 0.1).v_mps, 0.0);
}

// A grid seen before a turn of more than 20 degrees says nothing about the path ahead now.
TEST(GoToPose, ObstacleReadingBeforeATurnIsVoid) {
  Rig r(immediate());
  r.step(kS, std::nullopt, 1.0, 0.0, 0.3);
  r.odometry(Pose2{0.0, 0.0, deg2rad(30.0)}, 2 * kS);
  EXPECT_GT(r.step(2 * kS, Pose2{3.0, 0.0, 0.0}).v_mps, 0.0);
  EXPECT_TRUE(std::isinf(r.status().clear_ahead_m));
}

// Searching (no goal estimate) into an obstacle: the creep stops and the robot turns in place towards
// the grid's freer side instead of giving up; once turned past the reading (20 degrees) it creeps on.
// With an estimate the obstacle stop is as above (tested there).
TEST(GoToPose, ObstacleWhileSearchingTurnsToTheFreerSide) {
  ControllerParams p = creep();
  p.obstacle_stop_m = 0.5;
  p.obstacle_wait_s = 2.0;
  p.obstacle_turn_radps = deg2rad(10.0);
  Rig r(p);
  EXPECT_NEAR(r.step(kS, std::nullopt, 1.0, 0.0, 3.0, 1).v_mps, 0.2, 1e-12) << "clear: it creeps";
  const auto c = r.step(2 * kS, std::nullopt, 1.0, 0.0, 0.3, -1);
  EXPECT_EQ(c.v_mps, 0.0);
  EXPECT_NEAR(c.w_radps, -deg2rad(10.0), 1e-12) << "the right is freer";
  // Past obstacle_wait_s still turning, not blocked (odometry still at the reading's heading).
  for (int i = 3; i <= 6; ++i) EXPECT_NEAR(r.step(i * kS).w_radps, -deg2rad(10.0), 1e-12);
  EXPECT_EQ(r.status().outcome, Outcome::Running);
  r.odometry(Pose2{0.0, 0.0, deg2rad(-25.0)}, 7 * kS);
  EXPECT_NEAR(r.step(7 * kS).v_mps, 0.2, 1e-12) << "turned away: the reading is void, the creep goes on";
  // Neither side freer: left. Off (obstacle_turn 0): it waits, then the run ends blocked.
  Rig l(p);
  EXPECT_NEAR(l.step(kS, std::nullopt, 1.0, 0.0, 0.3, 0).w_radps, deg2rad(10.0), 1e-12);
  p.obstacle_turn_radps = 0.0;
  Rig off(p);
  EXPECT_EQ(off.step(kS, std::nullopt, 1.0, 0.0, 0.3, 1).w_radps, 0.0);
  off.step(4 * kS);
  EXPECT_EQ(off.status().outcome, Outcome::Blocked);
}

// The approach line: a goal 4 m ahead and 0.8 m to the left, facing +x, matched exactly every frame by
// a robot that moves as commanded. With approach_m the robot joins the goal's axis well before the goal
// and runs its last half metre along the goal's heading; it reaches the goal either way.
TEST(GoToPose, ApproachLineJoinsTheGoalsAxisBeforeTheGoal) {
  auto run = [](double approach_m, double& lateral, double& heading_deg) {
    ControllerParams p = immediate();
    p.approach_m = approach_m;
    Rig r(p);
    const Pose2 goal{4.0, 0.8, 0.0};
    Pose2 pose;
    lateral = heading_deg = -1.0;
    for (int i = 1; i <= 900 && r.status().outcome == Outcome::Running; ++i) {
      const int64_t t = i * kS / 10;
      r.odometry(pose, t);
      const auto c = r.step(t, pose.inverse() * goal);
      if (lateral < 0.0 && pose.x >= goal.x - 0.5)
        lateral = std::abs(pose.y - goal.y), heading_deg = std::abs(rad2deg(pose.theta));
      pose = pose * Pose2{c.v_mps * 0.1, 0.0, c.w_radps * 0.1};
    }
    return r.status().outcome;
  };
  double lateral = 0, heading = 0;
  EXPECT_EQ(run(0.6, lateral, heading), Outcome::Reached);
  EXPECT_LT(lateral, 0.03) << "0.5 m before the goal, on its axis";
  EXPECT_LT(heading, 4.0) << "... and along its heading";
  double polar_lateral = 0, polar_heading = 0;
  EXPECT_EQ(run(0.0, polar_lateral, polar_heading), Outcome::Reached);
  EXPECT_GT(polar_heading, heading) << "the polar law alone comes in at an angle";
}

// Weak matches steer the search (the flow-grid pathway's creep) without starting an estimate: three of
// them put the goal ahead on the left, so the creep turns left, at most search_steer; weaker ones and
// old ones do not count.
TEST(GoToPose, WeakMatchesSteerTheSearch) {
  ControllerParams p = creep();
  p.min_confidence = 0.3;
  p.search_steer_confidence = 0.1;
  p.search_steer_radps = deg2rad(5.0);
  Rig r(p);
  const Pose2 left{4.0, 2.0, 0.0};
  EXPECT_EQ(r.step(kS, left, 0.05).w_radps, 0.0) << "below search_steer_confidence";
  EXPECT_EQ(r.step(2 * kS, left, 0.2).w_radps, 0.0) << "one weak match is not enough";
  r.odometry(Pose2{0.1, 0.0, 0.0}, 3 * kS);
  EXPECT_EQ(r.step(3 * kS, Pose2{3.9, 2.0, 0.0}, 0.2).w_radps, 0.0) << "two";
  r.odometry(Pose2{0.2, 0.0, 0.0}, 4 * kS);
  const auto c = r.step(4 * kS, Pose2{3.8, 2.0, 0.0}, 0.2);
  EXPECT_NEAR(c.w_radps, deg2rad(5.0), 1e-12) << "three agree: towards the goal, at the steering limit";
  EXPECT_NEAR(c.v_mps, 0.2, 1e-12);
  EXPECT_FALSE(r.tracker().has_goal()) << "weak matches start no estimate";
  // Ten seconds on, the weak matches are too old to steer by.
  r.odometry(Pose2{0.3, 0.0, 0.0}, 15 * kS);
  EXPECT_EQ(r.step(15 * kS).w_radps, 0.0);

  // Off (search_steer_confidence 0): the same matches leave the creep straight.
  p.search_steer_confidence = 0.0;
  Rig off(p);
  for (int i = 1; i <= 4; ++i) {
    off.odometry(Pose2{0.1 * i, 0.0, 0.0}, i * kS);
    EXPECT_EQ(off.step(i * kS, Pose2{4.0 - 0.1 * i, 2.0, 0.0}, 0.2).w_radps, 0.0);
  }
}

// The flow-grid pathway's search: straight on while its weak matches steer it (or for
// search_turn_after_s from its start), looking around once they have not for that long.
TEST(GoToPose, LooksAroundOnlyWhileTheWeakMatchesDoNotSteer) {
  ControllerParams p = creep();
  p.min_confidence = 0.3;  // the matches of 0.2 below are weak ones
  p.search_turn_radps = deg2rad(4.0);
  p.search_turn_after_s = 8.0;
  p.search_steer_confidence = 0.1;
  p.search_steer_radps = deg2rad(5.0);
  p.search_s = 100.0;
  Rig r(p);
  r.odometry(Pose2{}, kS);
  EXPECT_EQ(r.step(kS).w_radps, 0.0) << "the first search_turn_after_s straight on";
  EXPECT_EQ(r.step(8 * kS).w_radps, 0.0);
  r.odometry(Pose2{}, 9 * kS + kS / 10);
  EXPECT_NEAR(r.step(9 * kS + kS / 10).w_radps, deg2rad(4.0), 1e-12) << "then it looks around (left first)";
  // Three weak matches of a goal to the right: they steer, and the look-around stops.
  for (int i = 0; i < 3; ++i) {
    r.odometry(Pose2{0.1 * i, 0.0, 0.0}, (10 + i) * kS);
    r.step((10 + i) * kS, Pose2{4.0 - 0.1 * i, -2.0, 0.0}, 0.2);
  }
  r.odometry(Pose2{0.3, 0.0, 0.0}, 20 * kS);
  EXPECT_NEAR(r.step(20 * kS).w_radps, -deg2rad(5.0), 1e-12) << "steered by matches at most 10 s old";
  r.odometry(Pose2{0.4, 0.0, 0.0}, 23 * kS);
  EXPECT_EQ(r.step(23 * kS).w_radps, 0.0) << "the matches too old: straight on, 3 s after the last steer";
  r.odometry(Pose2{0.5, 0.0, 0.0}, 28 * kS + kS / 10);
  EXPECT_NEAR(std::abs(r.step(28 * kS + kS / 10).w_radps), deg2rad(4.0), 1e-12) << "8 s on: looking around again";
}

// Verification (the flow-grid pathway's verify_back_m): an estimate from a far match is not stopped at
// until a near match of measured (not carried) depth agrees with it; the robot backs up along the goal's
// axis, keeping its heading, and comes again. Carried or far matches do not confirm; after kVerifyTries
// back-ups the stop rule holds as it would without verification.
TEST(GoToPose, StopsOnlyOnceANearMeasuredMatchConfirmsTheEstimate) {
  ControllerParams p = immediate();
  p.verify_back_m = 0.6;
  p.fusion_gain = 0.5;
  const Pose2 goal{3.0, 0.0, 0.0};
  int64_t t = kS;
  auto at = [&](Rig& r, const Pose2& pose, std::optional<Pose2> match = std::nullopt, bool carried = false) {
    t += kS / 10;
    r.odometry(pose, t);
    r.carried = carried;
    return r.step(t, match ? std::optional<Pose2>(pose.inverse() * *match) : std::nullopt);
  };
  Rig r(p);
  at(r, Pose2{}, goal);  // acquired 3 m away
  ASSERT_TRUE(r.tracker().has_goal());
  // At the goal: carried matches that agree count for the stop rule, but confirm nothing.
  const Pose2 there = goal * Pose2{0.0, 0.0, deg2rad(1.0)};
  pipeline::MotorCommand c;
  for (int i = 0; i < 3; ++i) c = at(r, there, goal, true);
  EXPECT_EQ(r.status().outcome, Outcome::Running);
  EXPECT_NEAR(c.v_mps, -0.1, 1e-12) << "backing up";
  EXPECT_LT(c.w_radps, 0.0) << "... turning right, to the goal's heading";
  // Backing on odometry alone, no stop rule meanwhile, until 0.6 m behind the goal; then forward again.
  c = at(r, goal * Pose2{-0.3, 0.0, 0.0});
  EXPECT_LT(c.v_mps, 0.0);
  c = at(r, goal * Pose2{-0.61, 0.0, 0.0});
  EXPECT_GT(c.v_mps, 0.0) << "approaching again";
  // A measured match 0.55 m from the goal, 3 cm from the estimate: confirmed.
  at(r, goal * Pose2{-0.55, 0.0, 0.0}, goal * Pose2{0.03, 0.0, 0.0});
  for (int i = 0; i < 3; ++i) at(r, goal * Pose2{0.01, 0.0, 0.0}, goal * Pose2{0.01, 0.0, 0.0});
  EXPECT_EQ(r.status().outcome, Outcome::Reached);

  // Never confirmed (a far or disagreeing match does not count): two back-ups, then the stop rule.
  Rig n(p);
  at(n, Pose2{}, goal);
  at(n, goal * Pose2{-0.8, 0.0, 0.0}, goal * Pose2{0.0, 0.1, 0.0});   // measured, but 0.8 m away
  at(n, goal * Pose2{-0.5, 0.0, 0.0}, goal * Pose2{0.0, -0.12, 0.0});  // near, but 7 cm from the estimate
  int backups = 0;
  for (int k = 0; k < 40 && n.status().outcome == Outcome::Running; ++k) {
    const Pose2 est = n.tracker().goal_in_odometry();
    c = at(n, est, est, true);
    if (c.v_mps < 0.0) {
      ++backups;
      at(n, est * Pose2{-0.65, 0.0, 0.0});  // backed up
    }
  }
  EXPECT_EQ(backups, 2);
  EXPECT_EQ(n.status().outcome, Outcome::Reached);

  // Off (verify_back_m 0): carried matches at the goal stop the robot at once.
  p.verify_back_m = 0.0;
  Rig off(p);
  at(off, Pose2{}, goal);
  for (int i = 0; i < 3; ++i) at(off, there, goal, true);
  EXPECT_EQ(off.status().outcome, Outcome::Reached);
}

TEST(GoalTracker, OdometryInterpolatesBetweenSips) {
  GoalTracker t;
  EXPECT_FALSE(t.odometry_at(0).has_value());
  robot::RobotState s;
  s.sips = 1, s.t_ns = kS, s.odometry = Pose2{0.0, 0.0, 0.0};
  t.observe(s);
  s.sips = 2, s.t_ns = 2 * kS, s.odometry = Pose2{1.0, 0.5, 0.2};
  t.observe(s);
  // The same SIP again is ignored.
  s.odometry = Pose2{9.0, 9.0, 0.0};
  t.observe(s);
  const Pose2 m = *t.odometry_at(kS + kS / 2);
  EXPECT_NEAR(m.x, 0.5, 1e-12);
  EXPECT_NEAR(m.y, 0.25, 1e-12);
  EXPECT_NEAR(m.theta, 0.1, 1e-12);
  EXPECT_NEAR(t.odometry_at(0)->x, 0.0, 1e-12) << "held at the first SIP";
  EXPECT_NEAR(t.odometry_at(5 * kS)->x, 1.0, 1e-12) << "held at the last SIP";
  // Headings interpolate the short way round.
  s.sips = 3, s.t_ns = 3 * kS, s.odometry = Pose2{1.0, 0.5, kPi - 0.1};
  t.observe(s);
  s.sips = 4, s.t_ns = 4 * kS, s.odometry = Pose2{1.0, 0.5, -kPi + 0.1};
  t.observe(s);
  EXPECT_NEAR(std::abs(t.odometry_at(3 * kS + kS / 2)->theta), kPi, 1e-9);
}

TEST(GoalTracker, GoalFollowsOdometry) {
  GoalTracker t;
  robot::RobotState s;
  s.sips = 1, s.t_ns = kS;
  t.observe(s);
  EXPECT_EQ(t.measure(Pose2{3.0, 0.0, 0.0}, kS, 0.5, 0.5, 0.3, 1), GoalTracker::Update::Initialised);
  s.sips = 2, s.t_ns = 2 * kS, s.odometry = Pose2{1.0, 0.0, kPi / 2};
  t.observe(s);
  const Pose2 g = *t.goal_in_robot_at(2 * kS);
  EXPECT_NEAR(g.x, 0.0, 1e-12);
  EXPECT_NEAR(g.y, -2.0, 1e-12);
  EXPECT_NEAR(g.theta, -kPi / 2, 1e-12);
  EXPECT_NEAR(t.travelled_since_fix(), 1.0, 1e-12);
}

TEST(GoalTracker, FusionGateAndVotes) {
  GoalTracker t;
  robot::RobotState s;
  int64_t now = kS;
  auto move_to = [&](double x) {
    s.sips += 1, s.t_ns = (now += kS), s.odometry = Pose2{x, 0.0, 0.0};
    t.observe(s);
  };
  move_to(0.0);
  // Three votes needed: two agreeing are candidates, the third initialises.
  EXPECT_EQ(t.measure(Pose2{3.0, 0.0, 0.0}, now, 0.5, 0.5, 0.3, 3), GoalTracker::Update::Candidate);
  // The same view again is no new evidence.
  EXPECT_EQ(t.measure(Pose2{3.0, 0.0, 0.0}, now, 0.5, 0.5, 0.3, 3), GoalTracker::Update::Candidate);
  move_to(0.1);
  EXPECT_EQ(t.measure(Pose2{2.9, 0.0, 0.0}, now, 0.5, 0.5, 0.3, 3), GoalTracker::Update::Candidate);
  EXPECT_FALSE(t.has_goal()) << "two views from distinct poses are not enough";
  move_to(0.2);
  EXPECT_EQ(t.measure(Pose2{2.8, 0.0, 0.0}, now, 0.5, 0.5, 0.3, 3), GoalTracker::Update::Initialised);
  EXPECT_NEAR(t.goal_in_odometry().x, 3.0, 1e-12);
  // Fusion moves the estimate by the gain.
  EXPECT_EQ(t.measure(Pose2{2.9, 0.0, 0.0}, now, 0.5, 0.5, 0.3, 3), GoalTracker::Update::Fused);
  EXPECT_NEAR(t.goal_in_odometry().x, 3.05, 1e-12);
  // Beyond the gate: a vote against the estimate, which stays.
  EXPECT_EQ(t.measure(Pose2{4.8, 1.0, 0.0}, now, 0.5, 0.5, 0.3, 3), GoalTracker::Update::Rejected);
  EXPECT_NEAR(t.goal_in_odometry().x, 3.05, 1e-12);
  move_to(0.3);
  EXPECT_EQ(t.measure(Pose2{4.7, 1.0, 0.0}, now, 0.5, 0.5, 0.3, 3), GoalTracker::Update::Rejected);
  move_to(0.4);
  // Three agreeing views of the other pose replace the estimate by their mean.
  EXPECT_EQ(t.measure(Pose2{4.6, 1.0, 0.0}, now, 0.5, 0.5, 0.3, 3), GoalTracker::Update::Replaced);
  EXPECT_NEAR(t.goal_in_odometry().x, 5.0, 1e-12);
  EXPECT_NEAR(t.goal_in_odometry().y, 1.0, 1e-12);
  t.reset();
  EXPECT_FALSE(t.has_goal());
  EXPECT_FALSE(t.goal_in_robot_at(now).has_value());
}

TEST(GoalTracker, MeasurementBeforeOdometryIsRefused) {
  GoalTracker t;
  EXPECT_EQ(t.measure(Pose2{1.0, 0.0, 0.0}, kS, 0.5, 0.5, 0.3, 1), GoalTracker::Update::NoOdometry);
  EXPECT_FALSE(t.has_goal());
}

}  // namespace
}  // namespace mrnav::nav
