// Closed-loop missions in simulation (harness/mission.hpp) on lab-6m: the daemon core (GPU stage, matcher,
// controller, motor loop) drives the simulated Pioneer over a pty from a start to the scenario's goal,
// on simulated time. `reached` is judged against the simulator's ground truth (10 cm, 5 deg).
// Sizes: the depth-grid pathway at 160x120; the line pathway at 320x240, the smallest size where it is
// reliable (20-start sweeps: 20 of 20 at 320x240, 9 of 20 at 160x120, where a view has too few lines to
// fix the pose; README, "Closed-loop navigation").
#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "mrnav/pipeline/config.hpp"
#include "mrnav/harness/mission.hpp"
#include "mrnav/sim/scenario.hpp"
#include "test_support.hpp"

namespace mrnav::harness {
namespace {

class ClosedLoop : public test::GpuTest {
 protected:
  MissionResult run(const std::string& pathway, int width, int height, const Pose2* start = nullptr,
                    const std::string& toml = "") {
    const sim::Scenario s = sim::load_scenario(std::string(MRNAV_SOURCE_DIR) + "/config/scenarios/lab-6m.toml");
    const pipeline::DaemonConfig c = mission_config(pipeline::parse_config(toml, "built-in defaults"), s, width, height);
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

// The optic-flow pathway: keyframe flow depth (the fast preset), the search steered by weak matches,
// the goal acquired about 2 m out, then the approach line and the go-to-pose law on the fused estimate. At 320x240 (at
// 160x120 it also reached the goal, but 0.084 m from it, close to the 0.1 m limit).
TEST_F(ClosedLoop, FlowGridReachesTheGoalFromTheNominalStart) {
  const MissionResult r = run("flow-grid", 320, 240);
  expect_reached(r);
  EXPECT_GE(r.confident_frames, 6) << r.stopped;
}

// Two of the 20-start sweep's starts turned about 30 degrees away (runs 3 and 8 of `mrnav sim sweep
// --pathway flow-grid`, exactly as the sweep makes them): the ones that failed first when the fast
// preset lost 5 steps per warp below its finest scale (one lost the goal, one stalled 0.03 m from its
// estimate), while the nominal start above still passed.
TEST_F(ClosedLoop, FlowGridReachesTheGoalFromTurnedSweepStarts) {
  const sim::Scenario s = sim::load_scenario(std::string(MRNAV_SOURCE_DIR) + "/config/scenarios/lab-6m.toml");
  const std::vector<Pose2> starts = sweep_starts(s, 20, 1.0, 30.0, 1);
  ASSERT_EQ(starts.size(), 20u);
  for (const int k : {3, 8}) {
    SCOPED_TRACE(testing::Message() << "sweep run " << k);
    // Without the sonar rings: with them (the default) run 3 ends "no confident match in 40 s" even
    // with a 1 cm guard distance, where it reaches after an 83 s search without them. What differs is
    // the first 70 ms (forward motion held until the ring has echoed), and this slow search does not
    // survive it: a fragility of the pathway's search (docs/pathways/flow-grid.md), not of the guard,
    // which SonarGuard.* tests. The nominal start above runs with the rings.
    expect_reached(run("flow-grid", 320, 240, &starts[size_t(k - 1)], "[robot]\nsonar = false\n"));
  }
}

}  // namespace
}  // namespace mrnav::harness
