// Closed-loop missions in simulation (nav/mission.hpp) on lab-6m: the daemon core (GPU stage, matcher,
// controller, motor loop) drives the simulated Pioneer over a pty from a start to the scenario's goal,
// on simulated time. `reached` is judged against the simulator's ground truth (10 cm, 5 deg).
// Sizes: the depth-grid pathway at 160x120; the line pathway at 320x240, the smallest size where it is
// reliable (20-start sweeps: 20 of 20 at 320x240, 9 of 20 at 160x120, where a view has too few lines to
// fix the pose; README, "Closed-loop navigation").
#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "mrnav/daemon/config.hpp"
#include "mrnav/nav/mission.hpp"
#include "mrnav/sim/scenario.hpp"
#include "test_support.hpp"

namespace mrnav::nav {
namespace {

class ClosedLoop : public test::GpuTest {
 protected:
  MissionResult run(const std::string& pathway, int width, int height, const Pose2* start = nullptr) {
    const sim::Scenario s = sim::load_scenario(std::string(MRNAV_SOURCE_DIR) + "/config/scenarios/lab-6m.toml");
    const daemon::DaemonConfig c = mission_config(daemon::parse_config("", "built-in defaults"), s, width, height);
    MissionOptions o;
    o.pathway = pathway;
    MissionRunner runner(s, c, o, &ctx());
    const MissionResult r = runner.run(start ? *start : s.robot.start);
    RecordProperty("position_error_m", std::to_string(r.position_error_m));
    return r;
  }
  static void expect_reached(const MissionResult& r) {
    EXPECT_TRUE(r.reached) << r.pathway << ": " << r.stopped << " (position error " << r.position_error_m
                           << " m, heading error " << r.heading_error_deg << " deg, final (" << r.final_pose.x << ", "
                           << r.final_pose.y << ", " << rad2deg(r.final_pose.theta) << " deg), " << r.frames
                           << " frames, " << r.confident_frames << " confident)";
    EXPECT_EQ(r.collisions, 0u);
    EXPECT_LE(r.position_error_m, 0.10);
    EXPECT_LE(r.heading_error_deg, 5.0);
    // It drove there: the goal is 6 m from the start.
    EXPECT_GT(r.sim_time_s, 10.0);
  }
};

TEST_F(ClosedLoop, DepthGridReachesTheGoal) { expect_reached(run("depth-grid", 160, 120)); }

TEST_F(ClosedLoop, LinesReachTheGoal) { expect_reached(run("lines", 320, 240)); }

TEST_F(ClosedLoop, LinesReachTheGoalFromAnOffsetStart) {
  // Off the line of sight and turned away from the goal (one of the sweep's kind of starts).
  const Pose2 start{0.4, -0.6, deg2rad(-20.0)};
  expect_reached(run("lines", 320, 240, &start));
}

// The optic-flow pathway does not reach the goal yet (it ends 0.14 m beside it, the estimate's error;
// README, "Closed-loop navigation"). What it does is held here: it acquires the goal on the way
// (keyframe flow depth matched from about 3 m out), drives there without a collision, and its controller
// stops with the estimate at the goal, within 0.25 m and 5 degrees of the truth.
TEST_F(ClosedLoop, FlowGridAcquiresTheGoalAndEndsNearIt) {
  const MissionResult r = run("flow-grid", 320, 240);
  EXPECT_GE(r.confident_frames, 6) << r.stopped;
  EXPECT_EQ(r.collisions, 0u);
  EXPECT_NE(r.stopped.find("the controller believed: estimate within"), std::string::npos)
      << "the controller's own stop rule ended the run: " << r.stopped;
  EXPECT_LE(r.position_error_m, 0.25) << r.stopped;
  EXPECT_LE(r.heading_error_deg, 5.0) << r.stopped;
  EXPECT_GT(r.sim_time_s, 10.0);
}

}  // namespace
}  // namespace mrnav::nav
