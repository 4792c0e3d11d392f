// The profiler's parts: stage times from the GPU stage (marks, host parts, repeated names, timing off),
// the CPU stage (the matcher's own parts), the scripted drive, the dump selection, the pictures (the
// goal's grid lands on the current one at the recovered pose), and one in-process run on the simulator.
#include <cmath>
#include <filesystem>
#include <numeric>
#include <string_view>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "mrnav/core/error.hpp"
#include "mrnav/pipeline/gpu_stage.hpp"
#include "mrnav/pipeline/cpu_stage.hpp"
#include "mrnav/gpu/commands.hpp"
#include "mrnav/harness/pictures.hpp"
#include "mrnav/harness/profile.hpp"
#include "test_support.hpp"

using namespace mrnav;
namespace fs = std::filesystem;

namespace {

pipeline::Frame grey_frame(int w, int h, uint64_t id) {
  pipeline::Frame f;
  f.shape(w, h, vision::PixelFormat::Grey, w);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) f.pixels[size_t(y * w + x)] = uint8_t((x * 5 + y * 3 + int(id) * 7) & 0xFF);
  f.stamp = {id, int64_t(id) * 1000};
  return f;
}

// Marks a stage the GPU stage also marks ("pyramid", built because the marker says it reads it) and one
// of its own, and times a part of collect().
class Marker final : public pipeline::GpuExtension {
 public:
  const char* name() const override { return "marker"; }
  int pyramid_levels() const override { return 3; }
  void setup(gpu::Context&, const std::vector<pipeline::LevelSize>&, uint32_t) override {}
  void record(gpu::CommandList& cmd, const pipeline::GpuFrame&) override {
    cmd.mark("pyramid");
    cmd.mark("own");
  }
  void collect(const pipeline::GpuFrame&, pipeline::GpuOutput& out) override {
    const int64_t t = parts().begin();
    volatile double x = 0;
    for (int i = 0; i < 20000; ++i) x = x + std::sqrt(double(i));
    parts().end("marker work", t);
    out.gpu_stages.push_back({"after", 0.5});  // GPU work run from collect(), reported by the extension
  }
};

class StageTimesTest : public test::GpuTest {};

TEST_F(StageTimesTest, GpuStageReportsMarksHostPartsAndQualifiesRepeatedNames) {
  if (!ctx().has_timestamps()) GTEST_SKIP() << ctx().device_name() << " has no compute timestamps";
  std::vector<std::unique_ptr<pipeline::GpuExtension>> ext;
  ext.push_back(std::make_unique<Marker>());
  pipeline::GpuStage stage(ctx(), pipeline::PyramidShape{64, 48, 3, 0.5}, Intrinsics{}, std::move(ext));
  pipeline::GpuOutput out;
  for (uint64_t i = 1; i <= 2; ++i) ASSERT_TRUE(stage.process(grey_frame(80, 60, i), out));
  std::vector<std::string> names;
  for (const auto& s : out.gpu_stages) names.emplace_back(s.name);
  EXPECT_EQ(names, (std::vector<std::string>{"convert", "resize", "pyramid", "marker pyramid", "own", "after"}));
  double sum = 0;
  for (const auto& s : out.gpu_stages) sum += s.gpu_ms;
  EXPECT_NEAR(out.gpu_ms, sum, 1e-9);
  std::vector<std::string> host;
  for (const auto& h : out.host_stages.items()) {
    host.emplace_back(h.name);
    EXPECT_GE(h.cpu_ms, 0.0) << h.name;
  }
  EXPECT_EQ(host, (std::vector<std::string>{"upload", "record", "marker work", "collect"}));
  EXPECT_GT(out.host_stages.items()[2].cpu_ms, 0.0);

  // Profiling off: no marks, no host parts.
  stage.set_timing(false);
  ASSERT_TRUE(stage.process(grey_frame(80, 60, 3), out));
  EXPECT_EQ(out.gpu_stages.size(), 1u);  // only what the extension appends itself
  EXPECT_TRUE(out.host_stages.items().empty());
  stage.set_timing(true);
  ASSERT_TRUE(stage.process(grey_frame(80, 60, 4), out));
  EXPECT_EQ(out.gpu_stages.size(), 6u);
}

class TimedMatcher final : public pipeline::Matcher {
 public:
  const char* name() const override { return "timed"; }
  pipeline::MatchResult match(const pipeline::GpuOutput&, const robot::RobotState&) override {
    const int64_t t = parts().begin();
    spin();
    parts().end("grid", t);
    spin();
    return {};
  }
  static void spin() {
    volatile double x = 0;
    for (int i = 0; i < 200000; ++i) x = x + std::sqrt(double(i));
  }
};

TEST(CpuStageTimes, MatcherPartsAreStagesOfTheirOwnAndTheMatcherIsTheRest) {
  MonotonicClock clock;
  pipeline::StageProfile profile;
  pipeline::CpuStage cpu(std::make_unique<TimedMatcher>(), std::make_unique<pipeline::StandStill>(), clock, &profile);
  pipeline::GpuOutput out;
  robot::RobotState robot;
  const int64_t t0 = monotonic_ns();
  cpu.run(out, robot);
  const double wall = ns_to_ms(monotonic_ns() - t0);
  std::vector<std::string> names;
  double sum = 0;
  for (const auto& t : cpu.last_times().items()) names.emplace_back(t.name), sum += t.cpu_ms;
  ASSERT_EQ(names, (std::vector<std::string>{"grid", "matcher", "controller"}));
  EXPECT_GT(cpu.last_times().items()[0].cpu_ms, 0.0);
  EXPECT_GT(cpu.last_times().items()[1].cpu_ms, 0.0);
  EXPECT_LE(sum, wall + 1e-6);  // parts of the call, never more than it
  const auto snap = profile.snapshot();
  ASSERT_EQ(snap.stages.size(), 3u);
  EXPECT_EQ(snap.stages[0].name, "grid");
  cpu.set_timing(false);
  cpu.run(out, robot);
  EXPECT_TRUE(cpu.last_times().items().empty());
  EXPECT_EQ(profile.snapshot().stages[0].count, 1u);
}

TEST(ScriptedDrive, DrivesTowardsTheGoalAndBackAndAlwaysMoves) {
  const harness::ScriptedDrive d{Pose2{0, 0, 0}, Pose2{6, 0, 0}, 0.5, 1.0};  // 5 m out, 5 m back
  EXPECT_NEAR(d.pose(0).x, 0.0, 1e-12);
  EXPECT_NEAR(d.pose(10).x, 5.0, 1e-12);
  EXPECT_NEAR(d.pose(15).x, 2.5, 1e-12);
  EXPECT_NEAR(d.pose(20).x, 0.0, 1e-9);
  for (int k = 0; k < 60; ++k) {
    EXPECT_EQ(d.pose(k).theta, 0.0);
    EXPECT_NEAR(d.pose(k).y, 0.0, 1e-12);
    EXPECT_GT(std::abs(d.pose(k + 1).x - d.pose(k).x), 0.49) << k;
  }
  const harness::ScriptedDrive diag{Pose2{1, 1, 0.3}, Pose2{4, 5, 0.3}, 0.1, 1.0};
  EXPECT_NEAR(diag.pose(10).x, 1.0 + 0.6, 1e-9);
  EXPECT_NEAR(diag.pose(10).y, 1.0 + 0.8, 1e-9);
  EXPECT_NEAR(diag.pose(3).theta, std::atan2(4.0, 3.0), 1e-12);
}

TEST(DumpSelection, ListsAndPeriods) {
  const auto a = harness::parse_dump_frames("0, 10,20");
  EXPECT_EQ(a.frames, (std::vector<int64_t>{0, 10, 20}));
  EXPECT_TRUE(a.wants(10));
  EXPECT_FALSE(a.wants(11));
  const auto b = harness::parse_dump_frames("every:5");
  EXPECT_TRUE(b.wants(0));
  EXPECT_TRUE(b.wants(15));
  EXPECT_FALSE(b.wants(16));
  for (const char* bad : {"", "x", "1,,2", "every:0", "every:", "-3"}) {
    try {
      harness::parse_dump_frames(bad);
      ADD_FAILURE() << "'" << bad << "' accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("--dump-frames"), std::string::npos) << e.what();
    }
  }
}

// The grid picture: with the goal's grid equal to the current one and the identity pose, every occupied
// cell is drawn as "both" (yellow); moved by a pose, the overlap is gone and the goal's cells show alone.
TEST(Pictures, GoalGridLandsAtTheRecoveredPose) {
  match::GridGeometry geo;
  geo.cell = 0.1, geo.nx = 40, geo.ny = 40, geo.x0 = 0.0, geo.y0 = -2.0;
  match::OccupancyGrid grid(geo);
  for (int iy = 10; iy < 30; ++iy) grid.occupied(30, iy) = 1;  // a wall 3 m ahead
  for (int ix = 0; ix < geo.nx; ++ix)
    for (int iy = 0; iy < geo.ny; ++iy) grid.seen(ix, iy) = ix <= 30;
  const fs::path dir = test::scratch_dir();
  auto count_colour = [](const fs::path& png, cv::Vec3b bgr) {
    const cv::Mat m = cv::imread(png.string(), cv::IMREAD_COLOR);
    EXPECT_FALSE(m.empty()) << png;
    int n = 0;
    for (int y = 0; y < m.rows; ++y)
      for (int x = 0; x < m.cols; ++x) n += m.at<cv::Vec3b>(y, x) == bgr;
    return n;
  };
  const cv::Vec3b yellow(0, 220, 255), cyan(255, 190, 0);  // BGR of the picture's RGB (255, 220, 0), (0, 190, 255)
  pipeline::PictureInputs in;
  in.grid = &grid;
  in.goal_grid = &grid;
  in.goal_in_robot = Pose2{};
  auto files = harness::write_pictures(dir / "same", 7, in);
  ASSERT_EQ(files.size(), 1u);
  EXPECT_EQ(files[0].filename(), "00007-grid.png");
  const int s = std::clamp(800 / 40, 1, 8);
  EXPECT_EQ(count_colour(files[0], yellow), 20 * s * s);
  EXPECT_EQ(count_colour(files[0], cyan), 0);
  in.goal_in_robot = Pose2{-1.0, 0.0, 0.0};  // the goal lies 1 m behind: its wall at 2 m
  files = harness::write_pictures(dir / "moved", 7, in);
  EXPECT_EQ(count_colour(files[0], yellow), 0);
  EXPECT_EQ(count_colour(files[0], cyan), 20 * s * s);
}

TEST(Pictures, EveryPictureItsInputsAllow) {
  ImageU8 grey(48, 32, 100);
  FlowField flow(48, 32, 1.5f);
  flow.u(3, 3) = std::numeric_limits<float>::quiet_NaN();
  ImageF rho(24, 16, 0.5f);
  rho(0, 0) = 0.0f;
  match::LineSet lines{match::make_line(2, 2, 40, 2, 1), match::make_line(5, 5, 5, 30, 1)};
  const std::vector<match::LineCorrespondence> pairs{{1, 0, 1.0}};
  pipeline::PictureInputs in;
  in.input = &grey;
  in.flow = &flow;
  in.translational_flow = &flow;
  in.inverse_depth = &rho;
  in.lines = &lines;
  in.goal_lines = &lines;
  in.correspondences = pairs;
  in.caption = "test";
  const auto files = harness::write_pictures(test::scratch_dir(), 12, in);
  std::vector<std::string> names;
  for (const auto& f : files) {
    names.push_back(f.filename().string());
    const cv::Mat m = cv::imread(f.string());
    ASSERT_FALSE(m.empty()) << f;
    EXPECT_GE(m.cols, 640) << f;  // small images are enlarged to stay readable
  }
  EXPECT_EQ(names, (std::vector<std::string>{"00012-input.png", "00012-flow.png", "00012-translational-flow.png",
                                             "00012-inverse-depth.png", "00012-lines.png"}));
}

// One run of the profiler in this process on the simulator at a small size: every stage reported a time,
// the stages of a frame add up to no more than its time, and the validation layer saw nothing.
TEST(Profiler, SimulatorRunReportsEveryStage) {
  harness::ProfileOptions o;
  o.source = std::string("sim:") + MRNAV_SOURCE_DIR + "/config/scenarios/lab-6m.toml";
  o.frames = 4, o.warmup = 2, o.blocks = 2;
  o.width = 160, o.height = 120;
  harness::Profiler p(o);
  const harness::ProfileReport r = p.run();
  EXPECT_EQ(r.validation_errors, 0u);
  ASSERT_EQ(r.frames.size(), 4u);
  EXPECT_EQ(r.profiling.on_frames, 4);
  EXPECT_EQ(r.profiling.off_frames, 4);
  EXPECT_EQ(r.profiling.on_block_fps.size(), 2u);
  EXPECT_TRUE(r.not_run.empty() || !r.timestamps);
  std::vector<std::string> names;
  for (const auto& s : r.stages) {
    names.push_back(s.name);
    EXPECT_EQ(s.frames, 4) << s.name;
    EXPECT_GT(s.has_gpu ? s.gpu_ms.p50 : s.cpu_ms.p50, 0.0) << s.name;
    EXPECT_GT(s.mean_ms, 0.0) << s.name;
  }
  for (const char* want : {"upload", "record", "convert", "flf", "collect", "lines", "matcher", "controller"})
    EXPECT_NE(std::find(names.begin(), names.end(), want), names.end()) << "no stage " << want;
  // No pathway reads the GPU stage's pyramid above the working size (TV-L1 marks its own "pyramid").
  if (r.pathway != "flow-grid") {
    EXPECT_EQ(std::find(names.begin(), names.end(), "pyramid"), names.end());
  }
  if (r.pathway != "lines") {
    EXPECT_NE(std::find(names.begin(), names.end(), "grid"), names.end());
  }
  if (r.pathway == "flow-grid") {  // the optic-flow stages, the egomotion and depth stage's host side
    for (const char* want : {"flow", "egomotion", "rotational subtraction", "inverse depth", "ego+depth host"})
      EXPECT_NE(std::find(names.begin(), names.end(), want), names.end()) << "no stage " << want;
  }
  for (const auto& f : r.frames) {
    double sum = 0;
    for (size_t i = f.first; i < f.first + f.count; ++i) sum += r.samples[i].ms;
    EXPECT_LE(sum, f.frame_ms * 1.001 + 0.01) << "frame " << f.frame;
    EXPECT_GE(f.latency_ms, f.frame_ms * 0.999) << "frame " << f.frame;  // capture precedes the pipeline
  }
  double means = 0;
  for (const auto& s : r.stages) means += s.mean_ms;
  EXPECT_NEAR(r.sum_of_stages_ms, means, 1e-9);
  EXPECT_NEAR(r.unaccounted_ms, r.frame_mean_ms - r.sum_of_stages_ms, 1e-9);
}

// The line pathway: its matcher groups the lines itself (its own "lines" part, no "grid") and pictures
// them with the goal's and the correspondences it found.
TEST(Profiler, LinePathwayTimesItsLinesAndPicturesTheMatches) {
  harness::ProfileOptions o;
  o.source = std::string("sim:") + MRNAV_SOURCE_DIR + "/config/scenarios/lab-6m.toml";
  o.pathway = "lines";
  o.frames = 2, o.warmup = 1, o.overhead = false;
  o.width = 160, o.height = 120;
  o.dump_dir = test::scratch_dir();
  o.dump = harness::parse_dump_frames("2");
  harness::Profiler p(o);
  const harness::ProfileReport r = p.run();
  EXPECT_EQ(r.pathway, "lines");
  std::vector<std::string> names;
  for (const auto& s : r.stages) names.push_back(s.name);
  EXPECT_EQ(std::count(names.begin(), names.end(), "lines"), 1);
  EXPECT_EQ(std::find(names.begin(), names.end(), "grid"), names.end());
  std::vector<std::string> files;
  for (const auto& f : r.pictures) files.push_back(f.filename().string());
  EXPECT_EQ(files, (std::vector<std::string>{"00002-input.png", "00002-lines.png"}));
  const cv::Mat lines = cv::imread((o.dump_dir / "00002-lines.png").string());
  ASSERT_FALSE(lines.empty());
  EXPECT_GE(lines.cols, 2 * 640);  // the goal view beside this frame, each enlarged
}

// --flow: TV-L1 on every frame beside a pathway without it, timed by its marks, its flow pictured.
TEST(Profiler, FlowOptionTimesTvL1AndPicturesTheFlow) {
  harness::ProfileOptions o;
  o.source = std::string("sim:") + MRNAV_SOURCE_DIR + "/config/scenarios/lab-6m.toml";
  o.pathway = "depth-grid";
  o.flow = true;
  o.frames = 2, o.warmup = 1, o.overhead = false;
  o.width = 96, o.height = 72;
  o.dump_dir = test::scratch_dir();
  o.dump = harness::parse_dump_frames("2");
  harness::Profiler p(o);
  const harness::ProfileReport r = p.run();
  EXPECT_EQ(r.validation_errors, 0u);
  // TV-L1's own "pyramid" (unqualified: the GPU stage builds none that the pathway does not read).
  for (const char* want : {"pyramid", "flow"}) {
    const auto s = std::find_if(r.stages.begin(), r.stages.end(), [&](const harness::StageStats& x) { return x.name == want; });
    ASSERT_NE(s, r.stages.end()) << want;
    EXPECT_EQ(s->kind, harness::StageKind::Gpu) << want;
    EXPECT_GT(s->gpu_ms.p50, 0.0) << want;
  }
  const cv::Mat flow = cv::imread((o.dump_dir / "00002-flow.png").string());
  ASSERT_FALSE(flow.empty());
}

}  // namespace
