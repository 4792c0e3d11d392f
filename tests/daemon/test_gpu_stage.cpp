// The daemon's GPU stage (convert, resize, pyramid) against its CPU reference (vision::ref composed in
// double precision): awkward input sizes, every pixel format, padded rows, a real image; the previous
// frame's pyramid for extensions; the working intrinsics; the frame step over it.
#include <gtest/gtest.h>

#include "mrnav/core/io.hpp"
#include "mrnav/pipeline/frame_step.hpp"
#include "mrnav/pipeline/gpu_stage.hpp"
#include "test_support.hpp"

using namespace mrnav;
using namespace mrnav::pipeline;

namespace {

// Float GPU arithmetic against the double reference through blur + bicubic steps on 0..255 values.
constexpr test::Tolerance kTol{2e-3, 1e-5};

Frame make_frame(int w, int h, vision::PixelFormat fmt, int padding, uint32_t seed) {
  Frame f;
  const int bpp = vision::bytes_per_pixel(fmt);
  f.shape(w, h, fmt, w * bpp + padding);
  const ImageF img = test::smooth_random_image(std::max(w * bpp, 1), h, seed, 1.5);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < f.row_bytes; ++x)
      f.pixels[size_t(y) * f.row_bytes + x] = x < w * bpp ? static_cast<uint8_t>(img(x, y)) : 0xEE;
  f.stamp = {uint64_t(seed), int64_t(seed) * 1000};
  return f;
}

class GpuStageTest : public test::GpuTest {};

TEST_F(GpuStageTest, MatchesTheReferenceAtAwkwardSizesAndFormats) {
  const PyramidShape shape{64, 48, 3, 0.5};
  Intrinsics k;
  k.width = 640, k.height = 480, k.fx = k.fy = 500, k.cx = 319.5, k.cy = 239.5;
  GpuStage stage(ctx(), shape, k);
  uint32_t seed = 1;
  for (auto [w, h] : test::kAwkwardSizes) {
    for (auto fmt : {vision::PixelFormat::Grey, vision::PixelFormat::Yuyv, vision::PixelFormat::Rgb24}) {
      const Frame f = make_frame(w, h, fmt, fmt == vision::PixelFormat::Grey ? 3 : 0, seed++);
      GpuOutput out;
      auto r = stage.process(f, out);
      ASSERT_TRUE(r) << r.error().what;
      EXPECT_EQ(out.stamp.id, f.stamp.id);
      EXPECT_EQ(out.width, 64);
      const auto gpu = stage.download_pyramid();
      const auto ref = reference_pyramid(f, shape);
      ASSERT_EQ(gpu.size(), 3u);
      for (size_t l = 0; l < gpu.size(); ++l)
        EXPECT_TRUE(test::images_near(gpu[l], ref[l], kTol)) << w << "x" << h << " format " << int(fmt) << " level " << l;
      EXPECT_EQ(gpu[1].width(), 32);
      EXPECT_EQ(gpu[2].height(), 12);
    }
  }
}

TEST_F(GpuStageTest, WorkingSizeInputSkipsTheResize) {
  const PyramidShape shape{127, 129, 4, 0.5};
  GpuStage stage(ctx(), shape, Intrinsics{});
  const Frame f = make_frame(127, 129, vision::PixelFormat::Grey, 0, 7);
  GpuOutput out;
  ASSERT_TRUE(stage.process(f, out));
  const auto gpu = stage.download_pyramid();
  const auto ref = reference_pyramid(f, shape);
  for (size_t l = 0; l < gpu.size(); ++l) EXPECT_TRUE(test::images_near(gpu[l], ref[l], kTol)) << "level " << l;
  if (ctx().has_timestamps()) {
    std::vector<std::string> names;
    for (const auto& s : out.gpu_stages) names.push_back(s.name);
    EXPECT_EQ(names, (std::vector<std::string>{"convert", "pyramid"}));
    EXPECT_GT(out.gpu_ms, 0.0);
  }
}

TEST_F(GpuStageTest, RealImage) {
  MRNAV_REQUIRE_DATA(path, "flow/middlebury-grove3/frame10.png");
  const ImageU8 img = io::read_gray(path);
  Frame f;
  f.shape(img.width(), img.height(), vision::PixelFormat::Grey, img.width());
  std::copy(img.pixels().begin(), img.pixels().end(), f.pixels.begin());
  const PyramidShape shape{160, 120, 3, 0.5};
  GpuStage stage(ctx(), shape, Intrinsics{});
  GpuOutput out;
  ASSERT_TRUE(stage.process(f, out));
  const auto gpu = stage.download_pyramid();
  const auto ref = reference_pyramid(f, shape);
  for (size_t l = 0; l < gpu.size(); ++l) EXPECT_TRUE(test::images_near(gpu[l], ref[l], kTol)) << "level " << l;
}

// A wide camera frame (KITTI, 1241x376) to 320x240: one decimating step along x, none along y, then
// the final resize (vision::Downsize), against the same composition on the CPU (ref_downsize).
TEST_F(GpuStageTest, WideCameraFrameDecimatesThenResizes) {
  MRNAV_REQUIRE_DATA(path, "seq/kitti-01/image_0/000000.png");
  const ImageU8 img = io::read_gray(path);
  Frame f;
  f.shape(img.width(), img.height(), vision::PixelFormat::Grey, img.width());
  std::copy(img.pixels().begin(), img.pixels().end(), f.pixels.begin());
  const PyramidShape shape{320, 240, 1, 0.5};
  GpuStage stage(ctx(), shape, Intrinsics{});
  GpuOutput out;
  ASSERT_TRUE(stage.process(f, out));
  const vision::Downsize plan(ctx(), img.width(), img.height(), 320, 240);
  EXPECT_EQ(plan.steps_x(), 1);
  EXPECT_EQ(plan.steps_y(), 0);
  const auto gpu = stage.download_pyramid();
  const auto ref = reference_pyramid(f, shape);
  EXPECT_TRUE(test::images_near(gpu[0], ref[0], kTol));
}

// An extension sees this frame's and the previous frame's pyramids and fills its output fields.
// An extension's own output: made in the slot on its first frame, found by its type.
struct ProbeOutput final : ExtensionOutput {
  std::vector<float> columns;
};

class ProbeExtension final : public GpuExtension {
 public:
  const char* name() const override { return "probe"; }
  void setup(gpu::Context&, const std::vector<LevelSize>& sizes, uint32_t slots) override {
    sizes_ = sizes;
    slots_ = slots;
  }
  void record(gpu::CommandList& cmd, const GpuFrame& f) override {
    cmd.mark("probe");
    had_previous.push_back(f.previous != nullptr);
    if (f.previous) distinct &= f.previous != f.current;
  }
  void collect(const GpuFrame& f, GpuOutput& out) override {
    out.output_of<ProbeOutput>().columns.assign(size_t(sizes_[0].width), float(f.stamp.id));
  }
  std::vector<LevelSize> sizes_;
  uint32_t slots_ = 0;
  std::vector<bool> had_previous;
  bool distinct = true;
};

TEST_F(GpuStageTest, ExtensionsSeeCurrentAndPreviousPyramids) {
  auto probe = std::make_unique<ProbeExtension>();
  ProbeExtension* p = probe.get();
  std::vector<std::unique_ptr<GpuExtension>> ext;
  ext.push_back(std::move(probe));
  GpuStage stage(ctx(), PyramidShape{32, 24, 2, 0.5}, Intrinsics{}, std::move(ext));
  EXPECT_EQ(p->sizes_.size(), 2u);
  EXPECT_EQ(p->slots_, 2u);
  GpuOutput out;
  for (uint32_t i = 1; i <= 3; ++i) ASSERT_TRUE(stage.process(make_frame(40, 30, vision::PixelFormat::Grey, 0, i), out));
  EXPECT_EQ(p->had_previous, (std::vector<bool>{false, true, true}));
  EXPECT_TRUE(p->distinct);
  ASSERT_EQ(out.extensions.size(), 1u) << "one output, reused frame after frame";
  const ProbeOutput* po = out.output<ProbeOutput>();
  ASSERT_NE(po, nullptr);
  ASSERT_EQ(po->columns.size(), 32u);
  EXPECT_EQ(po->columns[0], 3.0f);
}

TEST_F(GpuStageTest, SensorDepthPassesThroughAndBadFramesAreErrors) {
  GpuStage stage(ctx(), PyramidShape{32, 24, 1, 0.5}, Intrinsics{});
  Frame f = make_frame(32, 24, vision::PixelFormat::Grey, 0, 3);
  f.depth_m = ImageF(8, 6, 2.5f);
  f.depth_t_ns = 77;
  GpuOutput out;
  ASSERT_TRUE(stage.process(f, out));
  EXPECT_EQ(out.sensor_depth_m.width(), 8);
  EXPECT_EQ(out.sensor_depth_m(3, 3), 2.5f);
  EXPECT_EQ(out.sensor_depth_t_ns, 77);
  f.depth_m = ImageF();
  ASSERT_TRUE(stage.process(f, out));
  EXPECT_TRUE(out.sensor_depth_m.empty());
  Frame bad = f;
  bad.row_bytes = 10;  // narrower than a row
  auto r = stage.process(bad, out);
  EXPECT_FALSE(r);
}

// A bright blob where the camera sees a 3D point lands, after the resize, where the working intrinsics
// project the same point.
TEST_F(GpuStageTest, ResizedImageAgreesWithTheWorkingIntrinsics) {
  Intrinsics k;
  k.width = 640, k.height = 480, k.fx = 500, k.fy = 510, k.cx = 321.3, k.cy = 238.7;
  GpuStage stage(ctx(), PyramidShape{160, 120, 1, 0.5}, k);
  const Intrinsics w = stage.working_intrinsics(640, 480);
  const Eigen::Vector3d point(0.31, -0.17, 2.0);
  const Eigen::Vector2d at = k.project(point);
  Frame f;
  f.shape(640, 480, vision::PixelFormat::Grey, 640);
  for (int y = 0; y < 480; ++y)
    for (int x = 0; x < 640; ++x) {
      const double r2 = (x - at.x()) * (x - at.x()) + (y - at.y()) * (y - at.y());
      f.pixels[size_t(y) * 640 + x] = static_cast<uint8_t>(std::lround(250 * std::exp(-r2 / (2 * 8.0 * 8.0))));
    }
  GpuOutput out;
  ASSERT_TRUE(stage.process(f, out));
  const ImageF level0 = stage.download_pyramid()[0];
  double sum = 0, sx = 0, sy = 0;
  for (int y = 0; y < level0.height(); ++y)
    for (int x = 0; x < level0.width(); ++x) {
      const double v = level0(x, y);
      sum += v, sx += v * x, sy += v * y;
    }
  const Eigen::Vector2d want = w.project(point);
  EXPECT_NEAR(sx / sum, want.x(), 0.05);
  EXPECT_NEAR(sy / sum, want.y(), 0.05);
  EXPECT_NEAR(out.intrinsics.fx, 125.0, 1e-12);
}

TEST_F(GpuStageTest, WorkingIntrinsicsScaleWithTheInput) {
  Intrinsics k;
  k.width = 640, k.height = 480, k.fx = 500, k.fy = 510, k.cx = 320, k.cy = 240;
  GpuStage stage(ctx(), PyramidShape{320, 240, 1, 0.5}, k);
  const Intrinsics w = stage.working_intrinsics(640, 480);
  EXPECT_DOUBLE_EQ(w.fx, 250);
  EXPECT_DOUBLE_EQ(w.cy, 120);
  EXPECT_EQ(w.width, 320);
  // The same camera delivering 1280x960: scaled to that size first, then resampled.
  const Intrinsics big = stage.working_intrinsics(1280, 960);
  const Intrinsics k2 = k.scaled(1280, 960);
  EXPECT_DOUBLE_EQ(big.fx, k2.fx / 4);
  EXPECT_DOUBLE_EQ(big.cx, k2.cx / 4);
}

}  // namespace

// FrameStep: the GPU half's output goes to the CPU half, the command carries the frame's stamp and the
// controller's velocities, and add_pictures asks every Pictured extension and the matcher, with the
// sensor's depth as inverse depth. A pathway without a matcher stands still.
namespace {

class PicturedProbe final : public GpuExtension, public Pictured {
 public:
  const char* name() const override { return "pictured-probe"; }
  void setup(gpu::Context&, const std::vector<LevelSize>&, uint32_t) override {}
  void record(gpu::CommandList&, const GpuFrame&) override {}
  void collect(const GpuFrame&, GpuOutput&) override {}
  void add_pictures(PictureInputs& in) const override { in.caption = "from the extension"; }
};

class SeenMatcher final : public Matcher, public Pictured {
 public:
  const char* name() const override { return "seen"; }
  MatchResult match(const GpuOutput& f, const robot::RobotState&) override {
    seen = f.stamp.id;
    MatchResult r;
    r.valid = true;
    r.confidence = 0.5;
    return r;
  }
  void add_pictures(PictureInputs& in) const override { in.match_note = "from the matcher"; }
  uint64_t seen = 0;
};

class Creep final : public Controller {
 public:
  const char* name() const override { return "creep"; }
  MotorCommand update(const MatchResult& m, const robot::RobotState&, int64_t) override {
    MotorCommand c;
    c.v_mps = m.valid ? 0.1 : 0.0;
    c.w_radps = 0.2;
    return c;
  }
};

}  // namespace

TEST_F(GpuStageTest, FrameStepRunsTheGpuHalfThenTheCpuHalf) {
  MonotonicClock clock;
  auto matcher = std::make_unique<SeenMatcher>();
  const SeenMatcher* seen = matcher.get();
  Pathway p;
  p.matcher = std::move(matcher);
  p.controller = std::make_unique<Creep>();
  p.gpu.push_back(std::make_unique<PicturedProbe>());
  FrameStep step(ctx(), PyramidShape{32, 24, 2, 0.5}, Intrinsics{}, std::move(p), clock);
  EXPECT_TRUE(step.matches());
  Frame f = make_frame(32, 24, vision::PixelFormat::Grey, 0, 7);
  f.depth_m = ImageF(8, 6, 2.0f);
  GpuOutput out;
  const auto c = step.run(f, out, nullptr);
  ASSERT_TRUE(c) << c.error().what;
  EXPECT_EQ(seen->seen, 7u);
  EXPECT_EQ(c->source.id, 7u);
  EXPECT_DOUBLE_EQ(c->v_mps, 0.1);
  EXPECT_DOUBLE_EQ(c->w_radps, 0.2);
  EXPECT_GT(c->issued_ns, 0);
  EXPECT_EQ(step.last_match().stamp.id, 7u) << "the frame the match holds at";
  PictureInputs in;
  step.add_pictures(out, in);
  ASSERT_NE(in.inverse_depth, nullptr);
  EXPECT_FLOAT_EQ((*in.inverse_depth)(0, 0), 0.5f);
  EXPECT_EQ(in.caption, "from the extension");
  EXPECT_EQ(in.match_note, "from the matcher");
}

TEST_F(GpuStageTest, FrameStepWithoutAMatcherStandsStill) {
  MonotonicClock clock;
  FrameStep step(ctx(), PyramidShape{32, 24, 1, 0.5}, Intrinsics{}, Pathway{}, clock);
  EXPECT_FALSE(step.matches());
  GpuOutput out;
  const auto c = step.run(make_frame(32, 24, vision::PixelFormat::Grey, 0, 3), out, nullptr);
  ASSERT_TRUE(c) << c.error().what;
  EXPECT_EQ(c->v_mps, 0.0);
  EXPECT_EQ(c->w_radps, 0.0);
  EXPECT_EQ(c->source.id, 3u);
  EXPECT_FALSE(step.last_match().valid);
  PictureInputs in;
  step.add_pictures(out, in);
  EXPECT_EQ(in.inverse_depth, nullptr) << "no sensor depth, no picture of it";
  // The GPU half's error comes back, not thrown.
  EXPECT_FALSE(step.run(Frame{}, out, nullptr));
}
