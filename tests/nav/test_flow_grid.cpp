// The flow-grid pathway's GPU extension (pathways/flow_grid.hpp) on a rendered straight drive in lab-6m at
// 320x240: TV-L1 -> egomotion -> fused inverse depth between keyframes, scaled by the odometry handed to
// GpuStage::process, must give metric obstacle depth that agrees with the renderer's truth at the frame
// the depth belongs to (FlowDepthOutput::stamp), and must say how far a turn in place has carried that
// depth without measuring it (FlowDepthOutput::carried_turn_rad: the matcher ignores such depth). Its
// grid matches are tested in closed loop (test_closed_loop.cpp) and by the sweep (README); the matcher's
// carried flag on the renderer's depth here.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "mrnav/pipeline/config.hpp"
#include "mrnav/pipeline/gpu_stage.hpp"
#include "mrnav/pathways/flow_grid.hpp"
#include "mrnav/harness/mission.hpp"
#include "mrnav/pathways/pathways.hpp"
#include "mrnav/sim/renderer.hpp"
#include "mrnav/sim/scenario.hpp"
#include "mrnav/sim/scene.hpp"
#include "test_support.hpp"

namespace mrnav::pathways {

using harness::mission_config;
using nav::Goal;
namespace {

class FlowGrid : public test::GpuTest {};

// Drives `poses` (0.1 s apart) through a GPU stage with the flow-grid extension, calling back with each
// frame's outputs and the truth depth of every frame so far (index = frame id - 1).
template <typename F>
void drive(gpu::Context& ctx, const sim::Scenario& s, const pipeline::DaemonConfig& c, const std::vector<Pose2>& poses,
           F&& each) {
  const sim::Scene scene(s);
  std::vector<std::unique_ptr<pipeline::GpuExtension>> ex;
  auto* fg = new FlowGridExtension(c);
  ex.emplace_back(fg);
  pipeline::GpuStage stage(ctx, c.pipeline.shape, c.camera.intrinsics, std::move(ex));
  const Intrinsics k = c.camera.intrinsics.scaled(c.pipeline.shape.width, c.pipeline.shape.height);
  sim::Renderer r(scene, k, {2, 1, s.noise, s.seed});
  sim::RenderedFrame rf;
  std::vector<ImageF> truth;
  pipeline::Frame f;
  pipeline::GpuOutput out;
  robot::RobotState odometry;
  for (size_t i = 0; i < poses.size(); ++i) {
    r.render(sim::camera_pose(poses[i], s.camera.mount), uint64_t(i + 1), false, rf);
    truth.push_back(rf.depth);
    f.shape(k.width, k.height, vision::PixelFormat::Grey, k.width);
    std::memcpy(f.pixels.data(), rf.grey.data(), f.bytes());
    f.stamp = {uint64_t(i + 1), int64_t(i) * 100'000'000};
    odometry.t_ns = f.stamp.t_ns;
    odometry.sips = uint64_t(i + 1);
    odometry.odometry = poses[i];
    odometry.v_mps = i > 0 ? (poses[i].translation() - poses[i - 1].translation()).norm() / 0.1 : 0.0;
    auto e = stage.process(f, out, &odometry);
    ASSERT_TRUE(e) << e.error().what;
    if (i > 0) each(i, *fg, out, truth, k);
  }
}

TEST_F(FlowGrid, MetricObstacleDepthAgreesWithTheTruth) {
  const sim::Scenario s = sim::load_scenario(std::string(MRNAV_SOURCE_DIR) + "/config/scenarios/lab-6m.toml");
  const pipeline::DaemonConfig c = mission_config(pipeline::parse_config("", "built-in defaults"), s, 320, 240);
  ASSERT_GT(c.ego.keyframe_m, 0.0);
  // 2.5 m before the goal, 3 cm per frame along the goal's heading: a keyframe every keyframe_m.
  std::vector<Pose2> poses;
  for (int i = 0; i < 50; ++i) poses.push_back(s.robot.goal * Pose2{-2.5 + 0.03 * i, 0.0, 0.0});
  std::vector<double> rel;
  size_t keyframes = 0, last_valid = 0;
  uint64_t previous_key = 1, depth_id = 0;
  drive(ctx(), s, c, poses, [&](size_t i, const FlowGridExtension& fg, const pipeline::GpuOutput& out,
                                const std::vector<ImageF>& truth, const Intrinsics& k) {
    const FlowDepthOutput* fdp = out.output<FlowDepthOutput>();
    ASSERT_NE(fdp, nullptr) << "frame " << i;
    const FlowDepthOutput& fd = *fdp;
    if (!fg.last().keyframe) {
      EXPECT_EQ(fd.stamp.id, depth_id) << "frame " << i << ": between keyframes the last depth comes again";
      return;
    }
    ++keyframes;
    EXPECT_TRUE(fg.last().pair && fg.last().metric_from_odometry) << "frame " << i;
    EXPECT_GE(fg.last().distance_m, c.ego.keyframe_m - 1e-6) << "frame " << i << ": the keyframe baseline";
    EXPECT_LT(fg.last().distance_m, c.ego.keyframe_m + 0.03 + 1e-6) << "frame " << i;
    EXPECT_EQ(fd.stamp.id, previous_key) << "frame " << i << ": the depth belongs to the keyframe before";
    previous_key = i + 1;
    depth_id = fd.stamp.id;
    if (i < 20) return;  // let the fusion settle
    const ImageF& d = fd.depth_m;
    ASSERT_FALSE(d.empty());
    const ImageF& z_true = truth.at(fd.stamp.id - 1);
    const Intrinsics& lk = fd.intrinsics;
    size_t valid = 0;
    for (int y = 0; y < d.height(); ++y)
      for (int x = 0; x < d.width(); ++x) {
        if (!(d(x, y) > 0.0f)) continue;
        ++valid;
        const int tx = std::clamp(int(std::lround((x + 0.5) * k.width / lk.width - 0.5)), 0, k.width - 1);
        const int ty = std::clamp(int(std::lround((y + 0.5) * k.height / lk.height - 0.5)), 0, k.height - 1);
        const float z = z_true(tx, ty);
        if (z > 0.0f) rel.push_back(std::abs(d(x, y) - z) / z);
      }
    last_valid = valid;
  });
  EXPECT_GE(keyframes, 8u);
  EXPECT_LE(keyframes, 10u);
  ASSERT_GT(last_valid, 500u) << "obstacle pixels on the last keyframe's 160x120 depth grid";
  ASSERT_FALSE(rel.empty());
  std::nth_element(rel.begin(), rel.begin() + rel.size() / 2, rel.end());
  const double median = rel[rel.size() / 2];
  std::nth_element(rel.begin(), rel.begin() + rel.size() * 9 / 10, rel.end());
  const double p90 = rel[rel.size() * 9 / 10];
  RecordProperty("median_rel_error", std::to_string(median));
  EXPECT_LT(median, 0.08) << "median relative depth error of the obstacle pixels";
  EXPECT_LT(p90, 0.30) << "90th percentile";
}

TEST_F(FlowGrid, DepthCarriedThroughATurnInPlaceSaysHowFarItTurned) {
  const sim::Scenario s = sim::load_scenario(std::string(MRNAV_SOURCE_DIR) + "/config/scenarios/lab-6m.toml");
  const pipeline::DaemonConfig c = mission_config(pipeline::parse_config("", "built-in defaults"), s, 320, 240);
  // 0.6 m straight (3 cm per frame), then 30 degrees of turn in place, 2 per frame (a keyframe each).
  std::vector<Pose2> poses;
  const Pose2 start = s.robot.goal * Pose2{-2.5, 0.0, 0.0};
  for (int i = 0; i < 20; ++i) poses.push_back(start * Pose2{0.03 * i, 0.0, 0.0});
  for (int i = 1; i <= 15; ++i) poses.push_back(poses[19] * Pose2{0.0, 0.0, deg2rad(-2.0 * i)});
  double last_straight = -1.0, end_of_turn = -1.0;
  drive(ctx(), s, c, poses, [&](size_t i, const FlowGridExtension& fg, const pipeline::GpuOutput& out,
                                const std::vector<ImageF>&, const Intrinsics&) {
    const FlowDepthOutput* fdp = out.output<FlowDepthOutput>();
    ASSERT_NE(fdp, nullptr) << "frame " << i;
    const FlowDepthOutput& fd = *fdp;
    if (!fg.last().keyframe || fd.stamp.id == 0) return;
    if (i < 20) {
      last_straight = fd.carried_turn_rad;
      EXPECT_EQ(fd.carried_m, 0.0) << "frame " << i << ": measured where it was taken";
    } else {
      end_of_turn = fd.carried_turn_rad;
      EXPECT_FALSE(fg.last().depth_updated) << "frame " << i << ": a turn in place measures no depth";
    }
  });
  EXPECT_EQ(last_straight, 0.0) << "the straight drive measures every pair's depth";
  // The depth belongs to the keyframe before the last (a keyframe every 2 degrees or so): most of the
  // 30 degrees, never more.
  EXPECT_GE(rad2deg(end_of_turn), 20.0);
  EXPECT_LE(rad2deg(end_of_turn), 30.0 + 1e-6);
}

// The flow-grid matcher marks a match of depth the egomotion carried there unmeasured (more than 1 cm
// driven or 1 degree turned since it was measured) as carried, and depth measured where it was taken
// not: the controller's verification trusts only the latter (test_controller.cpp). Depth turned past
// 10 degrees unmeasured is not matched at all. The goal and the current view are the renderer's depth
// 1 m before lab-6m's goal, as optic-flow depth (the flow itself is tested above).
TEST(FlowGridMatcher, MarksMatchesOfCarriedDepth) {
  const sim::Scenario s = sim::load_scenario(std::string(MRNAV_SOURCE_DIR) + "/config/scenarios/lab-6m.toml");
  const pipeline::DaemonConfig c = mission_config(pipeline::parse_config("", "built-in defaults"), s, 320, 240);
  const sim::Scene scene(s);
  const Intrinsics k = c.camera.intrinsics.scaled(80, 60);
  sim::Renderer r(scene, k, {1, 1, {}, s.seed});
  sim::RenderedFrame rf;
  r.render(sim::camera_pose(s.robot.goal * Pose2{-1.0, 0.0, 0.0}, s.camera.mount), 1, false, rf);
  pipeline::GpuOutput out;
  out.width = 320, out.height = 240;
  FlowDepthOutput& fd = out.output_of<FlowDepthOutput>();
  fd.depth_m = rf.depth;
  fd.intrinsics = k;
  fd.stamp = out.stamp = {1, 0};
  const Goal goal = goal_from_frames(c, out, nullptr);
  ASSERT_TRUE(goal.flow_grid.has_value());
  NavPathway p = make_pathway("flow-grid", c, goal);
  robot::RobotState robot;
  struct Case {
    double m, deg;
    bool valid, carried;
  };
  uint64_t id = 1;
  for (const Case& k2 : {Case{0.0, 0.0, true, false}, Case{0.005, 0.5, true, false}, Case{0.05, 0.0, true, true},
                         Case{0.0, 2.0, true, true}, Case{0.0, 12.0, false, false}}) {
    SCOPED_TRACE(testing::Message() << "carried " << k2.m << " m, " << k2.deg << " deg");
    ++id;
    fd.stamp = out.stamp = {id, int64_t(id) * 100'000'000};
    fd.carried_m = k2.m;
    fd.carried_turn_rad = deg2rad(k2.deg);
    robot.sips = id, robot.t_ns = out.stamp.t_ns;
    const pipeline::MatchResult m = p.parts.matcher->match(out, robot);
    ASSERT_EQ(m.valid, k2.valid);
    EXPECT_EQ(m.carried, k2.carried);
    if (m.valid) {
      EXPECT_LT(m.goal_in_robot.translation().norm(), 0.1) << "the same view: the goal where it was";
    }
  }
}

}  // namespace
}  // namespace mrnav::pathways
