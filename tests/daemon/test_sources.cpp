// Frame sources: the image directory (any size, looped, paced, bad files skipped) and V4L2 through the
// user-space fake device (format read-back, newest-frame draining, sequence gaps, error buffers,
// timestamps, vanishing and reopening).
#include <atomic>
#include <cmath>
#include <fstream>

#include <gtest/gtest.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/pipeline/kinect.hpp"
#include "mrnav/pipeline/source.hpp"
#include "mrnav/pipeline/v4l2.hpp"
#include "test_support.hpp"

using namespace mrnav;
using namespace mrnav::pipeline;

namespace {

constexpr int64_t kMs = 1'000'000;

class ManualClock final : public Clock {
 public:
  int64_t now_ns() const override { return t_.load(); }
  void advance(int64_t ns) { t_ += ns; }

 private:
  std::atomic<int64_t> t_{1'000'000'000};
};

ImageU8 pattern(int w, int h, int seed) {
  ImageU8 img(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) img(x, y) = static_cast<uint8_t>((x * 3 + y * 5 + seed) & 0xFF);
  return img;
}

TEST(SourceSpec, ParsesEveryKindAndRejectsTheRest) {
  EXPECT_EQ(parse_source_spec("v4l2:/dev/video2").arg, "/dev/video2");
  EXPECT_EQ(parse_source_spec("kinect:1").kind, "kinect");
  EXPECT_EQ(parse_source_spec("dir:/a:b").arg, "/a:b");
  EXPECT_EQ(parse_source_spec("sim:config/scenarios/lab-6m.toml").kind, "sim");
  for (const char* bad : {"", "dir:", "video0", "usb:/dev/x", "kinect:x"}) EXPECT_THROW(parse_source_spec(bad), InputError) << bad;
  SourceOptions o;
  o.spec = "sim:lab.toml";
  ManualClock clock;
  try {
    open_source(o, clock);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("simulator"), std::string::npos) << e.what();
  }
}

TEST(DirSource, ImagesOfAnySizeInNameOrderLooped) {
  const auto dir = test::scratch_dir();
  io::write_png(dir / "b.png", pattern(13, 7, 2));
  io::write_png(dir / "a.png", pattern(641, 479, 1));
  io::write_png(dir / "c.png", pattern(1, 1, 3));
  std::ofstream(dir / "notes.txt") << "not an image";
  ManualClock clock;
  DirSource src(dir, 10.0, true, clock);
  EXPECT_EQ(src.count(), 3u);
  Frame f;
  const int sizes[][2] = {{641, 479}, {13, 7}, {1, 1}, {641, 479}};
  for (int i = 0; i < 4; ++i) {
    auto r = src.capture(f, 0);
    ASSERT_EQ(r.status, CaptureStatus::Frame) << r.message;
    EXPECT_EQ(f.width, sizes[i][0]);
    EXPECT_EQ(f.height, sizes[i][1]);
    EXPECT_EQ(f.format, vision::PixelFormat::Grey);
    EXPECT_EQ(f.row_bytes, f.width);
    EXPECT_EQ(f.stamp.t_ns, clock.now_ns());
    const ImageU8 want = pattern(sizes[i][0], sizes[i][1], i % 3 + 1);
    EXPECT_TRUE(std::equal(want.pixels().begin(), want.pixels().end(), f.pixels.begin()));
    // Paced at 10 fps on the source's clock: nothing until 100 ms have passed.
    EXPECT_EQ(src.capture(f, 0).status, CaptureStatus::Timeout);
    clock.advance(100 * kMs);
  }
}

TEST(DirSource, BadFilesAreSkippedAndTheEndIsReported) {
  const auto dir = test::scratch_dir();
  io::write_png(dir / "1.png", pattern(8, 8, 0));
  std::ofstream(dir / "2.png") << "this is not a PNG";
  ManualClock clock;
  DirSource src(dir, 1000.0, false, clock);
  Frame f;
  EXPECT_EQ(src.capture(f, 0).status, CaptureStatus::Frame);
  clock.advance(kMs);
  const auto bad = src.capture(f, 0);
  EXPECT_EQ(bad.status, CaptureStatus::Error);
  EXPECT_NE(bad.message.find("2.png"), std::string::npos) << bad.message;
  clock.advance(kMs);
  EXPECT_EQ(src.capture(f, 0).status, CaptureStatus::End);
  EXPECT_THROW(DirSource(dir / "missing", 10, true, clock), InputError);
  const auto empty = dir / "empty";
  std::filesystem::create_directories(empty);
  EXPECT_THROW(DirSource(empty, 10, true, clock), InputError);
}

// An image larger than any camera is an Error naming the file, not a frame of that size.
TEST(DirSource, ImagesLargerThanTheBoundAreErrors) {
  const auto dir = test::scratch_dir();
  io::write_png(dir / "1.png", pattern(kMaxSourceSide + 1, 2, 0));
  io::write_png(dir / "2.png", pattern(kMaxSourceSide, 2, 0));
  ManualClock clock;
  DirSource src(dir, 1000.0, false, clock);
  Frame f;
  const auto big = src.capture(f, 0);
  EXPECT_EQ(big.status, CaptureStatus::Error);
  EXPECT_NE(big.message.find("1.png: 8193x2: a frame must be 1x1 to 8192x8192"), std::string::npos) << big.message;
  EXPECT_LT(f.pixels.size(), size_t(kMaxSourceSide + 1)) << "no storage for the oversized image";
  clock.advance(kMs);
  EXPECT_EQ(src.capture(f, 0).status, CaptureStatus::Frame);
  EXPECT_EQ(f.width, kMaxSourceSide);
  EXPECT_EQ(frame_size_problem(0, 5), "0x5: a frame must be 1x1 to 8192x8192");
  EXPECT_EQ(frame_size_problem(640, 480), "");
}

// The Kinect source's reopen schedule after its device goes away: 250 ms, then doubling to 4 s, never
// sooner; a success starts again at 250 ms.
TEST(ReopenBackoff, DoublesToItsBoundAndWaitsInBetween) {
  ReopenBackoff b(KinectSource::kReopenFirstNs, KinectSource::kReopenMaxNs);
  EXPECT_TRUE(b.due(0)) << "the first try at once";
  int64_t now = 1000 * kMs;
  std::vector<int64_t> delays;
  for (int i = 0; i < 8; ++i) {
    b.failed(now);
    EXPECT_FALSE(b.due(now));
    const int64_t wait = b.wait_ns(now);
    EXPECT_FALSE(b.due(now + wait - 1));
    EXPECT_TRUE(b.due(now + wait));
    delays.push_back(wait / kMs);
    now += wait;
  }
  EXPECT_EQ(delays, (std::vector<int64_t>{250, 500, 1000, 2000, 4000, 4000, 4000, 4000}));
  EXPECT_EQ(b.failures(), 8u);
  b.succeeded();
  b.failed(now);
  EXPECT_EQ(b.wait_ns(now), 250 * kMs);
}

TEST(DirSource, RealImagesFromTheSharedData) {
  MRNAV_REQUIRE_DATA(frame, "flow/middlebury-gray/Venus/frame10.png");
  ManualClock clock;
  DirSource src(frame.parent_path(), 10, true, clock);
  Frame f;
  ASSERT_EQ(src.capture(f, 0).status, CaptureStatus::Frame);
  const ImageU8 want = io::read_gray(frame);
  EXPECT_EQ(f.width, want.width());
  EXPECT_TRUE(std::equal(want.pixels().begin(), want.pixels().end(), f.pixels.begin()));
}

// --- V4L2 through the fake device

struct V4l2Rig {
  ManualClock clock;
  FakeV4l2* fake = nullptr;
  std::unique_ptr<V4l2Source> source;
  explicit V4l2Rig(FakeV4l2::Options o = {}, SourceOptions::V4l2 v = {}) {
    auto dev = std::make_unique<FakeV4l2>(o);
    fake = dev.get();
    source = std::make_unique<V4l2Source>("/dev/video9", v, std::move(dev), clock);
  }
};

TEST(V4l2Source, NegotiatesAndReadsBackTheFormat) {
  FakeV4l2::Options o;
  o.max_width = 320;
  o.max_height = 240;
  o.row_padding = 64;
  SourceOptions::V4l2 v;
  v.width = 641;  // the driver adjusts: 320 max, even width
  v.height = 479;
  V4l2Rig rig(o, v);
  EXPECT_TRUE(rig.fake->streaming());
  EXPECT_EQ(rig.source->max_frame_bytes(), size_t(320 * 2 + 64) * 240);
  rig.fake->push_frame(10, 5 * kMs);
  Frame f;
  ASSERT_EQ(rig.source->capture(f, 100).status, CaptureStatus::Frame);
  EXPECT_EQ(f.width, 320);
  EXPECT_EQ(f.height, 240);
  EXPECT_EQ(f.format, vision::PixelFormat::Yuyv);
  EXPECT_EQ(f.row_bytes, 320 * 2 + 64);
  EXPECT_EQ(f.stamp.t_ns, 5 * kMs) << "the kernel's CLOCK_MONOTONIC stamp";
  // Luma at even bytes of each (padded) row.
  EXPECT_EQ(f.pixels[size_t(3) * f.row_bytes + 2 * 7], uint8_t(7 + 3 + 10));
  EXPECT_EQ(f.pixels[size_t(3) * f.row_bytes + 2 * 7 + 1], 128);
}

TEST(V4l2Source, GreyWhenAskedOrWhenYuyvIsMissing) {
  SourceOptions::V4l2 v;
  v.format = "grey";
  V4l2Rig grey({}, v);
  grey.fake->push_frame(0, kMs);
  Frame f;
  ASSERT_EQ(grey.source->capture(f, 100).status, CaptureStatus::Frame);
  EXPECT_EQ(f.format, vision::PixelFormat::Grey);
  FakeV4l2::Options only_grey;
  only_grey.formats = {V4L2_PIX_FMT_GREY};
  V4l2Rig fallback(only_grey);
  fallback.fake->push_frame(0, kMs);
  ASSERT_EQ(fallback.source->capture(f, 100).status, CaptureStatus::Frame);
  EXPECT_EQ(f.format, vision::PixelFormat::Grey);
  FakeV4l2::Options mjpeg;
  mjpeg.formats = {V4L2_PIX_FMT_MJPEG};
  try {
    V4l2Rig none(mjpeg);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("MJPG"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("/dev/video9"), std::string::npos) << e.what();
  }
}

TEST(V4l2Source, DrainsToTheNewestFrameAndCountsGaps) {
  V4l2Rig rig;
  Frame f;
  rig.fake->push_frame(1, 10 * kMs);
  ASSERT_EQ(rig.source->capture(f, 100).status, CaptureStatus::Frame);
  rig.fake->push_frame(2, 20 * kMs);
  rig.fake->push_frame(3, 30 * kMs);
  rig.fake->push_frame(4, 40 * kMs, 5);  // five frames lost by the driver before this one
  ASSERT_EQ(rig.source->capture(f, 100).status, CaptureStatus::Frame);
  EXPECT_EQ(f.stamp.t_ns, 40 * kMs) << "the newest of the three";
  EXPECT_EQ(f.dropped_before, 5u);
  EXPECT_EQ(rig.source->stats().skipped, 2u);
  EXPECT_EQ(rig.source->stats().dropped, 5u);
  // All four buffers are back with the driver: four more frames fit.
  for (int i = 0; i < 4; ++i) rig.fake->push_frame(uint8_t(5 + i), (50 + i) * kMs);
  ASSERT_EQ(rig.source->capture(f, 100).status, CaptureStatus::Frame);
  EXPECT_EQ(f.stamp.t_ns, 53 * kMs);
  EXPECT_EQ(rig.source->stats().dropped, 5u);
  EXPECT_EQ(rig.source->capture(f, 10).status, CaptureStatus::Timeout);
}

TEST(V4l2Source, ErrorBuffersEagainAndForeignClocks) {
  V4l2Rig rig;
  Frame f;
  rig.fake->push_frame(1, kMs, 0, true);
  const auto bad = rig.source->capture(f, 100);
  EXPECT_EQ(bad.status, CaptureStatus::Error);
  EXPECT_NE(bad.message.find("error flag"), std::string::npos) << bad.message;
  rig.fake->push_frame(2, 2 * kMs);
  rig.fake->fail_next_dqbuf_eagain(1);
  EXPECT_EQ(rig.source->capture(f, 100).status, CaptureStatus::Timeout);
  EXPECT_EQ(rig.source->capture(f, 100).status, CaptureStatus::Frame);
  EXPECT_EQ(rig.source->stats().error_buffers, 1u);

  FakeV4l2::Options o;
  o.monotonic = false;
  V4l2Rig foreign(o);
  foreign.fake->push_frame(1, 123);
  ASSERT_EQ(foreign.source->capture(f, 100).status, CaptureStatus::Frame);
  EXPECT_EQ(f.stamp.t_ns, foreign.clock.now_ns()) << "stamped on arrival when the kernel's clock is not monotonic";
}

TEST(V4l2Source, ReopensAfterTheDeviceVanishes) {
  SourceOptions::V4l2 v;
  v.reopen_ms = 500;
  V4l2Rig rig({}, v);
  Frame f;
  rig.fake->push_frame(1, kMs);
  ASSERT_EQ(rig.source->capture(f, 100).status, CaptureStatus::Frame);
  rig.fake->vanish();
  const auto gone = rig.source->capture(f, 100);
  EXPECT_EQ(gone.status, CaptureStatus::NoDevice);
  EXPECT_NE(gone.message.find("vanished"), std::string::npos) << gone.message;
  EXPECT_FALSE(rig.source->is_open());
  rig.fake->reappear();
  EXPECT_EQ(rig.source->capture(f, 1).status, CaptureStatus::NoDevice) << "waits reopen_ms before trying";
  rig.clock.advance(600 * kMs);
  EXPECT_EQ(rig.source->capture(f, 1).status, CaptureStatus::Timeout) << "reopened, no frame yet";
  EXPECT_TRUE(rig.source->is_open());
  EXPECT_EQ(rig.fake->opens(), 2);
  rig.fake->push_frame(9, 700 * kMs);
  ASSERT_EQ(rig.source->capture(f, 100).status, CaptureStatus::Frame);
  EXPECT_EQ(rig.source->stats().reopens, 1u);
}

// --- Kinect depth conversion (the fakenect replay is in test_kinect)

TEST(KinectDepth, RawToMetres) {
  EXPECT_TRUE(std::isnan(kinect_raw_to_metres(2047)));
  EXPECT_NEAR(kinect_raw_to_metres(0), 0.1236 * std::tan(1.1863), 1e-12);
  double last = 0;
  for (int raw = 0; raw < 1050; raw += 10) {
    const double d = kinect_raw_to_metres(static_cast<uint16_t>(raw), 100.0);
    ASSERT_TRUE(std::isfinite(d)) << raw;
    EXPECT_GT(d, last) << "depth grows with disparity";
    last = d;
  }
  EXPECT_NEAR(kinect_raw_to_metres(800), 0.1236 * std::tan(800 / 2842.5 + 1.1863), 1e-12);
  EXPECT_TRUE(std::isnan(kinect_raw_to_metres(1100))) << "past the fit's pole";
  EXPECT_TRUE(std::isnan(kinect_raw_to_metres(1040, 4.0))) << "beyond max depth";
  KinectDepthTable table(8.0);
  std::vector<uint16_t> raw = {0, 500, 2047, 900};
  ImageF m;
  table.convert(raw, m, 2, 2);
  EXPECT_FLOAT_EQ(m(1, 0), static_cast<float>(kinect_raw_to_metres(500)));
  EXPECT_TRUE(std::isnan(m(0, 1)));
}

}  // namespace
