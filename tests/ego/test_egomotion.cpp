// Egomotion kernels against their CPU references (awkward sizes, distortion, every robust weight, real
// TUM frames), bit-repeatability of the reduction, and accuracy: the exact motion from exact flow, the
// gradient-based estimate on an analytically rendered room, robustness to a moving object, degenerate
// input, and the shared TUM fr1/desk pair against its ground truth.
#include <cmath>
#include <cstring>

#include <gtest/gtest.h>

#include "ego_test_util.hpp"
#include "mrnav/core/log.hpp"
#include "mrnav/ego/bases.hpp"
#include "mrnav/ego/egomotion.hpp"
#include "mrnav/ego/pyramid.hpp"
#include "synthetic.hpp"

using namespace mrnav;
using namespace mrnav::ego;
using test::to_gpu;

namespace {

class Ego : public test::GpuTest {
 protected:
  void SetUp() override {
    test::GpuTest::SetUp();
    if (const char* l = std::getenv("MRNAV_LOG_LEVEL")) log::set_level(l);
  }
  const vision::ImageOps& ops() {
    static auto* o = new vision::ImageOps(ctx());
    return *o;
  }
};

Intrinsics awkward_camera(int w, int h, bool distorted) {
  Intrinsics k;
  k.width = w, k.height = h;
  k.fx = 0.9 * std::max(w, 8), k.fy = 0.92 * std::max(w, 8);
  k.cx = 0.47 * (w - 1), k.cy = 0.53 * (h - 1);
  if (distorted) k.distortion = {0.2624, -0.9531, -0.0054, 0.0026, 1.1633};
  return k;
}

Motion some_motion() {
  Motion m;
  m.rotation = Eigen::Vector3d(0.004, -0.011, 0.006);
  m.translation = Eigen::Vector3d(0.012, -0.004, 0.03);
  return m;
}

ImageF basis_image(int w, int h) { return test::smooth_random_image(w, h, 99, 3.0, 0.1f, 1.2f); }

// One photometric pass on the GPU against ego::ref::photometric_sums, at awkward sizes, with and without
// distortion, for every robust weight, with ESM gradients and (every other pixel) without. Tolerance 2e-4 of each slot's natural scale: float sums of
// per-pixel products in a fixed tree (~1e-6) and float transfer coordinates (bilinear samples differ by
// < 1e-3 grey levels).
TEST_F(Ego, PhotometricPassMatchesReference) {
  for (auto [w, h] : test::kAwkwardSizes) {
    for (bool distorted : {false, true}) {
      const Intrinsics k = awkward_camera(w, h, distorted);
      Egomotion ego(ctx(), ops(), k, {{w, h, 1.0, 1.0}});
      const ImageF a = test::smooth_random_image(w, h, uint32_t(w + h), 1.5);
      const ImageF b = test::smooth_random_image(w, h, uint32_t(w + h), 1.5, 5.0f, 250.0f);
      const ImageF rho = basis_image(w, h);
      ego.set_basis(rho);
      gpu::Buffer ga = to_gpu(ctx(), a), gb = to_gpu(ctx(), b);
      const Transfer xf = Transfer::of(some_motion());
      const ref::Camera cam{CameraModel(k), &ego.normalized_map(0)};
      for (const PassSpec spec : {PassSpec{Robust::LeastSquares, 0.0, 8.0}, PassSpec{Robust::Huber, 20.0, 10.0},
                                  PassSpec{Robust::Tukey, 60.0, 13.0}, PassSpec{Robust::Tukey, 60.0, 13.0, 2, false}}) {
        SCOPED_TRACE(testing::Message() << w << "x" << h << (distorted ? " distorted" : "") << " robust "
                                        << int(spec.robust));
        ctx().submit_and_wait([&](gpu::CommandList& cmd) { ego.record_photometric(cmd, 0, ga, gb, xf, spec); });
        EXPECT_TRUE(test::sums_near(ego.read_sums(0), ref::photometric_sums(a, b, rho, cam, xf, spec), 2e-4));
      }
    }
  }
}

// The flow fit pass against ego::ref::flow_fit_sums, with some unknown flow (NaN and > 1e9).
TEST_F(Ego, FlowFitPassMatchesReference) {
  for (auto [w, h] : test::kAwkwardSizes) {
    for (bool distorted : {false, true}) {
      const Intrinsics k = awkward_camera(w, h, distorted);
      Egomotion ego(ctx(), ops(), k, {{w, h, 1.0, 1.0}});
      FlowField f(w, h);
      f.u = test::random_image(w, h, 3, -4.0f, 4.0f);
      f.v = test::random_image(w, h, 4, -4.0f, 4.0f);
      if (w * h > 4) f.u[1] = std::nanf(""), f.v[3] = 2e9f;
      const ImageF rho = basis_image(w, h);
      ego.set_basis(rho);
      gpu::Buffer gu = to_gpu(ctx(), f.u), gv = to_gpu(ctx(), f.v);
      const Transfer xf = Transfer::of(some_motion());
      const ref::Camera cam{CameraModel(k), &ego.normalized_map(0)};
      for (const PassSpec spec : {PassSpec{Robust::LeastSquares, 0.0, 0.5}, PassSpec{Robust::Huber, 1.0, 0.7},
                                  PassSpec{Robust::Tukey, 3.0, 1.1}, PassSpec{Robust::Tukey, 3.0, 1.1, 2}}) {
        SCOPED_TRACE(testing::Message() << w << "x" << h << (distorted ? " distorted" : "") << " robust "
                                        << int(spec.robust));
        ctx().submit_and_wait([&](gpu::CommandList& cmd) { ego.record_flow_fit(cmd, gu, gv, xf, spec); });
        EXPECT_TRUE(test::sums_near(ego.read_sums(0), ref::flow_fit_sums(f, rho, cam, xf, spec), 2e-4));
      }
    }
  }
}

// Real frames (TUM, with its lens distortion) through the photometric pass at the finest level.
TEST_F(Ego, PhotometricPassOnRealFramesMatchesReference) {
  auto tum = test::load_tum_pair();
  if (!tum) GTEST_FAIL() << "shared data not found: rgbd/tum-fr1-desk-a";
  const int w = tum->k.width, h = tum->k.height;
  Egomotion ego(ctx(), ops(), tum->k, {{w, h, 1.0, 1.0}});
  ImageF rho(w, h, 0.8f);
  for (size_t i = 0; i < rho.size(); ++i)
    if (tum->depth_a[i] > 0) rho[i] = 1.0f / tum->depth_a[i];
  ego.set_basis(rho);
  gpu::Buffer ga = to_gpu(ctx(), tum->a), gb = to_gpu(ctx(), tum->b);
  const Transfer xf = Transfer::of(tum->truth);
  const ref::Camera cam{CameraModel(tum->k), &ego.normalized_map(0)};
  const PassSpec spec{Robust::Huber, 15.0, 6.0};
  ctx().submit_and_wait([&](gpu::CommandList& cmd) { ego.record_photometric(cmd, 0, ga, gb, xf, spec); });
  EXPECT_TRUE(test::sums_near(ego.read_sums(0), ref::photometric_sums(tum->a, tum->b, rho, cam, xf, spec), 2e-4));
}

// The same pass twice gives bit-identical workgroup partials (fixed reduction order).
TEST_F(Ego, ReductionIsBitRepeatable) {
  const int w = 127, h = 129;
  const Intrinsics k = awkward_camera(w, h, true);
  Egomotion ego(ctx(), ops(), k, {{w, h, 1.0, 1.0}});
  ego.set_basis(basis_image(w, h));
  gpu::Buffer ga = to_gpu(ctx(), test::smooth_random_image(w, h, 5)), gb = to_gpu(ctx(), test::smooth_random_image(w, h, 6));
  std::vector<float> first;
  for (int run = 0; run < 3; ++run) {
    ctx().submit_and_wait([&](gpu::CommandList& cmd) {
      ego.record_photometric(cmd, 0, ga, gb, Transfer::of(some_motion()), PassSpec{Robust::Tukey, 40.0, 9.0});
    });
    const auto p = ego.partials();
    std::vector<float> now(p.begin(), p.begin() + ego.groups(0) * kSlots);
    if (run == 0) first = now;
    else EXPECT_EQ(std::memcmp(first.data(), now.data(), first.size() * sizeof(float)), 0) << "run " << run;
  }
}

struct RoomPair {
  Intrinsics k;
  ImageF a, b, depth_a;
  FlowField flow;
  Motion truth;
};

// A robot in the synthetic room turning while it drives forward (camera 0.4 m high, pitched 5 degrees).
RoomPair room_pair(int w, int h, double turn_deg, double forward_m, const test::SyntheticScene& scene = {}) {
  RoomPair p;
  p.k = test::test_camera(w, h);
  const double tilt = deg2rad(5);
  const auto t_wa = test::camera_pose(0.5, 0.2, deg2rad(3), 0.4, tilt, 0.1);
  const double heading = deg2rad(3 + turn_deg);
  const auto t_wb = test::camera_pose(0.5 + forward_m * std::cos(deg2rad(3 + turn_deg / 2)),
                                      0.2 + forward_m * std::sin(deg2rad(3 + turn_deg / 2)), heading, 0.4, tilt, 0.1);
  p.a = scene.render(p.k, t_wa);
  p.b = scene.render(p.k, t_wb, true);
  p.depth_a = scene.depth(p.k, t_wa);
  p.flow = scene.flow(p.k, t_wa, t_wb);
  p.truth = Motion::between(t_wa, t_wb);
  return p;
}

ImageF inverse(const ImageF& depth) {
  ImageF r(depth.width(), depth.height());
  for (size_t i = 0; i < r.size(); ++i) r[i] = depth[i] > 0 ? 1.0f / depth[i] : 0.0f;
  return r;
}

// Exact flow and the exact inverse depth as basis: the flow fit recovers the exact motion (the transfer
// of every pass is exact, so nothing is lost to a first-order model), even for a 4 degree turn.
TEST_F(Ego, ExactMotionFromExactFlow) {
  const RoomPair p = room_pair(160, 120, 4.0, 0.08);
  Egomotion ego(ctx(), ops(), p.k, {{160, 120, 1.0, 1.0}});
  ego.set_basis(inverse(p.depth_a));
  ego.params().iterations = 10;
  gpu::Buffer gu = to_gpu(ctx(), p.flow.u), gv = to_gpu(ctx(), p.flow.v);
  const auto est = ego.from_flow(gu, gv, Motion{});
  ASSERT_TRUE(est) << est.error().what;
  EXPECT_LT(rotation_error_deg(est->motion.rotation, p.truth.rotation), 1e-4);
  EXPECT_LT((est->motion.translation - p.truth.translation).norm(), 1e-5);
  EXPECT_LT(est->residual, 1e-3);
  EXPECT_GT(est->confidence, 0.9);
  EXPECT_EQ(est->flags, 0u) << testing::PrintToString(est->flag_names());
}

// The gradient-based estimate, coarse to fine over a pyramid of the rendered pair: the GPU and the CPU
// reference driven by the same IRLS driver agree, and both are close to the truth.
TEST_F(Ego, GradientEstimateOnRenderedRoom) {
  const RoomPair p = room_pair(160, 120, 2.0, 0.05);
  const PyramidParams pp;
  ImagePyramid pa(ctx(), ops(), 160, 120, pp), pb(ctx(), ops(), 160, 120, pp);
  gpu::Buffer ia = to_gpu(ctx(), p.a), ib = to_gpu(ctx(), p.b);
  ctx().submit_and_wait([&](gpu::CommandList& cmd) {
    pa.record(cmd, ia);
    pb.record(cmd, ib);
  });
  Egomotion ego(ctx(), ops(), p.k, pa.geometry(), EgoParams{.iterations = 6, .stride = 1});
  ego.set_basis(inverse(p.depth_a));
  const auto est = ego.from_gradients(pair_levels(pa, pb), Motion{});
  ASSERT_TRUE(est) << est.error().what;
  const double rot_err = rotation_error_deg(est->motion.rotation, p.truth.rotation);
  const double dir_err = direction_error_deg(est->motion.translation, p.truth.translation);
  EXPECT_LT(rot_err, 0.02);
  EXPECT_LT(dir_err, 2.0);
  EXPECT_GT(est->confidence, 0.5);
  EXPECT_EQ(est->flags, 0u) << testing::PrintToString(est->flag_names());

  // The CPU reference through the same driver.
  const auto ra = ref_pyramid(p.a, pp), rb = ref_pyramid(p.b, pp);
  std::vector<ImageF> rho{test::from_gpu(ctx(), ego.basis(0), 160, 120)};
  for (int l = 1; l < ego.level_count(); ++l)
    rho.push_back(test::from_gpu(ctx(), ego.basis(l), ego.level(l).width, ego.level(l).height));
  const PassFn pass = [&](int level, const Transfer& xf, const PassSpec& spec) {
    const ref::Camera cam{CameraModel(ego.intrinsics(level)), nullptr};
    return ref::photometric_sums(ra[size_t(level)], rb[size_t(level)], rho[size_t(level)], cam, xf, spec);
  };
  const auto pixels = [&](int l) { return double(ego.level(l).width * ego.level(l).height); };
  const EgoEstimate cpu = run_estimate(ego.params(), ego.level_count(), 0, pixels, pass, Motion{}, true, true);
  EXPECT_LT(rotation_error_deg(cpu.motion.rotation, est->motion.rotation), 2e-3);
  EXPECT_LT((cpu.motion.translation - est->motion.translation).norm(), 2e-4);
  RecordProperty("rotation_error_deg", std::to_string(rot_err));
}

// A textured box that moves on its own between the frames (about 10% of the image): the Tukey-weighted
// estimate keeps the camera's motion; plain least squares is pulled away.
TEST_F(Ego, MovingObjectDoesNotBiasTheRobustEstimate) {
  test::SyntheticScene scene;
  scene.boxes.push_back({Eigen::Vector3d(2.4, -0.3, 0.0), Eigen::Vector3d(2.9, 0.4, 0.7), 11,
                         Eigen::Vector3d(0.0, 0.12, 0.05)});
  const RoomPair p = room_pair(160, 120, 1.5, 0.04, scene);
  Egomotion ego(ctx(), ops(), p.k, {{160, 120, 1.0, 1.0}}, EgoParams{.iterations = 8, .stride = 1});
  ego.set_basis(inverse(p.depth_a));
  gpu::Buffer gu = to_gpu(ctx(), p.flow.u), gv = to_gpu(ctx(), p.flow.v);
  ego.params().robust = Robust::Tukey;
  const auto robust = ego.from_flow(gu, gv, Motion{});
  ego.params().robust = Robust::LeastSquares;
  ego.params().huber_k = 1e9;  // the first pass of each level uses Huber: make it least squares too
  const auto plain = ego.from_flow(gu, gv, Motion{});
  ASSERT_TRUE(robust && plain);
  const double e_robust = rotation_error_deg(robust->motion.rotation, p.truth.rotation);
  const double e_plain = rotation_error_deg(plain->motion.rotation, p.truth.rotation);
  EXPECT_LT(e_robust, 0.01);
  EXPECT_GT(e_plain, 5 * e_robust);
  EXPECT_LT(robust->inlier_share, 0.97);
}

// No texture: flagged, zero confidence, no NaN. No motion: rotation ~0, translation flagged unknown.
TEST_F(Ego, DegenerateInputIsFlaggedNotNaN) {
  const int w = 96, h = 72;
  const Intrinsics k = test::test_camera(w, h);
  const PyramidParams pp{.min_width = 20, .min_height = 15};
  ImagePyramid pa(ctx(), ops(), w, h, pp), pb(ctx(), ops(), w, h, pp);
  Egomotion ego(ctx(), ops(), k, pa.geometry());
  ego.set_basis(ImageF(w, h, 0.3f));
  auto run = [&](const ImageF& a, const ImageF& b) {
    gpu::Buffer ia = to_gpu(ctx(), a), ib = to_gpu(ctx(), b);
    ctx().submit_and_wait([&](gpu::CommandList& cmd) {
      pa.record(cmd, ia);
      pb.record(cmd, ib);
    });
    auto e = ego.from_gradients(pair_levels(pa, pb), Motion{});
    EXPECT_TRUE(e);
    return *e;
  };
  const EgoEstimate flat = run(ImageF(w, h, 128.0f), ImageF(w, h, 128.0f));
  EXPECT_TRUE(flat.flags & kFlagNoTexture);
  EXPECT_TRUE(flat.degenerate());
  EXPECT_EQ(flat.confidence, 0.0);
  EXPECT_TRUE(flat.motion.rotation.allFinite() && flat.motion.translation.allFinite());
  EXPECT_EQ(flat.condition, 1e30);  // reported as a finite "unbounded"
  EXPECT_TRUE(flat.translation_dir().isZero());

  const ImageF tex = test::smooth_random_image(w, h, 8, 2.0);
  const EgoEstimate still = run(tex, tex);
  EXPECT_LT(still.motion.rotation.norm(), 1e-5);
  EXPECT_TRUE(still.flags & kFlagNoTranslation);
  EXPECT_LT(still.confidence, 0.05);
  EXPECT_TRUE(still.translation_dir().isZero());
  EXPECT_TRUE(still.motion.translation.allFinite() && std::isfinite(still.condition));
}

// The shared TUM fr1/desk pair (1.4 degrees, 2.2 cm): rotation within 0.3 degrees of the ground truth
// with the pair's depth image as translational basis (and, measured only, with a constant depth).
TEST_F(Ego, TumPairRotationWithinBound) {
  auto tum = test::load_tum_pair();
  if (!tum) GTEST_FAIL() << "shared data not found: rgbd/tum-fr1-desk-a";
  const int w = tum->k.width, h = tum->k.height;
  ImagePyramid pa(ctx(), ops(), w, h), pb(ctx(), ops(), w, h);
  gpu::Buffer ia = to_gpu(ctx(), tum->a), ib = to_gpu(ctx(), tum->b);
  ctx().submit_and_wait([&](gpu::CommandList& cmd) {
    pa.record(cmd, ia);
    pb.record(cmd, ib);
  });
  Egomotion ego(ctx(), ops(), tum->k, pa.geometry());
  ImageF rho(w, h, 1.0f / 1.5f);
  for (const bool with_depth : {true, false}) {
    if (with_depth)
      for (size_t i = 0; i < rho.size(); ++i) rho[i] = tum->depth_a[i] > 0 ? 1.0f / tum->depth_a[i] : 1.0f / 1.5f;
    else
      rho = ImageF(w, h, 1.0f / 1.5f);
    ego.set_basis(rho);
    const auto est = ego.from_gradients(pair_levels(pa, pb), Motion{});
    ASSERT_TRUE(est);
    const double err = rotation_error_deg(est->motion.rotation, tum->truth.rotation);
    SCOPED_TRACE(testing::Message() << (with_depth ? "depth basis" : "constant depth") << ": rotation error " << err
                                    << " deg, truth " << rad2deg(tum->truth.rotation.norm()) << " deg; omega "
                                    << est->motion.rotation.transpose() << " truth " << tum->truth.rotation.transpose()
                                    << "; t " << est->motion.translation.transpose() << " truth "
                                    << tum->truth.translation.transpose());
    // The bound holds with the pair's depth image as basis. A constant depth cannot separate rotation from
    // the 2 cm sideways translation (the classic ambiguity of a narrow field of view): that figure is
    // reported, not bounded.
    if (with_depth) {
      EXPECT_LT(err, 0.3);
    }
    RecordProperty(with_depth ? "tum_rotation_error_depth_deg" : "tum_rotation_error_const_deg", std::to_string(err));
  }
}

}  // namespace

namespace {

// The epipolar pass against ego::ref::epipolar_sums, at awkward sizes, with and without distortion (the
// shader undistorts x + u by Newton in float; the reference in double), every robust weight.
TEST_F(Ego, EpipolarPassMatchesReference) {
  for (auto [w, h] : test::kAwkwardSizes) {
    for (bool distorted : {false, true}) {
      const Intrinsics k = awkward_camera(w, h, distorted);
      Egomotion ego(ctx(), ops(), k, {{w, h, 1.0, 1.0}});
      FlowField f(w, h);
      f.u = test::random_image(w, h, 13, -3.0f, 3.0f);
      f.v = test::random_image(w, h, 14, -3.0f, 3.0f);
      if (w * h > 4) f.u[2] = std::nanf("");
      gpu::Buffer gu = to_gpu(ctx(), f.u), gv = to_gpu(ctx(), f.v);
      Motion m = some_motion();
      m.translation.normalize();
      const Transfer xf = Transfer::of(m);
      const ref::Camera cam{CameraModel(k), &ego.normalized_map(0)};
      const double fm = 0.5 * (k.fx + k.fy);
      for (const PassSpec spec : {PassSpec{Robust::LeastSquares, 0.0, 0.5}, PassSpec{Robust::Tukey, 4.0, 1.0, 2}}) {
        SCOPED_TRACE(testing::Message() << w << "x" << h << (distorted ? " distorted" : "") << " robust "
                                        << int(spec.robust));
        ctx().submit_and_wait([&](gpu::CommandList& cmd) { ego.record_epipolar(cmd, gu, gv, xf, spec); });
        EXPECT_TRUE(test::sums_near(ego.read_sums(0), ref::epipolar_sums(f, cam, xf, spec, fm), 5e-4));
      }
    }
  }
}

// Exact flow but only the fallback prior as basis (the floor plane from the mount, a wall at 3 m): the
// basis fit is off; the depth-free refinement recovers the exact rotation and translation direction.
TEST_F(Ego, EpipolarRefinementNeedsNoDepth) {
  const RoomPair p = room_pair(160, 120, 3.0, 0.06);
  Egomotion ego(ctx(), ops(), p.k, {{160, 120, 1.0, 1.0}}, EgoParams{.iterations = 6, .stride = 1});
  ego.set_basis(prior_bases(p.k, CameraMount{.height = 0.4, .forward = 0.1, .tilt = deg2rad(5)}).rho);
  gpu::Buffer gu = to_gpu(ctx(), p.flow.u), gv = to_gpu(ctx(), p.flow.v);
  const auto fit = ego.from_flow(gu, gv, Motion{});
  ASSERT_TRUE(fit);
  const auto refined = ego.refine_epipolar(gu, gv, *fit, 6);
  ASSERT_TRUE(refined);
  const double fit_rot = rotation_error_deg(fit->motion.rotation, p.truth.rotation);
  const double fit_dir = direction_error_deg(fit->motion.translation, p.truth.translation);
  const double rot = rotation_error_deg(refined->motion.rotation, p.truth.rotation);
  const double dir = direction_error_deg(refined->motion.translation, p.truth.translation);
  SCOPED_TRACE(testing::Message() << "basis fit " << fit_rot << " deg, " << fit_dir << " deg; refined " << rot << ", "
                                  << dir);
  EXPECT_GT(fit_rot, 0.01);  // the prior's error leaks into the basis fit ...
  EXPECT_GT(fit_dir, 0.3);
  EXPECT_LT(rot, 1e-4);      // ... and the depth-free constraint removes it
  EXPECT_LT(dir, 1e-3);
  EXPECT_NEAR(refined->motion.translation.norm(), fit->motion.translation.norm(), 1e-9);  // the length is kept
}

}  // namespace
