// The robust two-view estimator (two_view.hpp): on synthetic correspondences with noise and outliers
// (exact answer known), and its degenerate cases on rendered sequences of the simulator (lab-6m, the
// exact rendered flow): a forward drive (a direction, no flag), a turn of the camera about its own centre
// (pure rotation) and standing still.
#include <fstream>
#include <random>

#include <fmt/core.h>
#include <fmt/ranges.h>
#include <gtest/gtest.h>

#include "mrnav/ego/pipeline.hpp"
#include "mrnav/ego/sequence.hpp"
#include "mrnav/ego/two_view.hpp"
#include "mrnav/sim/sequence.hpp"
#include "mrnav/vision/tvl1.hpp"
#include "synthetic.hpp"
#include "test_support.hpp"

using namespace mrnav;
using namespace mrnav::ego;
namespace fs = std::filesystem;

namespace {

// Points 2-10 m in front of A, seen in B after `m` (x_A = R x_B + t), with pixel noise and a share of
// outliers moved anywhere within 30 pixels.
Correspondences synthetic(const Motion& m, int n, double noise_px, double outliers, double f, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> ux(-0.5, 0.5), uz(2.0, 10.0), u01(0.0, 1.0), uo(-30.0, 30.0);
  std::normal_distribution<double> noise(0.0, noise_px / f);
  const Eigen::Matrix3d r = m.rotation_matrix();
  Correspondences c;
  while (int(c.size()) < n) {
    const Eigen::Vector3d xa = Eigen::Vector3d(ux(rng), 0.75 * ux(rng), 1.0) * uz(rng);
    const Eigen::Vector3d xb = r.transpose() * (xa - m.translation);
    if (xb.z() < 0.5) continue;
    Eigen::Vector2d a = xa.head<2>() / xa.z(), b = xb.head<2>() / xb.z();
    a += Eigen::Vector2d(noise(rng), noise(rng));
    b += Eigen::Vector2d(noise(rng), noise(rng));
    if (u01(rng) < outliers) b += Eigen::Vector2d(uo(rng), uo(rng)) / f;
    c.a.push_back(a), c.b.push_back(b);
  }
  return c;
}

TEST(TwoView, SampsonErrorIsZeroOnTheEpipolarGeometry) {
  Motion m{Eigen::Vector3d(0.01, -0.03, 0.02), Eigen::Vector3d(0.2, 0.05, 1.0)};
  const Correspondences c = synthetic(m, 50, 0.0, 0.0, 500.0, 3);
  for (size_t i = 0; i < c.size(); ++i) EXPECT_LT(std::abs(sampson_error(c.a[i], c.b[i], m)), 1e-12);
  // And not under another motion.
  Motion other = m;
  other.rotation.z() += 0.01;
  double worst = 0;
  for (size_t i = 0; i < c.size(); ++i) worst = std::max(worst, std::abs(sampson_error(c.a[i], c.b[i], other)));
  EXPECT_GT(worst * 500.0, 0.5);  // pixels
}

TEST(TwoView, SampsonJacobianMatchesCentralDifferences) {
  const Motion m{Eigen::Vector3d(0.02, -0.05, 0.01), Eigen::Vector3d(0.3, -0.1, 1.0).normalized()};
  // Noisy correspondences: the derivative where the residuals are not zero.
  const Correspondences c = synthetic(m, 200, 2.0, 0.1, 500.0, 11);
  const Eigen::MatrixXd j = sampson_jacobian(c, m);
  ASSERT_EQ(j.rows(), Eigen::Index(c.size()));
  ASSERT_EQ(j.cols(), 5);
  constexpr double h = 1e-6;
  double worst = 0, largest = 0;
  for (int k = 0; k < 5; ++k) {
    Eigen::Matrix<double, 5, 1> d = Eigen::Matrix<double, 5, 1>::Zero();
    d(k) = h;
    const Motion plus = retract_two_view(m, d);
    d(k) = -h;
    const Motion minus = retract_two_view(m, d);
    for (size_t i = 0; i < c.size(); ++i) {
      const double numeric = (sampson_error(c.a[i], c.b[i], plus) - sampson_error(c.a[i], c.b[i], minus)) / (2 * h);
      worst = std::max(worst, std::abs(numeric - j(Eigen::Index(i), k)));
      largest = std::max(largest, std::abs(numeric));
    }
  }
  EXPECT_GT(largest, 0.1);  // the derivatives are not all zero
  EXPECT_LT(worst, 1e-6 * largest);
}

const Motion kForward{Eigen::Vector3d(0.004, -0.035, 0.01), Eigen::Vector3d(0.3, -0.05, 1.0).normalized() * 0.3};

TEST(TwoView, CovarianceMatchesTheErrorsUnderGaussianNoise) {
  const double f = 500.0;
  for (uint64_t seed : {1, 2, 3}) {
    const TwoViewEstimate e = estimate_two_view(synthetic(kForward, 4000, 0.3, 0.0, f, seed), f);
    ASSERT_TRUE(e.has_direction()) << fmt::format("{}", fmt::join(e.flag_names(), " "));
    EXPECT_EQ(e.flags, 0u) << fmt::format("{}", fmt::join(e.flag_names(), " "));
    // The scale of the Sampson error is the noise's (0.3 px per coordinate), not far off it.
    EXPECT_GT(e.sigma_px, 0.2);
    EXPECT_LT(e.sigma_px, 0.5);
    EXPECT_GT(e.rotation_sigma_deg, 0.0);
    EXPECT_LT(rotation_error_deg(e.motion.rotation, kForward.rotation), 4 * e.rotation_sigma_deg);
    EXPECT_LT(direction_error_deg(e.motion.translation, kForward.translation), 4 * e.direction_sigma_deg);
  }
}

TEST(TwoView, RecoversTheMotionWithNoiseAndOutliers) {
  const double f = 500.0;
  for (uint64_t seed : {5, 6, 7}) {
    // A fifth of the correspondences anywhere within 30 pixels of where they belong.
    const TwoViewEstimate e = estimate_two_view(synthetic(kForward, 4000, 0.3, 0.2, f, seed), f);
    ASSERT_TRUE(e.has_direction()) << fmt::format("{}", fmt::join(e.flag_names(), " "));
    const double rot = rotation_error_deg(e.motion.rotation, kForward.rotation);
    const double dir = direction_error_deg(e.motion.translation, kForward.translation);
    EXPECT_LT(rot, 0.04);
    EXPECT_LT(dir, 0.6);
    // The robust scale is the inliers' noise, not the outliers'.
    EXPECT_LT(e.sigma_px, 0.7);
    EXPECT_GT(e.inlier_share, 0.6);
    // The refinement over every correspondence improves on its five-point initialiser.
    EXPECT_LT(rot, rotation_error_deg(e.initial.rotation, kForward.rotation));
  }
}

TEST(TwoView, PureRotationIsFlaggedAndItsRotationKept) {
  const double f = 500.0;
  Motion m{Eigen::Vector3d(0.01, 0.03, -0.005), Eigen::Vector3d::Zero()};
  const TwoViewEstimate e = estimate_two_view(synthetic(m, 2000, 0.2, 0.1, f, 11), f);
  EXPECT_TRUE(e.flags & kTwoViewPureRotation) << fmt::format("{}", fmt::join(e.flag_names(), " "));
  EXPECT_FALSE(e.flags & kTwoViewStill);
  EXPECT_FALSE(e.has_direction());
  EXPECT_LT(rotation_error_deg(e.motion.rotation, m.rotation), 0.02);
}

TEST(TwoView, TooFewCorrespondencesAreFlagged) {
  Motion m{Eigen::Vector3d(0.0, 0.01, 0.0), Eigen::Vector3d(0, 0, 1)};
  const TwoViewEstimate e = estimate_two_view(synthetic(m, 10, 0.0, 0.0, 500.0, 1), 500.0);
  EXPECT_TRUE(e.flags & kTwoViewFewPoints);
  EXPECT_FALSE(e.ok());
}

// ---- rendered sequences ---------------------------------------------------------------------------

// Three frames of lab-6m at 160x120 along robot poses from a trajectory file.
fs::path render(const std::string& name, const std::vector<Pose2>& robot) {
  const fs::path dir = test::scratch_dir() / name;
  fs::create_directories(dir);
  const sim::Scenario scenario =
      sim::load_scenario(fs::path(MRNAV_SOURCE_DIR) / "config" / "scenarios" / "lab-6m.toml");
  std::ofstream traj(dir / "trajectory.txt");
  for (size_t i = 0; i < robot.size(); ++i)
    traj << fmt::format("{} {} {} {}\n", double(i) / 30.0, robot[i].x, robot[i].y, robot[i].theta);
  traj.close();
  sim::SequenceOptions o;
  o.flow_pictures = false;
  o.frames = int(robot.size());
  o.width = 160, o.height = 120;
  o.trajectory.kind = sim::TrajectoryKind::File;
  o.trajectory.file = dir / "trajectory.txt";
  sim::render_sequence(scenario, o, dir / "seq");
  return dir / "seq";
}

// The robot poses that turn the camera (mounted `forward` ahead of the robot's centre) about its own
// optical centre by `rate` radians a frame: no translation of the camera at all.
std::vector<Pose2> turn_on_the_spot(double forward, double rate, int frames) {
  std::vector<Pose2> p;
  for (int i = 0; i < frames; ++i) {
    const double th = rate * i;
    p.push_back({forward - forward * std::cos(th), -forward * std::sin(th), th});
  }
  return p;
}

struct Rendered {
  TwoViewEstimate estimate;
  Motion truth;
};
std::vector<Rendered> estimate_rendered(const fs::path& dir) {
  const Sequence seq = read_sequence(dir, std::nullopt);
  std::vector<Rendered> out;
  for (int i = 0; i + 1 < seq.frames(); ++i)
    out.push_back({estimate_two_view(seq.flow(i), seq.camera().intrinsics, TwoViewParams{.grid_step = 2}),
                   seq.motion(i)});
  return out;
}

TEST(TwoViewRendered, ForwardDriveHasADirection) {
  const fs::path dir = render("forward", {{0, 0, 0}, {0.05, 0, 0.005}, {0.10, 0, 0.01}});
  for (const auto& [e, truth] : estimate_rendered(dir)) {
    EXPECT_EQ(e.flags & (kTwoViewPureRotation | kTwoViewStill | kTwoViewFewPoints | kTwoViewNoInit), 0u)
        << fmt::format("{}", fmt::join(e.flag_names(), " "));
    EXPECT_LT(rotation_error_deg(e.motion.rotation, truth.rotation), 0.05);
    EXPECT_LT(direction_error_deg(e.motion.translation, truth.translation), 3.0);
  }
}

// The pipeline with method TwoView: the two-view estimate drives it, scaled by odometry, and the depth
// stage measures from it.
class TwoViewPipeline : public test::GpuTest {};

TEST_F(TwoViewPipeline, DrivesTheDepthStageWithOdometryScale) {
  const fs::path dir = render("pipeline", {{0, 0, 0}, {0.05, 0, 0.005}, {0.10, 0, 0.01}});
  const Sequence seq = read_sequence(dir, std::nullopt);
  const vision::ImageOps ops(ctx());
  PipelineParams p;
  p.method = MotionMethod::TwoView;
  p.estimate_both = false;
  p.two_view.grid_step = 2;
  EgoPipeline pipe(ctx(), ops, seq.camera(), prior_bases(seq.camera().intrinsics, seq.camera().mount), p);
  ASSERT_TRUE(pipe.push(seq.frame(0)));
  const FlowField f = seq.flow(0);
  PairExtras ex;
  ex.flow = &f;
  ex.distance = seq.motion(0).translation.norm();
  auto r = pipe.push(seq.frame(1), ex);
  ASSERT_TRUE(r) << r.error().what;
  ASSERT_TRUE(*r);
  const PairResult& res = **r;
  EXPECT_EQ(res.method, MotionMethod::TwoView);
  ASSERT_TRUE(res.two_view && res.two_view_detail);
  EXPECT_EQ(&res.used(), &*res.two_view);
  EXPECT_EQ(res.scale, ScaleSource::Odometry);
  EXPECT_NEAR(res.motion.translation.norm(), *ex.distance, 1e-9);
  EXPECT_LT((res.motion.translation - seq.motion(0).translation).norm(), 0.05 * *ex.distance);
  EXPECT_TRUE(res.depth_updated);
}

TEST(TwoViewRendered, TurningAboutTheCameraCentreIsPureRotation) {
  const sim::Scenario scenario =
      sim::load_scenario(fs::path(MRNAV_SOURCE_DIR) / "config" / "scenarios" / "lab-6m.toml");
  const fs::path dir = render("turn", turn_on_the_spot(scenario.camera.mount.forward, deg2rad(1.5), 3));
  for (const auto& [e, truth] : estimate_rendered(dir)) {
    ASSERT_LT(truth.translation.norm(), 1e-6);
    EXPECT_TRUE(e.flags & kTwoViewPureRotation) << fmt::format("{}", fmt::join(e.flag_names(), " "));
    EXPECT_FALSE(e.flags & kTwoViewStill);
    EXPECT_LT(rotation_error_deg(e.motion.rotation, truth.rotation), 0.05);
    // The pipeline then takes no translation direction (and measures no depth from it).
    EXPECT_TRUE(to_ego_estimate(e).flags & kFlagNoTranslation);
  }
}

TEST(TwoViewRendered, StandingStillIsFlagged) {
  const fs::path dir = render("still", {{0.3, 0.1, 0.2}, {0.3, 0.1, 0.2}, {0.3, 0.1, 0.2}});
  for (const auto& [e, truth] : estimate_rendered(dir)) {
    EXPECT_TRUE(e.flags & kTwoViewStill) << fmt::format("{}", fmt::join(e.flag_names(), " "));
    EXPECT_TRUE(e.flags & kTwoViewPureRotation);
    EXPECT_LT(rad2deg(e.motion.rotation.norm()), 0.01);
  }
}

// The pre-warp (two_view.hpp two_view_flows) on the synthetic room (tests/ego/synthetic.hpp), exact images
// and flow: the camera at A, and at B turned about its own centre by `turn` (yaw, pitch, roll in degrees)
// after moving `forward` metres along its axis.
struct TurnPair {
  Intrinsics k;
  ImageF a, b;
  FlowField flow;  // exact A -> B
  Motion truth;
};
TurnPair turn_pair(int w, int h, const Eigen::Vector3d& turn_deg, double forward) {
  TurnPair p;
  p.k = test::test_camera(w, h);
  const test::SyntheticScene scene;
  const Eigen::Isometry3d t_wa = test::camera_pose(1.0, 0.3, deg2rad(5), 1.0, deg2rad(5));
  Eigen::Isometry3d t_ab = Eigen::Isometry3d::Identity();
  t_ab.linear() = rotation_from_vector(Eigen::Vector3d(deg2rad(turn_deg.y()), deg2rad(turn_deg.x()), deg2rad(turn_deg.z())));
  t_ab.translation() = Eigen::Vector3d(0, 0, forward);
  const Eigen::Isometry3d t_wb = t_wa * t_ab;
  p.a = scene.render(p.k, t_wa);
  p.b = scene.render(p.k, t_wb);
  p.flow = scene.flow(p.k, t_wa, t_wb);
  p.truth = Motion::between(t_wa, t_wb);
  return p;
}

// Without translation the composed flow of a zero residual through the rotation's pre-warp is the exact
// flow, and B warped by it is A: the convention of h (pixels of A to pixels of B) and of the composition.
TEST(TwoViewPrewarp, RotationPrewarpIsTheExactFlowOfARotation) {
  const TurnPair p = turn_pair(160, 120, {12, -4, 3}, 0.0);
  TwoViewEstimate e;
  e.motion = p.truth;
  const Eigen::Matrix3d h = prewarp_homography(Prewarp::Rotation, e, {}, p.k);
  const FlowField composed = compose_prewarp(FlowField(160, 120, 0.0f), h, 160, 120);
  double worst = 0, diff_warped = 0, diff_plain = 0;
  int known = 0;
  const ImageF warped = warp_homography(p.b, h, p.a);
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) {
      if (!flow_known(p.flow.u(x, y), p.flow.v(x, y))) continue;
      ASSERT_TRUE(flow_known(composed.u(x, y), composed.v(x, y))) << x << "," << y;
      worst = std::max({worst, double(std::abs(composed.u(x, y) - p.flow.u(x, y))),
                        double(std::abs(composed.v(x, y) - p.flow.v(x, y)))});
      diff_warped += std::abs(warped(x, y) - p.a(x, y)), diff_plain += std::abs(p.b(x, y) - p.a(x, y));
      ++known;
    }
  ASSERT_GT(known, 160 * 120 / 2);
  EXPECT_LT(worst, 1e-3);  // pixels
  // Bilinear resampling of the rendered texture against rendering it: a grey level or two.
  EXPECT_LT(diff_warped / known, 2.0);
  EXPECT_GT(diff_plain / known, 10 * diff_warped / known);
  // Where h x leaves B the composed flow is unknown (the warped image there is A's own pixel).
  int unknown = 0;
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) unknown += !flow_known(composed.u(x, y), composed.v(x, y));
  EXPECT_GT(unknown, 0);
}

class TwoViewPrewarpFlow : public test::GpuTest {};

// A large turn with a forward step (12 degrees of yaw, 4 of pitch, 3 of roll, 0.15 m): TV-L1 of the plain
// pair keeps under 5% of the grid through the forward-backward check and the estimate is degrees off.
// Through the pre-warp of that first estimate (either kind) the residual flow is small and the rotation
// comes out at the precision of a small motion. (At 14 degrees of yaw the first estimate is off by as
// much as the turn and the pre-warp cannot help: docs/egomotion.md.)
TEST_F(TwoViewPrewarpFlow, LargeTurnIsRecoveredThroughThePrewarp) {
  const TurnPair p = turn_pair(320, 240, {12, 4, 3}, 0.15);
  vision::TvL1Pair tvl1(ctx(), 320, 240, vision::TvL1Params::preset("quality"));
  const FlowFunction flow = [&](const ImageF& x, const ImageF& y) { return tvl1.run(x, y).flow; };
  TwoViewParams tp;
  const FlowField forward = flow(p.a, p.b), backward = flow(p.b, p.a);
  const Correspondences plain_c = flow_correspondences(forward, p.k, tp, &backward);
  const TwoViewEstimate plain = estimate_two_view(plain_c, p.k.fx, tp);
  const double plain_err = rotation_error_deg(plain.motion.rotation, p.truth.rotation);
  std::printf("plain: %zu points, rotation error %.4f deg\n", plain_c.size(), plain_err);
  EXPECT_LT(plain_c.size(), 80 * 60 / 20);  // the 4 px grid: what the pre-warp is for
  EXPECT_GT(plain_err, 1.0);
  for (const Prewarp kind : {Prewarp::Rotation, Prewarp::Homography}) {
    tp.prewarp = kind;
    const TwoViewFlows f = two_view_flows(p.a, p.b, p.k, tp, flow, forward, backward);
    EXPECT_EQ(f.flow_runs, 2);
    const Correspondences c = flow_correspondences(f.forward, p.k, tp, &f.backward);
    const TwoViewEstimate e = estimate_two_view(c, p.k.fx, tp);
    const double err = rotation_error_deg(e.motion.rotation, p.truth.rotation);
    const double dir = direction_error_deg(e.motion.translation, p.truth.translation);
    std::printf("pre-warp %d: %zu points, rotation error %.4f deg, direction error %.2f deg\n", int(kind), c.size(),
                err, dir);
    EXPECT_GT(c.size(), 10 * plain_c.size());
    EXPECT_LT(err, 0.1);
    EXPECT_LT(dir, 3.0);
  }
}

}  // namespace
namespace {

// The nearly planar views below: the far wall of the synthetic room with a small box in front of it, and
// six camera steps A -> B of 1.4 degrees of rotation and 4 cm of translation in random directions.
test::SyntheticScene nearly_planar_scene() {
  test::SyntheticScene scene;
  scene.boxes.push_back({Eigen::Vector3d(5.7, -0.15, 0.9), Eigen::Vector3d(5.9, 0.15, 1.2), 9});
  return scene;
}
struct PlanarStep {
  Eigen::Isometry3d t_wa, t_ab;
};
std::vector<PlanarStep> nearly_planar_steps() {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> nz(0.0, 1.0);
  std::vector<PlanarStep> steps;
  for (int trial = 0; trial < 6; ++trial) {
    PlanarStep st{test::camera_pose(4.8, 0.1 * trial - 0.25, deg2rad(3 * trial - 8), 1.2, deg2rad(2)),
                  Eigen::Isometry3d::Identity()};
    st.t_ab.linear() = rotation_from_vector(Eigen::Vector3d(nz(rng), nz(rng), nz(rng)).normalized() * deg2rad(1.4));
    st.t_ab.translation() = Eigen::Vector3d(nz(rng), nz(rng), nz(rng)).normalized() * 0.04;
    steps.push_back(st);
  }
  return steps;
}

// A nearly planar view: the far wall of the synthetic room from 1.2 m (it fills the view) with a small box
// 0.1-0.3 m in front of it, 1.4 degrees of rotation and 4 cm of translation in random directions (the
// geometry of the TUM fr1/desk pair). The homography pre-warp leaves the box's parallax as the residual
// flow. Six pairs with TV-L1 flow; the plain flow gives 0.005-0.017 degrees and, on one pair, the
// planar ambiguity's other solution (1.2 degrees, 40 degrees of direction).
TEST_F(TwoViewPrewarpFlow, NearlyPlanarViewThroughTheHomographyPrewarp) {
  const test::SyntheticScene scene = nearly_planar_scene();
  const std::vector<PlanarStep> steps = nearly_planar_steps();
  const Intrinsics k = test::test_camera(320, 240);
  vision::TvL1Pair tvl1(ctx(), 320, 240, vision::TvL1Params::preset("quality"));
  const FlowFunction flow = [&](const ImageF& x, const ImageF& y) { return tvl1.run(x, y).flow; };
  std::vector<double> errors;
  for (int trial = 0; trial < 6; ++trial) {
    const Eigen::Isometry3d& t_wa = steps[trial].t_wa;
    const Eigen::Isometry3d& t_ab = steps[trial].t_ab;
    const Eigen::Isometry3d t_wb = t_wa * t_ab;
    const Motion truth = Motion::between(t_wa, t_wb);
    const ImageF a = scene.render(k, t_wa), b = scene.render(k, t_wb);
    TwoViewParams p;
    p.prewarp = Prewarp::Homography;
    const TwoViewFlows f = two_view_flows(a, b, k, p, flow, flow(a, b), flow(b, a));
    const TwoViewEstimate e = estimate_two_view(f.forward, k, p, &f.backward);
    EXPECT_TRUE(e.flags & kTwoViewPlanar) << "the view is meant to be nearly planar";
    errors.push_back(rotation_error_deg(e.motion.rotation, truth.rotation));
    const double dir = direction_error_deg(e.motion.translation, truth.translation);
    std::printf("pair %d: rotation error %.4f deg, direction error %.2f deg\n", trial, errors.back(), dir);
    EXPECT_LT(errors.back(), 0.05);
    EXPECT_LT(dir, 1.0);
  }
}

}  // namespace
namespace {

// The TUM fr1 lens (docs/egomotion.md: the fr1/desk intrinsics, strong radial distortion) at 320 x 240.
Intrinsics fr1_camera_320() {
  Intrinsics k;
  k.width = 640, k.height = 480;
  k.fx = 517.3, k.fy = 516.5, k.cx = 318.6, k.cy = 255.3;
  k = k.scaled(320, 240);
  k.distortion = {0.2624, -0.9531, -0.0054, 0.0026, 1.1633};
  return k;
}

// The image a distorted camera `k` sees, from the pinhole render of the same K: each pixel's undistorted
// ray, looked up (bilinearly) in the pinhole image.
ImageF distort_render(const ImageF& pinhole, const Intrinsics& k) {
  const CameraModel cam(k);
  ImageF out(pinhole.width(), pinhole.height());
  for (int y = 0; y < out.height(); ++y)
    for (int x = 0; x < out.width(); ++x) {
      const Eigen::Vector2d n = *cam.normalized(x, y);
      const double px = std::clamp(k.fx * n.x() + k.cx, 0.0, pinhole.width() - 1.001);
      const double py = std::clamp(k.fy * n.y() + k.cy, 0.0, pinhole.height() - 1.001);
      const int x0 = int(px), y0 = int(py);
      const double fx = px - x0, fy = py - y0;
      out(x, y) = float((1 - fy) * ((1 - fx) * pinhole(x0, y0) + fx * pinhole(x0 + 1, y0)) +
                        fy * ((1 - fx) * pinhole(x0, y0 + 1) + fx * pinhole(x0 + 1, y0 + 1)));
    }
  return out;
}

struct DistortedPair {
  Intrinsics k, pinhole;
  ImageF a, b;
  Motion truth;
};

DistortedPair distorted_turn_pair(const Eigen::Vector3d& turn_deg, double forward) {
  DistortedPair p;
  p.k = fr1_camera_320();
  p.pinhole = p.k;
  p.pinhole.distortion = {};
  const test::SyntheticScene scene;
  const Eigen::Isometry3d t_wa = test::camera_pose(1.0, 0.3, deg2rad(5), 1.0, deg2rad(5));
  Eigen::Isometry3d t_ab = Eigen::Isometry3d::Identity();
  t_ab.linear() = rotation_from_vector(Eigen::Vector3d(deg2rad(turn_deg.y()), deg2rad(turn_deg.x()), deg2rad(turn_deg.z())));
  t_ab.translation() = Eigen::Vector3d(0, 0, forward);
  const Eigen::Isometry3d t_wb = t_wa * t_ab;
  p.a = distort_render(scene.render(p.pinhole, t_wa), p.k);
  p.b = distort_render(scene.render(p.pinhole, t_wb), p.k);
  p.truth = Motion::between(t_wa, t_wb);
  return p;
}

// Mean absolute grey difference of A and B warped by h (with the lens `k` or, default, the pinhole map)
// where the map lands inside B.
double warp_residual(const ImageF& a, const ImageF& b, const Eigen::Matrix3d& h, const Intrinsics& k = {}) {
  const ImageF warped = warp_homography(b, h, a, k);
  const FlowField inside = compose_prewarp(FlowField(a.width(), a.height(), 0.0f), h, b.width(), b.height(), k);
  double sum = 0;
  int used = 0;
  for (int y = 0; y < a.height(); ++y)
    for (int x = 0; x < a.width(); ++x)
      if (flow_known(inside.u(x, y), inside.v(x, y))) sum += std::abs(warped(x, y) - a(x, y)), ++used;
  EXPECT_GT(used, a.width() * a.height() / 2);
  return sum / std::max(used, 1);
}

// With lens distortion the pre-warp of a rotation must go through the lens model: B warped by the true
// rotation's map (undistort, K R^T K^-1, distort) is A up to resampling, while the same homography on
// the distorted pixels (the pinhole map) leaves a residual many times larger.
TEST(TwoViewPrewarp, DistortedRotationPrewarpGoesThroughTheLensModel) {
  const DistortedPair p = distorted_turn_pair({10, -3, 2}, 0.0);
  TwoViewEstimate e;
  e.motion = p.truth;
  const Eigen::Matrix3d h = prewarp_homography(Prewarp::Rotation, e, {}, p.k);
  const double lens = warp_residual(p.a, p.b, h, p.k), pinhole = warp_residual(p.a, p.b, h);
  std::printf("mean |B' - A|: through the lens model %.2f, pinhole map %.2f grey levels\n", lens, pinhole);
  EXPECT_LT(lens, 2.0);
  EXPECT_GT(pinhole, 3 * lens);
  // The composed flow of a zero residual lands where the lens model puts the rotated ray.
  const FlowField composed = compose_prewarp(FlowField(320, 240, 0.0f), h, 320, 240, p.k);
  const CameraModel cam(p.k);
  const Eigen::Matrix3d r_ba = p.truth.rotation_matrix().transpose();
  double worst = 0;
  int known = 0;
  for (int y = 0; y < 240; y += 7)
    for (int x = 0; x < 320; x += 7) {
      if (!flow_known(composed.u(x, y), composed.v(x, y))) continue;
      const Eigen::Vector3d ray = r_ba * cam.normalized(x, y)->homogeneous();
      const Eigen::Vector2d q = cam.pixel(ray.head<2>() / ray.z());
      worst = std::max(worst, (q - Eigen::Vector2d(x + composed.u(x, y), y + composed.v(x, y))).norm());
      ++known;
    }
  EXPECT_GT(known, 46 * 35 / 2);
  EXPECT_LT(worst, 1e-3);
}

// A large turn (10 degrees of yaw, 3 of pitch, 2 of roll, 0.15 m) seen through the fr1 lens: the pre-warp
// through the lens model recovers it as on the pinhole camera (plain 573 points and 0.22 degrees, either
// pre-warp about 3200 points and 0.02 degrees). The pinhole map on the distorted pixels (the pre-warp
// before it went through the lens model) is printed beside it: it does as well, because the composition
// is exact for whatever map warped B and TV-L1 follows the lens's share of the motion
// (docs/egomotion.md, "Pre-warp: what it changes").
TEST_F(TwoViewPrewarpFlow, DistortedLargeTurnThroughThePrewarp) {
  const DistortedPair p = distorted_turn_pair({10, 3, 2}, 0.15);
  vision::TvL1Pair tvl1(ctx(), 320, 240, vision::TvL1Params::preset("quality"));
  const FlowFunction flow = [&](const ImageF& x, const ImageF& y) { return tvl1.run(x, y).flow; };
  TwoViewParams tp;
  const FlowField forward = flow(p.a, p.b), backward = flow(p.b, p.a);
  const Correspondences plain_c = flow_correspondences(forward, p.k, tp, &backward);
  const TwoViewEstimate plain = estimate_two_view(plain_c, p.k.fx, tp);
  std::printf("plain: %zu points, rotation error %.4f deg\n", plain_c.size(),
              rotation_error_deg(plain.motion.rotation, p.truth.rotation));
  for (const Prewarp kind : {Prewarp::Rotation, Prewarp::Homography}) {
    tp.prewarp = kind;
    const TwoViewFlows f = two_view_flows(p.a, p.b, p.k, tp, flow, forward, backward);
    const Correspondences c = flow_correspondences(f.forward, p.k, tp, &f.backward);
    const TwoViewEstimate e = estimate_two_view(c, p.k.fx, tp);
    const double err = rotation_error_deg(e.motion.rotation, p.truth.rotation);
    // The same first estimate's homography as a pinhole map on the distorted pixels.
    const Eigen::Matrix3d h = f.homography, hinv = h.inverse();
    const FlowField fw = compose_prewarp(flow(p.a, warp_homography(p.b, h, p.a)), h, 320, 240);
    const FlowField bw = compose_prewarp(flow(p.b, warp_homography(p.a, hinv, p.b)), hinv, 320, 240);
    const Correspondences pc = flow_correspondences(fw, p.k, tp, &bw);
    const TwoViewEstimate pe = estimate_two_view(pc, p.k.fx, tp);
    const double pinhole_err = rotation_error_deg(pe.motion.rotation, p.truth.rotation);
    std::printf("pre-warp %d: through the lens %zu points, %.4f deg; pinhole map %zu points, %.4f deg\n", int(kind),
                c.size(), err, pc.size(), pinhole_err);
    EXPECT_GT(c.size(), 5 * plain_c.size());
    EXPECT_LT(err, 0.1);
  }
}

// NearlyPlanarViewThroughTheHomographyPrewarp seen through the fr1 lens (the fr1/desk geometry with its
// distortion): the plain flow (0.008-0.018 degrees), the pre-warp through the lens model (0.002-0.025) and
// the pinhole map on the distorted pixels (0.003-0.022), on the same six pairs. Neither map reproduces the
// real pair's loss with the pre-warp, so the lens is not its cause.
TEST_F(TwoViewPrewarpFlow, DistortedNearlyPlanarViewThroughTheHomographyPrewarp) {
  const test::SyntheticScene scene = nearly_planar_scene();
  const std::vector<PlanarStep> steps = nearly_planar_steps();
  const Intrinsics k = fr1_camera_320();
  Intrinsics pinhole = k;
  pinhole.distortion = {};
  vision::TvL1Pair tvl1(ctx(), 320, 240, vision::TvL1Params::preset("quality"));
  const FlowFunction flow = [&](const ImageF& x, const ImageF& y) { return tvl1.run(x, y).flow; };
  for (int trial = 0; trial < 6; ++trial) {
    const Eigen::Isometry3d& t_wa = steps[trial].t_wa;
    const Eigen::Isometry3d& t_ab = steps[trial].t_ab;
    const Eigen::Isometry3d t_wb = t_wa * t_ab;
    const Motion truth = Motion::between(t_wa, t_wb);
    const ImageF a = distort_render(scene.render(pinhole, t_wa), k), b = distort_render(scene.render(pinhole, t_wb), k);
    TwoViewParams p;
    const FlowField forward = flow(a, b), backward = flow(b, a);
    const double plain = rotation_error_deg(estimate_two_view(forward, k, p, &backward).motion.rotation, truth.rotation);
    p.prewarp = Prewarp::Homography;
    const TwoViewFlows f = two_view_flows(a, b, k, p, flow, forward, backward);
    const double lens = rotation_error_deg(estimate_two_view(f.forward, k, p, &f.backward).motion.rotation, truth.rotation);
    const Eigen::Matrix3d h = f.homography, hinv = h.inverse();
    const FlowField fw = compose_prewarp(flow(a, warp_homography(b, h, a)), h, 320, 240);
    const FlowField bw = compose_prewarp(flow(b, warp_homography(a, hinv, b)), hinv, 320, 240);
    const double pinhole_map = rotation_error_deg(estimate_two_view(fw, k, p, &bw).motion.rotation, truth.rotation);
    std::printf("pair %d: rotation error plain %.4f, pre-warp through the lens %.4f, pinhole map %.4f deg\n", trial,
                plain, lens, pinhole_map);
    EXPECT_LT(lens, 0.05);
  }
}

}  // namespace
namespace {

// A frame of the distorted camera `k` ray-cast directly (2 x 2 samples a pixel), each row exposed at its
// own time: a rolling shutter whose readout takes `readout` of the frame interval, at the constant
// velocity of `t_step` a frame, from time `t0` (0 is A, 1 is B) on.
ImageF rolling_render(const test::SyntheticScene& scene, const Intrinsics& k, const Eigen::Isometry3d& t_w0,
                      const Eigen::Isometry3d& t_step, double t0, double readout) {
  const CameraModel cam(k);
  const Eigen::Vector3d w = rotation_vector(t_step.linear()), v = t_step.translation();
  ImageF img(k.width, k.height);
  for (int y = 0; y < k.height; ++y) {
    const double s = t0 + readout * y / k.height;
    Eigen::Isometry3d d = Eigen::Isometry3d::Identity();
    d.linear() = rotation_from_vector(s * w);
    d.translation() = s * v;
    const Eigen::Isometry3d t_wc = t_w0 * d;
    for (int x = 0; x < k.width; ++x) {
      double sum = 0;
      for (int sy = 0; sy < 2; ++sy)
        for (int sx = 0; sx < 2; ++sx) {
          const auto n = cam.normalized(x + 0.5 * sx - 0.25, y + 0.5 * sy - 0.25);
          const Eigen::Vector3d dir = t_wc.linear() * n->homogeneous();
          const auto hit = scene.cast(t_wc.translation(), dir, false);
          if (hit) sum += scene.texture(hit->second, t_wc.translation() + hit->first * dir);
        }
      img(x, y) = float(sum / 4);
    }
  }
  return img;
}

// The nearly planar views through the fr1 lens, ray-cast, with a global shutter and with a rolling
// shutter reading out over 0.7 of the frame interval. The plain flow stays under 0.06 degrees on all
// twelve pairs; so does the homography pre-warp, except on two global-shutter pairs where it takes
// the planar ambiguity's other solution (about 1.1 degrees, 35-40 degrees of direction, at the same
// Sampson scale): the fr1/desk pair's symptom. The pinhole map on the distorted pixels flips on one of
// the two (and on one rolling-shutter pair), so it is the planar ambiguity, not the lens. Those estimates
// carry the planar flag (docs/egomotion.md, "Pre-warp: what it changes").
TEST_F(TwoViewPrewarpFlow, DistortedNearlyPlanarViewWithARollingShutter) {
  const test::SyntheticScene scene = nearly_planar_scene();
  const std::vector<PlanarStep> steps = nearly_planar_steps();
  const Intrinsics k = fr1_camera_320();
  vision::TvL1Pair tvl1(ctx(), 320, 240, vision::TvL1Params::preset("quality"));
  const FlowFunction flow = [&](const ImageF& x, const ImageF& y) { return tvl1.run(x, y).flow; };
  int flipped = 0;
  for (const double readout : {0.0, 0.7}) {
    for (int trial = 0; trial < 6; ++trial) {
      const Eigen::Isometry3d& t_wa = steps[trial].t_wa;
      const Eigen::Isometry3d& t_ab = steps[trial].t_ab;
      // At constant velocity row y of A and row y of B are one step apart: the truth is the step.
      const Motion truth = Motion::from_pose(t_ab);
      const ImageF a = rolling_render(scene, k, t_wa, t_ab, 0.0, readout);
      const ImageF b = rolling_render(scene, k, t_wa, t_ab, 1.0, readout);
      TwoViewParams p;
      const FlowField forward = flow(a, b), backward = flow(b, a);
      const TwoViewEstimate plain = estimate_two_view(forward, k, p, &backward);
      p.prewarp = Prewarp::Homography;
      const TwoViewFlows f = two_view_flows(a, b, k, p, flow, forward, backward);
      const TwoViewEstimate warped = estimate_two_view(f.forward, k, p, &f.backward);
      const double plain_err = rotation_error_deg(plain.motion.rotation, truth.rotation);
      const double warped_err = rotation_error_deg(warped.motion.rotation, truth.rotation);
      std::printf("readout %.1f, pair %d: rotation error plain %.4f, pre-warp %.4f deg (direction %.2f, %.2f)\n",
                  readout, trial, plain_err, warped_err, direction_error_deg(plain.motion.translation, truth.translation),
                  direction_error_deg(warped.motion.translation, truth.translation));
      EXPECT_LT(plain_err, 0.1);
      if (warped_err > 0.1) {
        ++flipped;
        EXPECT_TRUE(warped.flags & kTwoViewPlanar) << "a wrong pre-warped estimate on a planar view carries the flag";
        EXPECT_LT(warped_err, 2.0) << "the planar ambiguity's other solution, not a failure of the flow";
      }
    }
  }
  EXPECT_LE(flipped, 3);
}

}  // namespace
