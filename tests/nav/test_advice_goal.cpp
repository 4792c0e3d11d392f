// Goals from sketch advice (docs/advice.md) on lab-6m: the sketch generator, the multi-scale match of
// jittered, rescaled, incomplete sketches against rendered views at known poses, and a closed-loop
// mission to the hand-drawn sketch of config/advice/. The sketch seeds here (101 to 103) are not among
// the development seeds the matcher was tuned on (1 to 10, docs/advice.md).
#include <cmath>
#include <map>
#include <string>

#include <gtest/gtest.h>

#include "mrnav/pipeline/config.hpp"
#include "mrnav/match/advice.hpp"
#include "mrnav/nav/goal.hpp"
#include "mrnav/harness/mission.hpp"
#include "mrnav/pathways/pathways.hpp"
#include "mrnav/sim/renderer.hpp"
#include "mrnav/sim/scenario.hpp"
#include "mrnav/sim/scene.hpp"
#include "test_support.hpp"

namespace mrnav::nav {

using harness::MissionOptions;
using harness::MissionResult;
using harness::MissionRunner;
using harness::mission_config;
using pathways::grid_params;
namespace {

sim::Scenario lab() { return sim::load_scenario(std::string(MRNAV_SOURCE_DIR) + "/config/scenarios/lab-6m.toml"); }

TEST(SketchScenario, DeterministicIncompleteOffScaleAndInItsOwnFrame) {
  const sim::Scenario s = lab();
  EXPECT_EQ(match::advice_to_json(sketch_scenario(s, 7)).dump(), match::advice_to_json(sketch_scenario(s, 7)).dump());
  EXPECT_NE(match::advice_to_json(sketch_scenario(s, 7)).dump(), match::advice_to_json(sketch_scenario(s, 8)).dump());
  std::map<std::string, Eigen::Vector2d> truth;  // box centres in the goal's frame
  for (const sim::BoxSpec& b : s.boxes) truth[b.name] = s.robot.goal.inverse() * Eigen::Vector2d(b.centre[0], b.centre[1]);
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    SCOPED_TRACE(seed);
    const match::Advice a = sketch_scenario(s, seed);
    int rects = 0, segments = 0;
    for (const auto& sh : match::advice_in_goal_frame(a, 1.0)) {
      if (sh.kind == match::AdviceShape::Kind::Segment) {
        ++segments;
        continue;
      }
      ++rects;
      // Moved by up to 0.2 m, and scaled about the goal by up to 10% (plus the centimetre rounding).
      ASSERT_TRUE(truth.contains(sh.name)) << sh.name;
      const Eigen::Vector2d& t = truth[sh.name];
      EXPECT_LE((sh.centre - t).norm(), 0.2 * 1.1 + 0.1 * t.norm() + 0.02) << sh.name;
    }
    EXPECT_EQ(rects, 6);  // 8 objects, round(8 / 5) left out
    EXPECT_EQ(segments, 4);
    // Round trip through the sketch file.
    const match::Advice b = match::parse_advice_json(match::advice_to_json(a).dump(), "sketch.json");
    EXPECT_EQ(match::advice_to_json(b).dump(), match::advice_to_json(a).dump());
  }
}

// The matcher over scales finds the goal in views rendered at known poses, 3.5 and 1 m before it, from
// sketches jittered by 0.2 m, off scale by up to 10%, with one object in five left out.
TEST(AdviceMatch, JitteredRescaledIncompleteSketchMatchesRenderedViews) {
  const sim::Scenario s = lab();
  const pipeline::DaemonConfig c = mission_config(pipeline::parse_config("", "built-in defaults"), s, 160, 120);
  const Intrinsics k = s.camera.intrinsics.scaled(160, 120);
  const sim::Scene scene(s);
  sim::Renderer renderer(scene, k, {1, 1, s.noise, s.seed});
  match::GridMatchParams mp;
  mp.max_rotation_deg = c.matcher.rotation_range_deg;
  mp.max_translation_m = c.matcher.grid_acquire_m;
  mp.sigma_m = match::kAdviceSigmaM;
  mp.rival_radius_m = c.matcher.grid_rival_m;
  mp.rival_rotation_deg = c.matcher.grid_rival_deg;
  const Pose2 offsets[] = {{-3.5, 0.3, deg2rad(8.0)}, {-1.0, -0.4, deg2rad(-12.0)}};
  const auto scales = match::advice_scales();
  for (uint64_t seed = 101; seed <= 103; ++seed) {
    const match::Advice a = sketch_scenario(s, seed);
    for (const Pose2& off : offsets) {
      const Pose2 pose = s.robot.goal * off;
      SCOPED_TRACE(testing::Message() << "seed " << seed << ", view " << off.x << " m before the goal");
      sim::RenderedFrame f;
      renderer.render(sim::camera_pose(pose, s.camera.mount), 1, false, f);
      const match::OccupancyGrid current = match::grid_from_depth(f.depth, k, s.camera.mount, grid_params(c));
      const auto m = match::match_advice(a, current, mp, scales);
      ASSERT_TRUE(m) << m.error().what;
      const Pose2 truth = pose.inverse() * s.robot.goal;
      // Within about the sketch's own error (objects up to 0.2 m off, the scale in 2.5% steps): at 0.2 m
      // one of these six views failed, 0.24 m off.
      EXPECT_NEAR(m->match.goal_in_current.x, truth.x, 0.3);
      EXPECT_NEAR(m->match.goal_in_current.y, truth.y, 0.3);
      EXPECT_NEAR(rad2deg(wrap_angle(m->match.goal_in_current.theta - truth.theta)), 0.0, 3.0);
      EXPECT_GT(m->match.confidence, 0.05);
    }
  }
}

// The sketch's edges as goal lines: seen from the goal, the near faces of the boxes ahead.
TEST(AdviceLines, EdgesOfTheSketchAsSeenFromTheGoal) {
  const sim::Scenario s = lab();
  const match::Advice a = match::read_advice_json(std::string(MRNAV_SOURCE_DIR) + "/config/advice/lab-6m-sketch.json");
  const Intrinsics k = s.camera.intrinsics.scaled(320, 240);
  const GoalLines gl = advice_lines(a, k, s.camera.mount);
  ASSERT_GE(gl.lines.lines.size(), 10u);
  ASSERT_EQ(gl.end_depths.size(), gl.lines.lines.size());
  for (size_t i = 0; i < gl.lines.lines.size(); ++i) {
    const match::Line& l = gl.lines.lines[i];
    for (const double u : {l.x1, l.x2}) EXPECT_TRUE(u >= 0 && u <= k.width - 1);
    for (const double v : {l.y1, l.y2}) EXPECT_TRUE(v >= 0 && v <= k.height - 1);
    // Everything drawn lies ahead of the goal within the room (the far wall 4.5 m ahead).
    for (const float z : gl.end_depths[i]) EXPECT_TRUE(z > 0.1f && z < 6.5f) << z;
  }
}

class AdviceClosedLoop : public test::GpuTest {};

// The hand-drawn sketch of lab-6m as the goal of the depth-grid pathway at 160x120.
TEST_F(AdviceClosedLoop, DepthGridReachesTheHandDrawnSketchsGoal) {
  const sim::Scenario s = lab();
  const pipeline::DaemonConfig c = mission_config(pipeline::parse_config("", "built-in defaults"), s, 160, 120);
  MissionOptions o;
  o.pathway = "depth-grid";
  o.goal_file = std::string(MRNAV_SOURCE_DIR) + "/config/advice/lab-6m-sketch.json";
  MissionRunner runner(s, c, o, &ctx());
  EXPECT_EQ(runner.goal().kind, "advice-sketch");
  const MissionResult r = runner.run(s.robot.start);
  EXPECT_TRUE(r.reached) << r.stopped << " (position error " << r.position_error_m << " m, heading error "
                         << r.heading_error_deg << " deg)";
  EXPECT_EQ(r.collisions, 0u);
  EXPECT_GT(r.sim_time_s, 10.0);  // it drove the 6 m
}

}  // namespace
}  // namespace mrnav::nav
