// The whole TV-L1 flow: GPU pyramid and flow against the CPU reference on small images (pairs and a
// stream), and end-point-error bounds on the shared ground truth (Middlebury Grove3, Sintel alley_1 clean
// and final) for the quality, fast and video presets.
#include <algorithm>
#include <cmath>

#include <fmt/core.h>
#include <gtest/gtest.h>

#include "mrnav/core/io.hpp"
#include "mrnav/vision/flow_peers.hpp"
#include "mrnav/vision/tvl1.hpp"
#include "mrnav/vision/tvl1_ref.hpp"
#include "kernel_test.hpp"
#include "test_support.hpp"

using namespace mrnav;
using namespace mrnav::vision;
using gpu::Buffer;

namespace {

ImageF to_float(const ImageU8& g) {
  ImageF f(g.width(), g.height());
  for (size_t i = 0; i < g.size(); ++i) f[i] = g[i];
  return f;
}

// Differences between two flows: mean and the 99th percentile of the end-point difference.
struct FlowDiff {
  double mean = 0, p99 = 0, max = 0;
};
FlowDiff diff(const FlowField& a, const FlowField& b) {
  std::vector<double> d(a.u.size());
  FlowDiff r;
  for (size_t i = 0; i < d.size(); ++i) {
    d[i] = std::hypot(double(a.u[i]) - b.u[i], double(a.v[i]) - b.v[i]);
    r.mean += d[i];
    r.max = std::max(r.max, d[i]);
  }
  r.mean /= double(d.size());
  std::sort(d.begin(), d.end());
  r.p99 = d[size_t(0.99 * double(d.size() - 1))];
  return r;
}

class Tvl1Flow : public test::GpuTest {
 protected:
  FlowField download_flow(const TvL1Flow& f) {
    FlowField out(f.width(), f.height());
    gpu::download(ctx(), f.u(), out.u.data(), out.u.bytes());
    gpu::download(ctx(), f.v(), out.v.data(), out.v.bytes());
    return out;
  }
  Buffer to_gpu(const ImageF& img) { return test::to_gpu(ctx(), img); }
  ImageF from_gpu(const Buffer& b, int w, int h) { return test::from_gpu(ctx(), b, w, h); }
  void check_pyramid(double zoom);
  // A real pair at a small size: Grove3 area-resized.
  std::pair<ImageU8, ImageU8> small_grove(int w, int h) {
    auto p0 = test::data_file("flow/middlebury-grove3/frame10.png");
    auto p1 = test::data_file("flow/middlebury-grove3/frame11.png");
    if (!p0 || !p1) return {};
    return {resize_area(io::read_gray(*p0), w, h), resize_area(io::read_gray(*p1), w, h)};
  }
};

// The pyramids of both frames (joint normalisation, presmoothing, zoom steps, gradients of I1) at an
// awkward size, against ref::tvl1_pyramid: blur and bicubic sampling tolerances (5e-3 on 0..255).
TEST_F(Tvl1Flow, PyramidMatchesReference) {
  for (double zoom : {0.5, 0.6}) {  // halving takes the decimating passes, other factors the resampling
    SCOPED_TRACE(testing::Message() << "zoom " << zoom);
    check_pyramid(zoom);
  }
}

void Tvl1Flow::check_pyramid(double zoom) {
  const int w = 127, h = 129;
  const ImageF a = test::smooth_random_image(w, h, 3, 2.0, 30.0f, 140.0f);
  const ImageF b = test::smooth_random_image(w, h, 4, 2.0, 25.0f, 150.0f);
  TvL1Params params = TvL1Params::preset("quality");
  params.zoom = zoom;
  ImageOps ops(ctx());
  TvL1Flow flow(ctx(), ops, w, h, params);
  Buffer ba = to_gpu(a), bb = to_gpu(b);
  ctx().submit_and_wait([&](gpu::CommandList& cmd) { flow.record_pair(cmd, ba, bb); });
  const ref::Affine r = ref::tvl1_joint_range(a, b);
  const ref::Pyramid p0 = ref::tvl1_pyramid(ref::tvl1_normalize(a, r), params);
  const ref::Pyramid p1 = ref::tvl1_pyramid(ref::tvl1_normalize(b, r), params);
  ASSERT_EQ(flow.levels(), int(p0.image.size()));
  for (int s = 0; s < flow.levels(); ++s) {
    SCOPED_TRACE(testing::Message() << "level " << s);
    const LevelSize size = flow.level_size(s);
    ASSERT_EQ(size.width, p0.image[size_t(s)].width());
    ASSERT_EQ(size.height, p0.image[size_t(s)].height());
    auto get = [&](const Buffer& buf) { return from_gpu(buf, size.width, size.height); };
    const test::Tolerance tol{5e-3, 1e-5};
    EXPECT_TRUE(test::images_near(get(flow.previous_image(s)), p0.image[size_t(s)], tol));
    EXPECT_TRUE(test::images_near(get(flow.current_image(s)), p1.image[size_t(s)], tol));
    std::vector<float> sampled(size_t(size.width) * size_t(size.height) * 4);
    gpu::download(ctx(), flow.current_sampled(s), sampled.data(), sampled.size() * sizeof(float));
    auto channel = [&](size_t k) {
      ImageF img(size.width, size.height);
      for (size_t i = 0; i < img.size(); ++i) img[i] = sampled[i * 4 + k];
      return img;
    };
    EXPECT_TRUE(test::images_near(channel(0), p1.image[size_t(s)], tol));
    EXPECT_TRUE(test::images_near(channel(1), p1.grad_x[size_t(s)], tol));
    EXPECT_TRUE(test::images_near(channel(2), p1.grad_y[size_t(s)], tol));
  }
}

// The whole flow, GPU against the CPU reference, on small real and synthetic pairs with each preset's
// schedule (stopping rule included). The two run the same steps in float and double (on lavapipe they
// agree to 5e-5 px and stop every warp at the same step); should a soft threshold or a stopping test
// fall differently on another device, the paths part locally, so the bounds are on the mean (1e-3 px)
// and the 99th percentile (1e-2 px) of the end-point difference, and at most one warp may stop at
// another step.
TEST_F(Tvl1Flow, WholeFlowMatchesReference) {
  auto [g0, g1] = small_grove(160, 120);
  if (g0.empty()) GTEST_FAIL() << "shared data not found: flow/middlebury-grove3";
  // Synthetic: a smooth random image and the same shifted by (1.7, -0.8) px.
  const ImageF s0 = test::smooth_random_image(96, 72, 9, 2.0);
  const ImageF s1 = ref::warp(s0, ImageF(96, 72, -1.7f), ImageF(96, 72, 0.8f), Interp::Bicubic);
  const std::vector<std::pair<ImageF, ImageF>> pairs{{to_float(g0), to_float(g1)}, {s0, s1}};
  ImageOps ops(ctx());
  for (const std::string preset : {"quality", "fast", "video"}) {
    for (size_t k = 0; k < pairs.size(); ++k) {
      SCOPED_TRACE(testing::Message() << preset << " pair " << k);
      const auto& [a, b] = pairs[k];
      const TvL1Params params = TvL1Params::preset(preset);
      TvL1Flow flow(ctx(), ops, a.width(), a.height(), params);
      Buffer ba = to_gpu(a), bb = to_gpu(b);
      gpu::FrameRing ring(ctx(), 1, 8, 2 * flow.max_dispatches());
      auto slot = ring.begin();
      ASSERT_TRUE(slot);
      flow.record_pair((*slot)->cmd(), ba, bb);
      ASSERT_TRUE(ring.submit(**slot));
      ASSERT_TRUE(ring.wait(**slot, 60'000'000'000ull));
      const FlowField gpu_flow = download_flow(flow);
      const ref::TvL1RefResult want = ref::tvl1_flow(a, b, params);
      const FlowDiff d = diff(gpu_flow, want.flow);
      EXPECT_LT(d.mean, 1e-3) << "p99 " << d.p99 << " max " << d.max;
      EXPECT_LT(d.p99, 1e-2) << "mean " << d.mean << " max " << d.max;
      const std::vector<int> it = flow.iterations();
      ASSERT_EQ(it.size(), want.iterations.size());
      int differ = 0;
      for (size_t i = 0; i < it.size(); ++i) differ += it[i] != want.iterations[i];
      EXPECT_LE(differ, 1) << "warps whose stopping step differs between GPU and CPU";
    }
  }
}

// Schedules no preset uses, where more warps end without a dual step (TvL1Flow records a warp's last
// dual only when its p is read again): without the dual carried up the pyramid, every level's last warp;
// without the median, the warp's end takes the other path (a copy back when the fused steps ended in the
// swap buffers: the fast schedule's 20-step levels; none after its 15-step finest level). Fixed schedule
// and stopping rule, against the reference.
TEST_F(Tvl1Flow, SchedulesWithoutCarriedDualOrMedianMatchReference) {
  const ImageF a = test::smooth_random_image(96, 72, 9, 2.0);
  const ImageF b = ref::warp(a, ImageF(96, 72, -1.7f), ImageF(96, 72, 0.8f), Interp::Bicubic);
  ImageOps ops(ctx());
  Buffer ba = to_gpu(a), bb = to_gpu(b);
  for (const std::string preset : {"quality", "fast"}) {
    for (const int median : {0, 1}) {
      SCOPED_TRACE(testing::Message() << preset << " median " << median);
      TvL1Params params = TvL1Params::preset(preset);
      params.warm_dual = false;
      params.median_radius = median;
      params.warps = {2, 2};
      TvL1Flow flow(ctx(), ops, a.width(), a.height(), params);
      ctx().submit_and_wait([&](gpu::CommandList& cmd) { flow.record_pair(cmd, ba, bb); });
      const FlowDiff d = diff(download_flow(flow), ref::tvl1_flow(a, b, params).flow);
      EXPECT_LT(d.mean, 1e-3) << "p99 " << d.p99 << " max " << d.max;
      EXPECT_LT(d.p99, 1e-2) << "mean " << d.mean << " max " << d.max;
    }
  }
}

// A fixed schedule takes three paths: on levels above TvL1Ops::kWarpPrimalLevelPixels of even width the
// warp then a plain primal step, else the warp with the first primal step in one dispatch; then plain
// primal and dual dispatches on levels above TvL1Ops::kFusedLevelPixels, fused dual-then-primal steps at
// and below it. At 240x180 (43200 pixels) the fast preset's finest level is plain (the warp fused) and
// every coarser one fused; at 400x330 (132000) the finest level warps on its own. Two warps at the
// finest level, so that the state the first one leaves (u and p) counts. Both against the reference.
TEST_F(Tvl1Flow, FixedScheduleOnEveryPathMatchesReference) {
  for (auto [w, h] : std::vector<std::pair<int, int>>{{240, 180}, {400, 330}}) {
    SCOPED_TRACE(testing::Message() << w << "x" << h);
    ASSERT_GT(w * h, TvL1Ops::kFusedLevelPixels);
    const ImageF a = test::smooth_random_image(w, h, 19, 2.0);
    const ImageF b = ref::warp(a, ImageF(w, h, 1.3f), ImageF(w, h, -0.6f), Interp::Bicubic);
    TvL1Params params = TvL1Params::preset("fast");
    params.warps = {2};
    ASSERT_EQ(params.check_every, 0);
    ASSERT_GT(params.median_radius, 0);
    ImageOps ops(ctx());
    TvL1Flow flow(ctx(), ops, w, h, params);
    Buffer ba = to_gpu(a), bb = to_gpu(b);
    ctx().submit_and_wait([&](gpu::CommandList& cmd) { flow.record_pair(cmd, ba, bb); });
    const FlowDiff d = diff(download_flow(flow), ref::tvl1_flow(a, b, params).flow);
    EXPECT_LT(d.mean, 1e-3) << "p99 " << d.p99 << " max " << d.max;
    EXPECT_LT(d.p99, 1e-2) << "mean " << d.mean << " max " << d.max;
  }
  EXPECT_GT(400 * 330, TvL1Ops::kWarpPrimalLevelPixels);
  EXPECT_LE(240 * 180, TvL1Ops::kWarpPrimalLevelPixels);
}

// Each parameter set builds only the TV-L1 pipelines its recordings dispatch (TvL1Flow's dry run of a
// pair and a stream): the stopping rule's gate only with check_every, the fused steps and the dual step
// with the median only in fixed schedules, the joint range only with normalisation, the texture only
// when it is on; a TvL1Pair builds one blur fewer (the stream's presmoothing without the
// normalisation). The flows themselves are pinned by the reference tests of this file, which now run
// on these pipelines alone (a kernel left out would throw when recorded).
TEST_F(Tvl1Flow, BuildsOnlyThePipelinesItsParametersUse) {
  using gpu::ShaderId;
  ImageOps ops(ctx());
  const int w = 640, h = 480;
  TvL1Flow quality(ctx(), ops, w, h, TvL1Params::preset("quality"));
  const TvL1Ops& q = quality.ops();
  EXPECT_LT(q.built(), quality.kernels().size());
  EXPECT_EQ(q.built(ShaderId::tvl1_gate), 1u);
  EXPECT_EQ(q.built(ShaderId::tvl1_dual_primal) + q.built(ShaderId::tvl1_dual_primal_quad), 0u);
  EXPECT_EQ(q.built(ShaderId::tvl1_dual_median) + q.built(ShaderId::tvl1_dual_median_quad), 0u);
  EXPECT_EQ(q.built(ShaderId::tvl1_minmax), 2u);
  EXPECT_EQ(q.built(ShaderId::tvl1_texture), 0u);
  EXPECT_EQ(q.built(ShaderId::blur_1d), 3u);  // x with and without the normalisation, y

  TvL1Flow fast(ctx(), ops, w, h, TvL1Params::preset("fast"));
  EXPECT_EQ(fast.ops().built(ShaderId::tvl1_gate), 0u);
  EXPECT_GE(fast.ops().built(ShaderId::tvl1_dual_primal_quad), 1u);  // 160x120 and below are fused
  EXPECT_GE(fast.ops().built(ShaderId::tvl1_dual_median_quad), 1u);

  TvL1Flow video(ctx(), ops, 320, 240, TvL1Params::preset("video"));
  EXPECT_EQ(video.ops().built(ShaderId::tvl1_minmax), 0u);  // a stream is never normalised

  TvL1Params textured = TvL1Params::preset("quality");
  textured.texture = true;
  TvL1Flow texture(ctx(), ops, w, h, textured);
  EXPECT_EQ(texture.ops().built(ShaderId::tvl1_texture), 2u);

  TvL1Pair pair(ctx(), w, h, TvL1Params::preset("quality"));
  EXPECT_EQ(pair.flow().ops().built(), q.built() - 1);
  EXPECT_EQ(pair.flow().ops().built(ShaderId::blur_1d), 2u);
  // ImageOps' conversion of the 8-bit frames and the two decimating passes of the pyramid's steps.
  EXPECT_EQ(pair.pipelines(), q.built() - 1 + 3);
}

// A stream (video mode): three frames through record_frame (ping-pong pyramids, warm start from the
// previous flow) against the reference given the same warm start.
TEST_F(Tvl1Flow, StreamMatchesReference) {
  auto s0 = test::data_file("flow/sintel-alley_1/clean/frame_0001.png");
  if (!s0) GTEST_FAIL() << "shared data not found: flow/sintel-alley_1/clean";
  std::vector<ImageF> frames;
  for (int i = 1; i <= 3; ++i)
    frames.push_back(to_float(resize_area(
        io::read_gray(*test::data_file(fmt::format("flow/sintel-alley_1/clean/frame_{:04d}.png", i))), 128, 96)));
  const TvL1Params params = TvL1Params::preset("video");
  ImageOps ops(ctx());
  TvL1Flow flow(ctx(), ops, 128, 96, params);
  std::vector<Buffer> bufs;
  for (const ImageF& f : frames) bufs.push_back(to_gpu(f));
  std::vector<FlowField> gpu_flows;
  for (size_t i = 0; i < frames.size(); ++i) {
    bool has_flow = false;
    ctx().submit_and_wait([&](gpu::CommandList& cmd) { has_flow = flow.record_frame(cmd, bufs[i]); });
    EXPECT_EQ(has_flow, i > 0);
    if (has_flow) gpu_flows.push_back(download_flow(flow));
  }
  // Reference: the first flow from zero, the second warm-started from the first's coarsest level.
  const ref::Pyramid p0 = ref::tvl1_pyramid(frames[0], params), p1 = ref::tvl1_pyramid(frames[1], params),
                     p2 = ref::tvl1_pyramid(frames[2], params);
  const ref::TvL1RefResult f01 = ref::tvl1_flow(p0, p1, params);
  const ref::TvL1RefResult f12 = ref::tvl1_flow(p1, p2, params, &f01.levels.back(), &f01.duals.back());
  ASSERT_EQ(gpu_flows.size(), 2u);
  for (auto [got, want] : {std::pair{&gpu_flows[0], &f01.flow}, std::pair{&gpu_flows[1], &f12.flow}}) {
    const FlowDiff d = diff(*got, *want);
    EXPECT_LT(d.mean, 1e-3) << "p99 " << d.p99 << " max " << d.max;
    EXPECT_LT(d.p99, 1e-2) << "mean " << d.mean << " max " << d.max;
  }
  // The pyramid accessors follow the stream: current = the newest frame.
  EXPECT_TRUE(test::images_near(from_gpu(flow.current_image(0), 128, 96), p2.image[0], {5e-3, 1e-5}));
  EXPECT_TRUE(test::images_near(from_gpu(flow.previous_image(0), 128, 96), p1.image[0], {5e-3, 1e-5}));
}

// End-point error bounds on the shared ground truth. The IPOL reference (Sanchez et al. 2013, its
// defaults) reaches 0.721 / 0.242 / 0.274 px here; the quality preset must stay within 5% of it, and the
// fast preset within IPOL's own 2-warp accuracy (0.80 Grove3, 0.50 alley_1 clean).
struct EpeCase {
  const char* name;
  const char* image0;
  const char* image1;
  const char* truth;
  double quality_bound;
  double fast_bound;
};
const EpeCase kCases[] = {
    {"Grove3", "flow/middlebury-grove3/frame10.png", "flow/middlebury-grove3/frame11.png",
     "flow/middlebury-grove3/flow10.flo", 1.05 * 0.721, 0.80},
    {"alley_1 clean", "flow/sintel-alley_1/clean/frame_0002.png", "flow/sintel-alley_1/clean/frame_0003.png",
     "flow/sintel-alley_1/gt/frame_0002.flo", 1.05 * 0.242, 0.50},
    {"alley_1 final", "flow/sintel-alley_1/final/frame_0002.png", "flow/sintel-alley_1/final/frame_0003.png",
     "flow/sintel-alley_1/gt/frame_0002.flo", 1.05 * 0.274, 0.0},
};

TEST_F(Tvl1Flow, EndPointErrorOnSharedGroundTruth) {
  for (const EpeCase& c : kCases) {
    SCOPED_TRACE(c.name);
    MRNAV_REQUIRE_DATA(p0, c.image0);
    MRNAV_REQUIRE_DATA(p1, c.image1);
    MRNAV_REQUIRE_DATA(pt, c.truth);
    const ImageU8 a = io::read_gray(p0), b = io::read_gray(p1);
    const FlowField truth = io::read_flo(pt);
    for (const std::string preset : {"quality", "fast"}) {
      const double bound = preset == "quality" ? c.quality_bound : c.fast_bound;
      if (bound == 0.0) continue;
      TvL1Pair pair(ctx(), a.width(), a.height(), TvL1Params::preset(preset));
      const auto r = pair.run(a, b);
      const ref::Epe e = ref::end_point_error(r.flow, truth);
      EXPECT_EQ(e.pixels, truth.u.size());
      EXPECT_LE(e.mean, bound) << preset << " preset";
      RecordProperty(std::string(c.name) + " " + preset, std::to_string(e.mean));
    }
  }
}

// The video preset on a resized stream stays within 30% of the quality preset's error at that size.
TEST_F(Tvl1Flow, VideoPresetNearQualityOnResizedSintel) {
  MRNAV_REQUIRE_DATA(gt, "flow/sintel-alley_1/gt/frame_0002.flo");
  const int w = 320, h = 240;
  std::vector<ImageU8> frames;
  for (int i = 1; i <= 3; ++i) {
    MRNAV_REQUIRE_DATA(f, fmt::format("flow/sintel-alley_1/clean/frame_{:04d}.png", i));
    frames.push_back(resize_area(io::read_gray(f), w, h));
  }
  const FlowField truth = resize_flow(io::read_flo(gt), w, h);
  ImageOps ops(ctx());
  TvL1Flow video(ctx(), ops, w, h, TvL1Params::preset("video"));
  for (const ImageU8& f : frames) {
    const ImageF g = to_float(f);
    Buffer b = to_gpu(g);
    ctx().submit_and_wait([&](gpu::CommandList& cmd) { video.record_frame(cmd, b); });
  }
  const double video_epe = ref::end_point_error(download_flow(video), truth).mean;
  TvL1Pair quality(ctx(), w, h, TvL1Params::preset("quality"));
  const double quality_epe = ref::end_point_error(quality.run(frames[1], frames[2]).flow, truth).mean;
  EXPECT_LE(video_epe, 1.3 * quality_epe) << "video " << video_epe << " quality " << quality_epe;
}

// A known translation of a textured image is recovered (a check independent of any reference).
TEST_F(Tvl1Flow, RecoversAKnownTranslation) {
  const int w = 120, h = 90;
  const ImageF a = test::smooth_random_image(w, h, 21, 1.5);
  const ImageF b = ref::warp(a, ImageF(w, h, -2.3f), ImageF(w, h, 1.1f), Interp::Bicubic);  // b(x) = a(x - d)
  TvL1Pair pair(ctx(), w, h, TvL1Params::preset("quality"));
  const FlowField f = pair.run(a, b).flow;
  double su = 0, sv = 0;
  int n = 0;
  for (int y = 8; y < h - 8; ++y)
    for (int x = 8; x < w - 8; ++x) su += f.u(x, y), sv += f.v(x, y), ++n;
  EXPECT_NEAR(su / n, 2.3, 0.05);
  EXPECT_NEAR(sv / n, -1.1, 0.05);
}

// The structure-texture preprocessing (TvL1Params::texture) in a pair (before the joint normalisation)
// and in a stream (before each frame's pyramid), against the reference: the bounds of
// WholeFlowMatchesReference.
TEST_F(Tvl1Flow, WholeFlowWithTextureMatchesReference) {
  auto [g0, g1] = small_grove(160, 120);
  if (g0.empty()) GTEST_FAIL() << "shared data not found: flow/middlebury-grove3";
  const ImageF a = to_float(g0), b = to_float(g1);
  ImageOps ops(ctx());
  Buffer ba = to_gpu(a), bb = to_gpu(b);
  for (const std::string preset : {"quality", "fast"}) {
    SCOPED_TRACE(preset);
    TvL1Params params = TvL1Params::preset(preset);
    params.texture = true;
    TvL1Flow flow(ctx(), ops, a.width(), a.height(), params);
    ctx().submit_and_wait([&](gpu::CommandList& cmd) { flow.record_pair(cmd, ba, bb); });
    const FlowDiff d = diff(download_flow(flow), ref::tvl1_flow(a, b, params).flow);
    EXPECT_LT(d.mean, 1e-3) << "p99 " << d.p99 << " max " << d.max;
    EXPECT_LT(d.p99, 1e-2) << "mean " << d.mean << " max " << d.max;
  }
  TvL1Params params = TvL1Params::preset("video");
  params.texture = true;
  TvL1Flow stream(ctx(), ops, a.width(), a.height(), params);
  ctx().submit_and_wait([&](gpu::CommandList& cmd) { stream.record_frame(cmd, ba); });
  ctx().submit_and_wait([&](gpu::CommandList& cmd) { stream.record_frame(cmd, bb); });
  const FlowDiff d =
      diff(download_flow(stream), ref::tvl1_flow(ref::tvl1_pyramid(a, params), ref::tvl1_pyramid(b, params), params).flow);
  EXPECT_LT(d.mean, 1e-3) << "p99 " << d.p99 << " max " << d.max;
  EXPECT_LT(d.p99, 1e-2) << "mean " << d.mean << " max " << d.max;
}

// The texture's two properties the flow relies on (reference): a constant image keeps 1 - alpha of its
// level, and an added constant c adds (1 - alpha) c (ROF commutes with offsets), so only the gain part
// of a photometric change reaches the data term, scaled down with the structure.
TEST(Tvl1Texture, ConstantAndOffsetPassAsOneMinusAlpha) {
  TvL1Params params;
  params.texture = true;
  const ImageF flat(23, 17, 200.0f);
  const ImageF t = ref::tvl1_texture(flat, params);
  for (float v : t.pixels()) EXPECT_NEAR(v, (1.0 - params.texture_alpha) * 200.0, 1e-3);
  const ImageF f = test::smooth_random_image(40, 30, 3, 1.5, 20.0f, 200.0f);
  ImageF g = f;
  for (float& v : g.pixels()) v += 30.0f;
  const ImageF tf = ref::tvl1_texture(f, params), tg = ref::tvl1_texture(g, params);
  for (size_t i = 0; i < f.size(); ++i) EXPECT_NEAR(tg[i] - tf[i], (1.0 - params.texture_alpha) * 30.0, 2e-3);
}

// The texture's point (docs/optical-flow.md): on Grove3 at 320x240 with the second frame darkened by a
// gain of 0.9 and a vignette of 0.3 (as bench flow --part photometric, at full size), each of the fast
// preset and the flow-grid pathway's settings (raw grey levels, lambda 1.5) loses less accuracy with the
// texture than without, and on the clean pair the texture costs at most 10% of the error.
TEST_F(Tvl1Flow, TextureHoldsFlowUnderGainAndVignette) {
  MRNAV_REQUIRE_DATA(gt, "flow/middlebury-grove3/flow10.flo");
  auto [a, b] = small_grove(320, 240);
  ASSERT_FALSE(a.empty());
  const FlowField truth = resize_flow(io::read_flo(gt), 320, 240);
  const ImageU8 changed = ref::gain_and_vignette(b, 0.9, 0.3);
  TvL1Params flow_grid = TvL1Params::preset("fast");
  flow_grid.lambda = 1.5;
  flow_grid.normalize = false;
  for (const auto& [name, base] : {std::pair{"fast", TvL1Params::preset("fast")}, std::pair{"flow-grid", flow_grid}}) {
    SCOPED_TRACE(name);
    double epe[2][2];  // [texture][changed]
    for (int t = 0; t < 2; ++t) {
      TvL1Params params = base;
      params.texture = t == 1;
      TvL1Pair pair(ctx(), 320, 240, params);
      for (int c = 0; c < 2; ++c) epe[t][c] = ref::end_point_error(pair.run(a, c ? changed : b).flow, truth).mean;
    }
    RecordProperty(std::string(name) + " plain clean/changed",
                   fmt::format("{:.3f}/{:.3f}", epe[0][0], epe[0][1]));
    RecordProperty(std::string(name) + " texture clean/changed",
                   fmt::format("{:.3f}/{:.3f}", epe[1][0], epe[1][1]));
    EXPECT_LT(epe[1][1] - epe[1][0], 0.5 * (epe[0][1] - epe[0][0]))
        << "plain " << epe[0][0] << " -> " << epe[0][1] << ", texture " << epe[1][0] << " -> " << epe[1][1];
    EXPECT_LE(epe[1][0], 1.1 * epe[0][0]) << "clean: plain " << epe[0][0] << ", texture " << epe[1][0];
  }
}

}  // namespace
