// `mrnav flow` as a user runs it: the .flo it writes read back by an independent reader (OpenCV's
// cv::readOpticalFlow) and compared with the same flow computed in this process; its JSON; and every kind
// of bad input giving one line that names the file and the problem, exit status 2, and no output file.
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/video/tracking.hpp>

#include "mrnav/core/io.hpp"
#include "mrnav/vision/flow_peers.hpp"
#include "mrnav/vision/tvl1.hpp"
#include "mrnav/vision/tvl1_ref.hpp"
#include "test_support.hpp"

using namespace mrnav;
using namespace mrnav::vision;
namespace fs = std::filesystem;

namespace {

using Result = test::CliResult;
using test::run_mrnav;
using test::slurp;

int lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

class FlowCli : public test::GpuTest {
 protected:
  void SetUp() override {
    GpuTest::SetUp();
    dir_ = test::scratch_dir() / "in";
    fs::create_directories(dir_);
    // A real pair at a small size (Grove3 area-resized), else a synthetic one.
    auto p0 = test::data_file("flow/middlebury-grove3/frame10.png");
    auto p1 = test::data_file("flow/middlebury-grove3/frame11.png");
    if (p0 && p1) {
      a_ = resize_area(io::read_gray(*p0), 96, 72);
      b_ = resize_area(io::read_gray(*p1), 96, 72);
    } else {
      const ImageF f = test::smooth_random_image(96, 72, 5);
      const ImageF g = ref::warp(f, ImageF(96, 72, 1.2f), ImageF(96, 72, -0.4f), Interp::Bicubic);
      a_ = ImageU8(96, 72), b_ = ImageU8(96, 72);
      for (size_t i = 0; i < a_.size(); ++i)
        a_[i] = uint8_t(std::clamp(f[i], 0.0f, 255.0f)), b_[i] = uint8_t(std::clamp(g[i], 0.0f, 255.0f));
    }
    io::write_png(dir_ / "a.png", a_);
    io::write_png(dir_ / "b.png", b_);
  }
  std::string in(const char* name) const { return (dir_ / name).string(); }
  Result mrnav(const std::string& args) const { return run_mrnav(dir_.parent_path(), args); }
  fs::path dir_;
  ImageU8 a_, b_;
};

TEST_F(FlowCli, FloAgreesWithAnIndependentReader) {
  const std::string flo = in("out.flo"), png = in("out.png");
  const Result r =
      mrnav("flow " + in("a.png") + " " + in("b.png") + " -o " + flo + " --png " + png + " --preset fast --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err, "");  // no warnings, no validation messages
  EXPECT_EQ(lines(r.out), 1);
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["width"], 96);
  EXPECT_EQ(j["height"], 72);
  EXPECT_GT(j["ms"].get<double>(), 0.0);
  EXPECT_FALSE(j["device"].get<std::string>().empty());
  EXPECT_FALSE(j.contains("epe"));

  const cv::Mat m = cv::readOpticalFlow(flo);
  ASSERT_FALSE(m.empty());
  ASSERT_EQ(m.type(), CV_32FC2);
  ASSERT_EQ(m.cols, 96);
  ASSERT_EQ(m.rows, 72);
  // The same flow in this process (same device, same code, same schedule: bit-identical).
  TvL1Pair pair(ctx(), 96, 72, TvL1Params::preset("fast"));
  const FlowField want = pair.run(a_, b_).flow;
  int mismatches = 0;
  double moving = 0;
  for (int y = 0; y < 72; ++y)
    for (int x = 0; x < 96; ++x) {
      const auto v = m.at<cv::Vec2f>(y, x);
      mismatches += v[0] != want.u(x, y) || v[1] != want.v(x, y);
      moving += std::hypot(v[0], v[1]);
    }
  EXPECT_EQ(mismatches, 0);
  EXPECT_GT(moving / (96 * 72), 0.1);  // a real flow, not zeros
  const ImageU8 grey = io::read_gray(png);
  EXPECT_EQ(grey.width(), 96);
  EXPECT_EQ(grey.height(), 72);
}

TEST_F(FlowCli, GroundTruthGivesTheEndPointError) {
  // Ground truth = the flow itself shifted by (0.5, 0): the error is 0.5 px at every pixel.
  const std::string flo = in("out.flo");
  ASSERT_EQ(mrnav("flow " + in("a.png") + " " + in("b.png") + " -o " + flo + " --preset fast").status, 0);
  FlowField truth = io::read_flo(flo);
  for (float& u : truth.u.pixels()) u += 0.5f;
  truth.u(3, 4) = 1e10f;  // unknown: left out
  io::write_flo(in("gt.flo"), truth);
  const Result r = mrnav("flow " + in("a.png") + " " + in("b.png") + " -o " + flo + " --gt " + in("gt.flo") +
                      " --preset fast --json");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_NEAR(j["epe"].get<double>(), 0.5, 1e-5);
  EXPECT_EQ(j["epe_pixels"], 96 * 72 - 1);
}

// One line on stderr that names the file (or what) and the problem; exit 2; no output written.
void expect_input_error(const Result& r, const std::string& names, const std::string& problem, const fs::path& out) {
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_EQ(lines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find(names), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(problem), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(FlowCli, BadInputIsOneLineAndExitTwo) {
  const fs::path out = dir_ / "never.flo";
  const std::string o = " -o " + out.string();
  {
    std::ofstream(dir_ / "empty.png");  // zero bytes
    std::ofstream(dir_ / "junk.png") << "this is not an image";
    std::ofstream(dir_ / "bad_tag.flo") << "PIEX and then some bytes";
    std::ofstream(dir_ / "config.toml") << "[flow]\nwarps = [2]\nlamda = 0.2\n";
  }
  io::write_png(dir_ / "small.png", ImageU8(40, 30, 7));
  FlowField half(96, 72);
  io::write_flo(dir_ / "short.flo", half);
  fs::resize_file(dir_ / "short.flo", 12 + 100);  // truncated data
  io::write_flo(dir_ / "other_size.flo", FlowField(40, 30));

  expect_input_error(mrnav("flow " + in("missing.png") + " " + in("b.png") + o), "missing.png", "no such file", out);
  expect_input_error(mrnav("flow " + in("a.png") + " " + in("junk.png") + o), "junk.png", "not a readable image", out);
  expect_input_error(mrnav("flow " + in("empty.png") + " " + in("b.png") + o), "empty.png", "empty file", out);
  expect_input_error(mrnav("flow " + in("a.png") + " " + in("small.png") + o), "small.png", "same size", out);
  expect_input_error(mrnav("flow " + in("a.png") + " " + in("b.png") + o + " --gt " + in("bad_tag.flo")), "bad_tag.flo",
                     "bad tag", out);
  expect_input_error(mrnav("flow " + in("a.png") + " " + in("b.png") + o + " --gt " + in("short.flo")), "short.flo",
                     "should be", out);
  expect_input_error(mrnav("flow " + in("a.png") + " " + in("b.png") + o + " --gt " + in("other_size.flo")),
                     "other_size.flo", "ground truth is 40x30", out);
  expect_input_error(mrnav("flow " + in("a.png") + " " + in("b.png") + o + " --config " + in("config.toml")),
                     "config.toml:3", "unknown key 'flow.lamda'", out);
  expect_input_error(mrnav("flow " + in("a.png") + " " + in("b.png") + o + " --tau 0.5"), "tau", "out of range", out);
}

}  // namespace

// `mrnav bench flow` at its smallest (one round, ten frames per rate, OpenCV's slow TV-L1 left out): every
// shared pair and every video row is there, with the errors of the methods it ran (the same bounds as
// the EPE tests: the quality preset within 5% of IPOL's reference, the video preset within 30% of the
// quality preset at its size). Times are printed, never asserted.
TEST_F(FlowCli, BenchFlowReportsEveryPairAndVideoRow) {
  const auto data = test::data_dir();
  if (!data || !fs::exists(*data / "flow/sintel-alley_1/clean/frame_0004.png")) GTEST_FAIL() << "shared data not found";
  const Result r = mrnav("bench flow --json --repeat 1 --frames 10 --skip-opencv-tvl1 --data " + data->string());
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  const std::map<std::string, double> quality_bound{{"Middlebury Grove3", 1.05 * 0.721},
                                                    {"Sintel alley_1 clean", 1.05 * 0.242},
                                                    {"Sintel alley_1 final", 1.05 * 0.274}};
  ASSERT_EQ(j["pairs"].size(), 3u);
  for (const auto& p : j["pairs"]) {
    const std::string name = p["pair"];
    ASSERT_TRUE(quality_bound.contains(name)) << name;
    EXPECT_LE(p["mrnav_quality"]["epe"].get<double>(), quality_bound.at(name)) << name;
    EXPECT_LT(p["mrnav_fast"]["epe"].get<double>(), 0.80) << name;
    EXPECT_LT(p["opencv_dis_medium"]["epe"].get<double>(), 1.0) << name;
    EXPECT_GT(p["mrnav_quality"]["ms"].get<double>(), 0.0) << name;
    EXPECT_GT(p["mrnav_quality"]["iterations"].get<int>(), 0) << name;
    EXPECT_TRUE(p["opencv_tvl1"]["ms"].is_null()) << name;  // left out
  }
  ASSERT_EQ(j["video"].size(), 4u);
  for (const auto& v : j["video"]) {
    EXPECT_GT(v["fps"].get<double>(), 0.0);
    EXPECT_GT(v["dispatches"].get<int>(), 0);
    EXPECT_LE(v["epe_ratio"].get<double>(), 1.3) << v.dump();
    EXPECT_NEAR(v["epe_ratio"].get<double>(), v["epe_video"].get<double>() / v["epe_quality"].get<double>(), 1e-9);
  }
}
