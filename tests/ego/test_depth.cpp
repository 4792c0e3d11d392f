// Rotational subtraction, inverse depth + fusion, propagation and the compact outputs against their CPU
// references (awkward sizes, distortion, real TUM geometry), and their accuracy: depth from exact flow and
// motion, temporal fusion over a rendered sequence, gating under pure rotation, the obstacle columns.
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "ego_test_util.hpp"
#include "kernel_test.hpp"
#include "mrnav/core/log.hpp"
#include "mrnav/ego/depth.hpp"
#include "mrnav/ego/sequence.hpp"
#include "synthetic.hpp"

using namespace mrnav;
using namespace mrnav::ego;
using test::to_gpu;

namespace {

using Depth = test::GpuTest;

Intrinsics camera(int w, int h, bool distorted) {
  Intrinsics k;
  k.width = w, k.height = h;
  k.fx = 0.9 * std::max(w, 8), k.fy = 0.9 * std::max(w, 8);
  k.cx = 0.5 * (w - 1) + 0.3, k.cy = 0.5 * (h - 1) - 0.2;
  if (distorted) k.distortion = {0.2624, -0.9531, -0.0054, 0.0026, 1.1633};
  return k;
}

CameraFile camera_file(const Intrinsics& k) {
  CameraFile c;
  c.intrinsics = k;
  c.mount = CameraMount{.height = 0.4, .forward = 0.1, .tilt = deg2rad(5)};
  return c;
}

Motion forward_motion() {
  Motion m;
  m.rotation = Eigen::Vector3d(0.003, -0.008, 0.002);
  m.translation = Eigen::Vector3d(0.02, -0.005, 0.05);
  return m;
}

// A random prior: a third without estimate, the rest around a smooth inverse depth.
DepthState random_state(int w, int h, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  const ImageF rho = test::smooth_random_image(w, h, seed, 2.0, 0.2f, 1.5f);
  DepthState s(size_t(w) * size_t(h), Eigen::Vector4f::Zero());
  for (size_t i = 0; i < s.size(); ++i) {
    if (u(rng) < 0.33f) continue;
    s[i] = Eigen::Vector4f(rho[i] * (0.9f + 0.2f * u(rng)), 0.001f + 0.05f * u(rng), float(1 + int(5 * u(rng))),
                           float(int(3 * u(rng))));
  }
  return s;
}

void upload_state(gpu::Context& ctx, const gpu::Buffer& b, const DepthState& s) {
  gpu::upload(ctx, const_cast<gpu::Buffer&>(b), s.data(), s.size() * sizeof(Eigen::Vector4f));
}

FlowField noisy_flow(const ImageF& depth, const Intrinsics& k, const Motion& m, double noise, uint32_t seed) {
  FlowField f = test::flow_from_depth(depth, k, m);
  std::mt19937 rng(seed);
  std::normal_distribution<float> n(0.0f, float(noise));
  for (size_t i = 0; i < f.u.size(); ++i) f.u[i] += n(rng), f.v[i] += n(rng);
  if (f.u.size() > 7) f.u[5] = std::nanf(""), f.v[7] = 3e9f;
  return f;
}

// One recorded pair through DepthFusion against the chain of references: rotational subtraction,
// inverse depth update, propagation, low-resolution depth and columns.
void check_pair_against_reference(gpu::Context& ctx, const Intrinsics& k, const ImageF& depth_a, const Motion& motion,
                                  bool exact, const DepthState& prior) {
  const int w = k.width, h = k.height;
  DepthParams p;
  p.exact_rotation = exact;
  p.propagate.rounds = exact ? 1 : 2;  // both variants of the propagation's source search
  p.confident.min_count = 1;
  p.confident.rel_sigma = 0.5f;
  const ImageF static_basis = test::smooth_random_image(w, h, 17, 3.0, 0.2f, 0.6f);
  const CameraFile cf = camera_file(k);
  DepthFusion fusion(ctx, cf, static_basis, p);
  const FlowField flow = noisy_flow(depth_a, k, motion, 0.3, uint32_t(w + h));
  gpu::Buffer gu = to_gpu(ctx, flow.u), gv = to_gpu(ctx, flow.v);
  upload_state(ctx, fusion.prior_buffer(), prior);
  ctx.submit_and_wait([&](gpu::CommandList& cmd) { fusion.record(cmd, gu, gv, motion, true); });

  const ref::Camera cam{CameraModel(k), k.distorted() ? &fusion.normalized_map() : nullptr};
  const Transfer xf = Transfer::of(motion);
  // Translational flow: float transfer of pixel coordinates near 640 agrees to ~1e-4 px.
  const FlowField rt = ref::rotational_subtraction(flow, cam, xf, exact, motion.rotation);
  const FlowField gt = fusion.translational_flow();
  EXPECT_TRUE(test::unknown_aware_near(gt.u, rt.u, {2e-4, 1e-5}));
  EXPECT_TRUE(test::unknown_aware_near(gt.v, rt.v, {2e-4, 1e-5}));

  // Inverse depth and fusion, fed the GPU's translational flow so that only this kernel is compared.
  ref::DepthUpdateParams up{p.sigma_flow * p.sigma_flow, p.a_min * p.a_min, p.chi2_gate, p.reset_count};
  DepthState rfused;
  std::vector<Eigen::Vector2f> rmeas;
  ref::inverse_depth_update(gt, cam, exact ? xf : Transfer::translation_only(motion.translation), prior, up, rfused,
                            rmeas);
  const DepthState gfused = fusion.fused();
  // rho = a^T u_t / |a|^2 in float: relative 1e-4 (|a| can be small near the gate); decisions near the
  // chi^2 and a_min gates may flip for a few pixels.
  EXPECT_TRUE(test::states_near(gfused, rfused, 1e-4, 1e-3, 0.002));

  // Compact outputs from the GPU's fused state.
  const ImageF rlow = ref::lowres_depth(gfused, w, h, p.lowres_factor, p.lowres_min_valid, p.confident);
  EXPECT_TRUE(test::images_near(fusion.outputs().depth, rlow, {1e-5, 1e-5}));
  Confident colc = p.confident;
  colc.rel_sigma = std::min(colc.rel_sigma, p.column_rel_sigma);
  const ref::ColumnParams colp{colc, p.band_lo, p.band_hi, p.column_support};
  const auto rcols = ref::column_depth(gfused, cam, cf.mount.robot_from_camera(), colp);
  const auto gcols = fusion.outputs().columns;
  ImageF gc(w, 4), rc(w, 4);
  for (int x = 0; x < w; ++x)
    for (int c = 0; c < 4; ++c) gc(x, c) = gcols[size_t(x)][c], rc(x, c) = rcols[size_t(x)][c];
  EXPECT_TRUE(test::images_near(gc, rc, {1e-4, 1e-5}));

  // Propagation into B from the GPU's fused state; z-buffer ties between neighbouring sources may pick
  // another neighbour in float than in double for a few pixels.
  DepthState rprior;
  ImageF rbasis;
  ref::propagate(gfused, cam, xf, static_basis, p.propagate, rprior, rbasis);
  EXPECT_TRUE(test::states_near(fusion.prior(), rprior, 1e-4, 1e-3, 0.01));
  size_t basis_bad = 0;
  const ImageF gbasis = fusion.basis_image();
  for (size_t i = 0; i < rbasis.size(); ++i)
    if (std::abs(gbasis[i] - rbasis[i]) > 1e-4 + 1e-3 * std::abs(rbasis[i])) ++basis_bad;
  EXPECT_LE(double(basis_bad), 0.01 * double(rbasis.size()) + 1) << basis_bad << " basis pixels differ";
}

// The kernel harness: each awkward size in both memory modes is a test entry.
class DepthKernels : public test::KernelTest {};
TEST_P(DepthKernels, MatchTheirTwins) {
  const int w = width(), h = height();
  for (bool distorted : {false, true}) {
    for (bool exact : {true, false}) {
      SCOPED_TRACE(testing::Message() << (distorted ? "distorted" : "undistorted") << (exact ? " exact" : " linear"));
      const Intrinsics k = camera(w, h, distorted);
      const ImageF depth = test::smooth_random_image(w, h, seed(), 4.0, 0.8f, 5.0f);
      check_pair_against_reference(ctx(), k, depth, forward_motion(), exact, random_state(w, h, uint32_t(w)));
    }
  }
}
MRNAV_KERNEL_CASES(DepthKernels, test::kAwkwardSizes);

// Real geometry: the TUM pair's depth image, its lens distortion and its ground-truth motion.
TEST_F(Depth, KernelsMatchReferenceOnTumGeometry) {
  auto tum = test::load_tum_pair();
  if (!tum) GTEST_FAIL() << "shared data not found: rgbd/tum-fr1-desk-a";
  check_pair_against_reference(ctx(), tum->k, tum->depth_a, tum->truth, true,
                               random_state(tum->k.width, tum->k.height, 3));
}

// Exact flow and motion: the measured inverse depth is the truth (the Gauss-Newton refinement removes
// the first-order error), also on the TUM geometry with its 1.4 degree rotation.
TEST_F(Depth, InverseDepthFromExactFlowIsExact) {
  auto tum = test::load_tum_pair();
  if (!tum) GTEST_FAIL() << "shared data not found: rgbd/tum-fr1-desk-a";
  const Intrinsics& k = tum->k;
  DepthFusion fusion(ctx(), camera_file(k), ImageF(k.width, k.height, 0.5f));
  const FlowField flow = test::flow_from_depth(tum->depth_a, k, tum->truth);
  gpu::Buffer gu = to_gpu(ctx(), flow.u), gv = to_gpu(ctx(), flow.v);
  ctx().submit_and_wait([&](gpu::CommandList& cmd) { fusion.record(cmd, gu, gv, tum->truth, true); });
  const auto meas = fusion.measured();
  size_t n = 0, bad = 0, truth_px = 0;
  for (size_t i = 0; i < meas.size(); ++i) {
    if (!(tum->depth_a[i] > 0)) continue;
    ++truth_px;
    if (!(meas[i].y() > 0)) continue;
    ++n;
    const double rho = 1.0 / tum->depth_a[i];
    if (std::abs(meas[i].x() - rho) > 2e-3 * rho) ++bad;
  }
  EXPECT_GT(double(n), 0.95 * double(truth_px));
  EXPECT_LE(bad, n / 1000) << bad << " of " << n << " measurements off by more than 0.2%";
}

// Pure rotation: the translational flow is zero and every pixel is gated: no measurement, no estimate.
TEST_F(Depth, PureRotationIsGated) {
  const Intrinsics k = test::test_camera(80, 60);
  DepthFusion fusion(ctx(), camera_file(k), ImageF(80, 60, 0.3f));
  Motion rot;
  rot.rotation = Eigen::Vector3d(0.0, 0.02, 0.0);
  const FlowField flow = test::flow_from_depth(ImageF(80, 60, 2.0f), k, rot);
  gpu::Buffer gu = to_gpu(ctx(), flow.u), gv = to_gpu(ctx(), flow.v);
  ctx().submit_and_wait([&](gpu::CommandList& cmd) { fusion.record(cmd, gu, gv, rot, true); });
  for (const auto& m : fusion.measured()) ASSERT_LT(m.y(), 0.0f);
  for (const auto& s : fusion.fused()) ASSERT_EQ(s[2], 0.0f);
  const DepthOutputs out = fusion.outputs();
  for (float d : out.depth.pixels()) ASSERT_EQ(d, 0.0f);
  // The translational flow of a pure rotation is zero (exact subtraction).
  const FlowField t = fusion.translational_flow();
  for (size_t i = 0; i < t.u.size(); ++i) ASSERT_LT(std::hypot(t.u[i], t.v[i]), 1e-3f);
}

// A rendered room sequence (arc, exact flow with occlusions unknown, exact motion): the fused depth after
// 12 pairs, its low-resolution map and the obstacle columns against the truth.
TEST_F(Depth, FusionOverRenderedSequence) {
  test::SyntheticScene scene;
  scene.boxes.push_back({Eigen::Vector3d(2.2, -0.6, 0.0), Eigen::Vector3d(2.7, 0.1, 0.6), 3, Eigen::Vector3d::Zero()});
  const int w = 160, h = 120;
  const Intrinsics k = test::test_camera(w, h);
  CameraFile cf = camera_file(k);
  DepthParams p;
  p.sigma_flow = 0.2;
  DepthFusion fusion(ctx(), cf, ImageF(w, h, 0.3f), p);
  auto pose = [&](int i) {
    const double s = 0.03 * i, heading = deg2rad(0.4 * i);
    return test::camera_pose(s * std::cos(heading / 2), s * std::sin(heading / 2), heading, cf.mount.height,
                             cf.mount.tilt, cf.mount.forward);
  };
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0.0f, 0.1f);
  const int pairs = 12;
  for (int i = 0; i < pairs; ++i) {
    const auto t_wa = pose(i), t_wb = pose(i + 1);
    FlowField flow = scene.flow(k, t_wa, t_wb);
    for (size_t j = 0; j < flow.u.size(); ++j) flow.u[j] += noise(rng), flow.v[j] += noise(rng);
    gpu::Buffer gu = to_gpu(ctx(), flow.u), gv = to_gpu(ctx(), flow.v);
    ctx().submit_and_wait([&](gpu::CommandList& cmd) { fusion.record(cmd, gu, gv, Motion::between(t_wa, t_wb), true); });
  }
  const ImageF truth = scene.depth(k, pose(pairs - 1));
  const DepthError e = depth_error(fusion.fused_depth(), truth, false);
  EXPECT_LT(e.abs_rel, 0.06) << "coverage " << e.coverage;
  EXPECT_GT(e.within_125, 0.97);
  EXPECT_GT(e.coverage, 0.5);
  EXPECT_NEAR(e.median_ratio, 1.0, 0.01);

  // Low-resolution map against the truth averaged the same way (inverse depth per cell).
  const DepthOutputs out = fusion.outputs();
  size_t cells = 0, good = 0;
  for (int cy = 0; cy < out.depth.height(); ++cy)
    for (int cx = 0; cx < out.depth.width(); ++cx) {
      if (!(out.depth(cx, cy) > 0)) continue;
      const double gt = truth(std::min(cx * 4 + 2, w - 1), std::min(cy * 4 + 2, h - 1));
      ++cells;
      if (std::abs(out.depth(cx, cy) - gt) < 0.1 * gt) ++good;
    }
  EXPECT_GT(cells, size_t(out.depth.size() / 3));
  EXPECT_GT(double(good), 0.9 * double(cells));

  // Columns that see the box report it (its front face at x = 2.2 in the world), nearer than the wall.
  const Eigen::Isometry3d t_wc = pose(pairs - 1), t_wr = t_wc * cf.mount.robot_from_camera().inverse();
  int box_cols = 0, box_ok = 0;
  for (int x = 0; x < w; ++x) {
    const Eigen::Vector4f c = out.columns[size_t(x)];
    if (!(c[0] > 0)) continue;
    const Eigen::Vector3d world = t_wr * Eigen::Vector3d(c[1], c[2], c[3]);
    if (world.y() > -0.55 && world.y() < 0.05) {
      ++box_cols;
      if (std::abs(world.x() - 2.2) < 0.1) ++box_ok;
    }
  }
  EXPECT_GT(box_cols, 10);
  EXPECT_GT(double(box_ok), 0.9 * box_cols);
}

}  // namespace
