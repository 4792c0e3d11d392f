// The bounds on the simulator: lab-6m, the arc trajectory at 320x240, bases learned from a
// straight render of the same room; per pair the rotation and translation-direction errors against the
// rendered poses, and the fused depth after 30 pairs against the rendered depth; for the flow fit also
// with the fallback prior alone.
#include <fmt/core.h>
#include <gtest/gtest.h>

#include "mrnav/core/stats.hpp"
#include "mrnav/ego/pipeline.hpp"
#include "mrnav/ego/sequence.hpp"
#include "mrnav/sim/sequence.hpp"
#include "test_support.hpp"

using namespace mrnav;
using namespace mrnav::ego;
namespace fs = std::filesystem;

namespace {

struct Rendered {
  fs::path arc, straight;
};

const Rendered& renders() {
  static const Rendered r = [] {
    const fs::path dir = test::scratch_dir();  // per test, so parallel test processes do not share it
    const sim::Scenario scenario = sim::load_scenario(fs::path(MRNAV_SOURCE_DIR) / "config" / "scenarios" / "lab-6m.toml");
    sim::SequenceOptions o;
    o.flow_pictures = false;
    o.frames = 32;
    o.trajectory.kind = sim::TrajectoryKind::Arc;
    sim::render_sequence(scenario, o, dir / "arc");
    o.frames = 24;
    o.trajectory.kind = sim::TrajectoryKind::Straight;
    sim::render_sequence(scenario, o, dir / "straight");
    return Rendered{dir / "arc", dir / "straight"};
  }();
  return r;
}

Bases learned_bases() {
  const Sequence straight = read_sequence(renders().straight, std::nullopt);
  BasisLearner learner(straight.camera().intrinsics);
  for (int i = 0; i + 1 < straight.frames(); ++i) learner.add_pair(straight.flow(i), straight.motion(i));
  return learner.finish(prior_bases(straight.camera().intrinsics, straight.camera().mount), LearnParams{});
}

struct Case {
  MotionMethod method;
  bool learned;  // bases learned from the straight render, else the fallback prior (floor + 3 m wall)
};

class SimSequence : public test::GpuTest, public testing::WithParamInterface<Case> {};

TEST_P(SimSequence, Lab6mArcMeetsTheBounds) {
  const MotionMethod method = GetParam().method;
  const Sequence arc = read_sequence(renders().arc, std::nullopt);
  ASSERT_EQ(arc.camera().intrinsics.width, 320);
  const vision::ImageOps ops(ctx());
  PipelineParams p;
  p.method = method;
  const Bases bases = GetParam().learned ? learned_bases() : prior_bases(arc.camera().intrinsics, arc.camera().mount);
  EgoPipeline pipe(ctx(), ops, arc.camera(), bases, p);
  std::vector<double> rot, dir;
  std::optional<DepthError> depth;
  for (int i = 0; i < arc.frames(); ++i) {
    PairExtras ex;
    std::optional<FlowField> f;
    if (i > 0) {
      f = arc.flow(i - 1);
      ex.flow = &*f;
      ex.distance = arc.odometry_distance(i - 1);
    }
    auto r = pipe.push(arc.frame(i), ex);
    ASSERT_TRUE(r) << r.error().what;
    if (!*r) continue;
    const EgoEstimate& e = (*r)->used();
    const Motion truth = arc.motion(i - 1);
    rot.push_back(rotation_error_deg(e.motion.rotation, truth.rotation));
    dir.push_back(direction_error_deg(e.motion.translation, truth.translation));
    if (i == 31) depth = depth_error(pipe.depth().fused_depth(), subsample(arc.depth(i - 1), pipe.depth_stride()), false);  // after 30 pairs
  }
  const double rot_med = stats::median(rot), dir_med = stats::median(dir);
  EXPECT_LT(rot_med, 0.05);
  EXPECT_LT(dir_med, 2.0);
  ASSERT_TRUE(depth);
  EXPECT_LT(depth->abs_rel, 0.10);
  EXPECT_GE(depth->within_125, 0.60);
  EXPECT_GT(depth->coverage, 0.2);
  RecordProperty("rotation_median_deg", std::to_string(rot_med));
  RecordProperty("direction_median_deg", std::to_string(dir_med));
  RecordProperty("depth_abs_rel", std::to_string(depth->abs_rel));
  RecordProperty("depth_within_1_25", std::to_string(depth->within_125));
  std::printf("%s %s: rotation median %.4f deg, direction median %.3f deg, depth AbsRel %.4f, within 1.25 %.3f, "
              "coverage %.3f\n",
              to_string(method), GetParam().learned ? "learned" : "prior", rot_med, dir_med, depth->abs_rel, depth->within_125, depth->coverage);
}

// The gradient estimate needs learned bases; the flow fit, refined by the epipolar constraint, does not.
INSTANTIATE_TEST_SUITE_P(Methods, SimSequence,
                         testing::Values(Case{MotionMethod::Gradients, true}, Case{MotionMethod::Flow, true},
                                         Case{MotionMethod::Flow, false}),
                         [](const auto& param_info) {
                           return std::string(to_string(param_info.param.method)) +
                                  (param_info.param.learned ? "_learned" : "_prior");
                         });

}  // namespace
