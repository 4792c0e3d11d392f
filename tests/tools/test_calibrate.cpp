// `mrnav calibrate` as a user runs it: chessboard views rendered through a known camera (intrinsics and
// distortion, mrnav's own lens model) calibrated back; OpenCV's sample chessboards (Debian's
// opencv-doc); OpenCV and ROS calibration files imported; and bad input as one line, exit 2, no output.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <random>

#include <Eigen/Geometry>
#include <fmt/core.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "mrnav/core/camera_file.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/ego/camera_model.hpp"
#include "test_support.hpp"

using namespace mrnav;
namespace fs = std::filesystem;

namespace {

using test::run_mrnav;

// The camera the views are rendered with: a wide-angle webcam's barrel distortion.
Intrinsics truth() {
  Intrinsics k;
  k.width = 640, k.height = 480;
  k.fx = 520.0, k.fy = 516.0, k.cx = 323.5, k.cy = 236.0;
  k.distortion = {-0.28, 0.09, 0.0012, -0.0008, 0.0};
  return k;
}

constexpr int kCols = 9, kRows = 6;  // inner corners
constexpr double kSquare = 0.025;    // metres

// A board's grey level at (x, y) on its plane, metres.
using Shade = std::function<double(double x, double y)>;

// The chessboard: inner corner (c, r) at (c, r) * kSquare, one white square of margin around its 10 x 7
// squares, mid grey beyond.
double chessboard(double x, double y) {
  const double u = x / kSquare + 1.0, v = y / kSquare + 1.0;  // squares from the board's corner
  if (u < -1 || v < -1 || u >= kCols + 2 || v >= kRows + 2) return 128;
  if (u < 0 || v < 0 || u >= kCols + 1 || v >= kRows + 1) return 235;  // white margin
  return (int(std::floor(u)) + int(std::floor(v))) % 2 == 0 ? 25 : 235;
}

// Renders a board as the camera sees it from `pose` (board -> camera), through the lens: every pixel is
// the mean of 4 x 4 samples, each sample's ray found by inverting the distortion
// (CameraModel::normalized). Grey noise of 2 levels on top.
class Renderer {
 public:
  explicit Renderer(const Intrinsics& k, Shade shade = chessboard) : k_(k), shade_(std::move(shade)) {
    const ego::CameraModel model(k);
    rays_.resize(size_t(k.width) * size_t(k.height) * kSamples * kSamples);
    size_t i = 0;
    for (int y = 0; y < k.height; ++y)
      for (int x = 0; x < k.width; ++x)
        for (int sy = 0; sy < kSamples; ++sy)
          for (int sx = 0; sx < kSamples; ++sx) {
            const auto n = model.normalized(x + (sx + 0.5) / kSamples - 0.5, y + (sy + 0.5) / kSamples - 0.5);
            rays_[i++] = n ? Eigen::Vector3d(n->x(), n->y(), 1.0) : Eigen::Vector3d::Zero();
          }
  }

  cv::Mat render(const Eigen::Isometry3d& board_to_camera, uint32_t seed) const {
    const Eigen::Matrix3d rt = board_to_camera.linear().transpose();
    const Eigen::Vector3d b = rt * board_to_camera.translation();
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, 2.0);
    cv::Mat img(k_.height, k_.width, CV_8U);
    size_t i = 0;
    for (int y = 0; y < k_.height; ++y)
      for (int x = 0; x < k_.width; ++x) {
        double sum = 0;
        for (int s = 0; s < kSamples * kSamples; ++s) sum += shade(rt * rays_[i++], b);
        img.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(sum / (kSamples * kSamples) + noise(rng));
      }
    return img;
  }

 private:
  static constexpr int kSamples = 4;
  // The board's shade where the ray (in board coordinates: a = R^T d from the camera centre -b) meets z = 0.
  double shade(const Eigen::Vector3d& a, const Eigen::Vector3d& b) const {
    if (a.isZero() || std::abs(a.z()) < 1e-12) return 128;
    const double lambda = b.z() / a.z();
    if (lambda <= 0) return 128;
    const Eigen::Vector3d p = lambda * a - b;
    return shade_(p.x(), p.y());
  }
  Intrinsics k_;
  Shade shade_;
  std::vector<Eigen::Vector3d> rays_;
};

// Board -> camera: the board's centre (`board_centre` on its plane) at `centre` (camera frame, metres),
// turned by `rx`, `ry`, `rz` degrees.
Eigen::Isometry3d pose(Eigen::Vector3d centre, double rx, double ry, double rz,
                       Eigen::Vector3d board_centre = {kSquare * (kCols - 1) / 2.0, kSquare * (kRows - 1) / 2.0, 0.0}) {
  const double d = M_PI / 180.0;
  const Eigen::Matrix3d r = (Eigen::AngleAxisd(rz * d, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(ry * d, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(rx * d, Eigen::Vector3d::UnitX()))
                                .toRotationMatrix();
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = r;
  t.translation() = centre - r * board_centre;
  return t;
}

// The largest distance between where two lens models put the same ray, over the pixels within `radius`
// of the principal point (a calibration is known only where its views put corners).
double max_pixel_difference(const Intrinsics& a, const Intrinsics& b, double radius) {
  const ego::CameraModel ma(a), mb(b);
  double worst = 0;
  for (int y = 0; y < a.height; y += 2)
    for (int x = 0; x < a.width; x += 2) {
      if (std::hypot(x - a.cx, y - a.cy) > radius) continue;
      const auto n = ma.normalized(x, y);
      if (!n) return INFINITY;
      worst = std::max(worst, (mb.pixel(*n) - Eigen::Vector2d(x, y)).norm());
    }
  return worst;
}

// The farthest any inner corner of the views lies from the principal point.
std::vector<Eigen::Vector3d> chessboard_corners() {
  std::vector<Eigen::Vector3d> corners;
  for (int row = 0; row < kRows; ++row)
    for (int col = 0; col < kCols; ++col) corners.emplace_back(col * kSquare, row * kSquare, 0.0);
  return corners;
}

double corner_radius(const Intrinsics& k, const std::vector<Eigen::Isometry3d>& poses,
                     const std::vector<Eigen::Vector3d>& corners) {
  const ego::CameraModel model(k);
  double r = 0;
  for (const auto& p : poses)
    for (const auto& corner : corners) {
      const Eigen::Vector3d c = p * corner;
      const Eigen::Vector2d px = model.pixel({c.x() / c.z(), c.y() / c.z()});
      r = std::max(r, std::hypot(px.x() - k.cx, px.y() - k.cy));
    }
  return r;
}

std::string quoted(const fs::path& p) { return fmt::format("'{}'", p.string()); }

TEST(Calibrate, RecoversTheCameraThatRenderedTheViews) {
  const fs::path dir = test::scratch_dir(), views = dir / "views";
  fs::create_directories(views);
  const Intrinsics k = truth();
  const Renderer renderer(k);
  // Twelve views at 0.4 to 0.6 m, tilted up to 35 degrees, reaching into the image's corners where the
  // distortion is largest.
  const std::vector<Eigen::Isometry3d> poses = {
      pose({0.0, 0.0, 0.45}, 0, 0, 0),          pose({-0.135, -0.095, 0.45}, 15, -15, 5),
      pose({0.135, -0.095, 0.45}, 15, 15, -5),   pose({-0.135, 0.095, 0.45}, -15, -15, -5),
      pose({0.135, 0.095, 0.45}, -15, 15, 5),    pose({0.0, 0.0, 0.55}, 35, 0, 0),
      pose({0.0, 0.0, 0.55}, 0, 35, 10),        pose({-0.12, 0.0, 0.5}, 0, -30, 0),
      pose({0.12, 0.0, 0.5}, 0, 30, 0),         pose({0.0, -0.09, 0.5}, 30, 0, 15),
      pose({0.0, 0.09, 0.5}, -30, 0, -15),      pose({0.02, 0.01, 0.6}, -10, 10, 30),
  };
  for (size_t i = 0; i < poses.size(); ++i)
    ASSERT_TRUE(cv::imwrite((views / fmt::format("view{:02d}.png", i)).string(), renderer.render(poses[i], uint32_t(i))));

  const fs::path out = dir / "camera.toml";
  const auto r = run_mrnav(dir, fmt::format("calibrate {} --board 9x6 --square {} -o {} --json", quoted(views),
                                            kSquare, quoted(out)));
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["views"], poses.size()) << "the board must be found in every view";
  const Intrinsics got = read_camera_file(out).intrinsics;
  const double radius = corner_radius(k, poses, chessboard_corners());
  const double lens = max_pixel_difference(k, got, radius);
  std::printf("rendered views: RMS %.3f px; fx %.2f fy %.2f cx %.2f cy %.2f; k = [%.4f %.4f %.5f %.5f %.4f]; "
              "lens model within %.3f px of the truth out to %.0f px from the centre (%.2f px over the whole image)\n",
              double(j["rms_px"]), got.fx, got.fy, got.cx, got.cy, got.distortion[0], got.distortion[1],
              got.distortion[2], got.distortion[3], got.distortion[4], lens, radius,
              max_pixel_difference(k, got, 1e9));
  // Noise-free geometry, 2 grey levels of noise: the corners are found to a few hundredths of a pixel.
  EXPECT_LT(double(j["rms_px"]), 0.1);
  EXPECT_EQ(got.width, k.width);
  EXPECT_EQ(got.height, k.height);
  // Tolerances: 0.5% on the focal lengths, 1.5 px on the principal point, and the whole lens model
  // (focal lengths, centre and distortion together) within 1 px of the truth at every pixel out to the
  // farthest corner the views show, where the lens itself moves a ray by more than 30 px (beyond, k3 is
  // extrapolated and only the views' coverage decides).
  EXPECT_NEAR(got.fx, k.fx, 0.005 * k.fx);
  EXPECT_NEAR(got.fy, k.fy, 0.005 * k.fy);
  EXPECT_NEAR(got.cx, k.cx, 1.5);
  EXPECT_NEAR(got.cy, k.cy, 1.5);
  EXPECT_NEAR(got.distortion[0], k.distortion[0], 0.02);
  EXPECT_GT(radius, 300.0) << "the views must reach into the image's corners (400 px out)";
  const double uncorrected = max_pixel_difference(k, Intrinsics{k.fx, k.fy, k.cx, k.cy, k.width, k.height, {}}, radius);
  std::printf("the lens alone moves a ray by up to %.1f px there\n", uncorrected);
  EXPECT_GT(uncorrected, 30.0);
  EXPECT_LT(lens, 1.0);
  // The pictures: the first view's corners and its undistorted image, beside the output.
  for (const char* name : {"camera-corners.png", "camera-undistorted.png"}) {
    const cv::Mat p = cv::imread((dir / name).string());
    ASSERT_FALSE(p.empty()) << name;
    EXPECT_EQ(p.cols, k.width);
    EXPECT_EQ(p.rows, k.height);
  }
}

// A ChArUco board (10 x 7 squares of 25 mm, 18 mm markers of OpenCV's 5x5_100 dictionary in the white
// squares), drawn from OpenCV's own marker bits and object points, seen through the same camera; views may
// cut the board off at the image's edge.
TEST(Calibrate, RecoversTheCameraFromChArUcoViews) {
  constexpr int kSquaresX = 10, kSquaresY = 7;
  constexpr double kSide = 0.025, kMarker = 0.018;
  const auto board = cv::aruco::CharucoBoard::create(kSquaresX, kSquaresY, float(kSide), float(kMarker),
                                                     cv::aruco::getPredefinedDictionary(cv::aruco::DICT_5X5_100));
  // Each marker's picture and which square holds it; the squares without one are black.
  constexpr int kSidePx = 7 * 12;
  std::vector<cv::Mat> pictures;
  std::map<std::pair<int, int>, size_t> square_marker;
  for (size_t i = 0; i < board->ids.size(); ++i) {
    cv::Mat m;
    board->dictionary->drawMarker(board->ids[i], kSidePx, m, 1);
    pictures.push_back(m);
    const auto& c = board->objPoints[i];
    const double x = (c[0].x + c[2].x) / 2, y = (c[0].y + c[2].y) / 2;
    square_marker[{int(std::floor(x / kSide)), int(std::floor(y / kSide))}] = i;
  }
  const Shade charuco = [&](double x, double y) -> double {
    const double u = x / kSide, v = y / kSide;
    if (u < -1 || v < -1 || u >= kSquaresX + 1 || v >= kSquaresY + 1) return 128;
    if (u < 0 || v < 0 || u >= kSquaresX || v >= kSquaresY) return 235;  // white margin
    const auto it = square_marker.find({int(std::floor(u)), int(std::floor(v))});
    if (it == square_marker.end()) return 25;
    // Where the point lies in the marker: along its first edge (the picture's x) and its last (y).
    const auto& c = board->objPoints[it->second];
    const Eigen::Vector2d p(x - c[0].x, y - c[0].y), ex(c[1].x - c[0].x, c[1].y - c[0].y),
        ey(c[3].x - c[0].x, c[3].y - c[0].y);
    const double a = p.dot(ex) / ex.squaredNorm(), b = p.dot(ey) / ey.squaredNorm();
    if (a < 0 || b < 0 || a >= 1 || b >= 1) return 235;
    const uint8_t bit = pictures[it->second].at<uint8_t>(int(b * kSidePx), int(a * kSidePx));
    return bit ? 235 : 25;
  };
  const fs::path dir = test::scratch_dir(), views = dir / "views";
  fs::create_directories(views);
  const Intrinsics k = truth();
  const Renderer renderer(k, charuco);
  const Eigen::Vector3d centre(kSide * kSquaresX / 2, kSide * kSquaresY / 2, 0);
  // As the chessboard's views, farther into the corners: there the board runs off the image.
  const std::vector<Eigen::Isometry3d> poses = {
      pose({0.0, 0.0, 0.45}, 0, 0, 0, centre),          pose({-0.16, -0.11, 0.45}, 15, -15, 5, centre),
      pose({0.16, -0.11, 0.45}, 15, 15, -5, centre),    pose({-0.16, 0.11, 0.45}, -15, -15, -5, centre),
      pose({0.16, 0.11, 0.45}, -15, 15, 5, centre),     pose({0.0, 0.0, 0.55}, 35, 0, 0, centre),
      pose({0.0, 0.0, 0.55}, 0, 35, 10, centre),        pose({-0.14, 0.0, 0.5}, 0, -30, 0, centre),
      pose({0.14, 0.0, 0.5}, 0, 30, 0, centre),         pose({0.0, -0.1, 0.5}, 30, 0, 15, centre),
      pose({0.0, 0.1, 0.5}, -30, 0, -15, centre),       pose({0.02, 0.01, 0.6}, -10, 10, 30, centre),
  };
  for (size_t i = 0; i < poses.size(); ++i)
    ASSERT_TRUE(cv::imwrite((views / fmt::format("view{:02d}.png", i)).string(), renderer.render(poses[i], uint32_t(100 + i))));

  const fs::path out = dir / "camera.toml";
  const auto r = run_mrnav(dir, fmt::format("calibrate {} --charuco --board 10x7 --square {} --marker {} "
                                            "--dictionary 5x5_100 -o {} --json",
                                            quoted(views), kSide, kMarker, quoted(out)));
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["views"], poses.size()) << "the board must be found in every view";
  const Intrinsics got = read_camera_file(out).intrinsics;
  std::vector<Eigen::Vector3d> corners;
  for (const auto& c : board->chessboardCorners) corners.emplace_back(c.x, c.y, c.z);
  const double radius = corner_radius(k, poses, corners);
  const double lens = max_pixel_difference(k, got, std::min(radius, 400.0));
  std::printf("ChArUco views: RMS %.3f px; fx %.2f fy %.2f cx %.2f cy %.2f; lens model within %.3f px of the truth "
              "out to %.0f px from the centre\n",
              double(j["rms_px"]), got.fx, got.fy, got.cx, got.cy, lens, std::min(radius, 400.0));
  // OpenCV's ChArUco corners (interpolated from the markers, then refined between them) are less exact
  // than its chessboard corners on the same camera (RMS 0.10 against 0.07 px here, the principal point
  // 1.7 px off against 0.2): 0.5% on the focal lengths, 2.5 px on the principal point and the lens model.
  EXPECT_LT(double(j["rms_px"]), 0.15);
  EXPECT_NEAR(got.fx, k.fx, 0.005 * k.fx);
  EXPECT_NEAR(got.fy, k.fy, 0.005 * k.fy);
  EXPECT_NEAR(got.cx, k.cx, 2.5);
  EXPECT_NEAR(got.cy, k.cy, 2.5);
  EXPECT_GT(radius, 300.0);
  EXPECT_LT(lens, 2.5);
  EXPECT_FALSE(cv::imread((dir / "camera-corners.png").string()).empty());
}

// OpenCV's own sample views (left01.jpg to left14.jpg, left10 absent: 13 views of a 9x6 board), from
// Debian's opencv-doc, which tools/deps.txt installs: a missing copy fails, it does not skip.
TEST(Calibrate, OpenCvSampleChessboardsReprojectWithinHalfAPixel) {
  const fs::path samples = "/usr/share/doc/opencv-doc/examples/data";
  const fs::path dir = test::scratch_dir(), views = dir / "left";
  fs::create_directories(views);
  int copied = 0;
  for (int i = 1; i <= 14; ++i) {
    const fs::path f = samples / fmt::format("left{:02d}.jpg", i);
    if (fs::exists(f)) fs::copy_file(f, views / f.filename()), ++copied;
  }
  ASSERT_EQ(copied, 13) << samples << ": OpenCV's sample chessboards are missing; install opencv-doc (tools/deps.txt)";
  const fs::path out = dir / "camera.toml";
  // The pictures go into the views' own folder: a second run must leave them out.
  const auto r = run_mrnav(dir, fmt::format("calibrate {} --board 9x6 -o {} --dump {} --json", quoted(views),
                                            quoted(out), quoted(views)));
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  std::printf("opencv-doc left*.jpg: board in %d of %d, RMS %.3f px\n", int(j["views"]), int(j["images"]),
              double(j["rms_px"]));
  EXPECT_EQ(j["images"], 13);
  EXPECT_GE(j["views"], 12);
  EXPECT_LT(double(j["rms_px"]), 0.5);
  const Intrinsics got = read_camera_file(out).intrinsics;
  EXPECT_EQ(got.width, 640);
  EXPECT_EQ(got.height, 480);
  EXPECT_EQ(j["pictures"].size(), 2 * size_t(j["views"]));
  EXPECT_TRUE(fs::exists(views / "left01-corners.png"));
  EXPECT_TRUE(fs::exists(views / "left01-undistorted.png"));
  const auto again = run_mrnav(dir, fmt::format("calibrate {} --board 9x6 -o {} --json", quoted(views), quoted(out)));
  ASSERT_EQ(again.status, 0) << again.err;
  const auto k = nlohmann::json::parse(again.out);
  EXPECT_EQ(k["images"], 13);
  EXPECT_EQ(k["rms_px"], j["rms_px"]);
}

TEST(Calibrate, TooFewViewsOrNoImagesIsOneLineAndExitTwo) {
  const fs::path dir = test::scratch_dir(), empty = dir / "empty", blank = dir / "blank";
  fs::create_directories(empty);
  fs::create_directories(blank);
  const fs::path out = dir / "camera.toml";
  auto r = run_mrnav(dir, "calibrate " + quoted(empty) + " -o " + quoted(out));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("no images"), std::string::npos) << r.err;
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(cv::imwrite((blank / fmt::format("{}.png", i)).string(), cv::Mat(120, 160, CV_8U, cv::Scalar(90 + i))));
  r = run_mrnav(dir, "calibrate " + quoted(blank) + " -o " + quoted(out));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("found in 0 of 4 images"), std::string::npos) << r.err;
  r = run_mrnav(dir, "calibrate " + quoted(blank) + " --board 7x7 -o " + quoted(out));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("--board '7x7'"), std::string::npos) << r.err;
  r = run_mrnav(dir, "calibrate " + quoted(dir / "nowhere") + " -o " + quoted(out));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("not a directory"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

void write_text(const fs::path& p, const std::string& s) { std::ofstream(p) << s; }

// An OpenCV calibration file as OpenCV writes it (cv::FileStorage, like its calibration sample).
TEST(CalibrateImport, OpenCvYaml) {
  const fs::path dir = test::scratch_dir(), yaml = dir / "opencv.yaml", out = dir / "camera.toml";
  {
    cv::FileStorage fs(yaml.string(), cv::FileStorage::WRITE);
    fs << "image_width" << 1280 << "image_height" << 720;
    fs << "camera_matrix" << (cv::Mat_<double>(3, 3) << 910.5, 0, 641.25, 0, 908.0, 359.75, 0, 0, 1);
    fs << "distortion_coefficients" << (cv::Mat_<double>(5, 1) << -0.31, 0.11, 0.0007, -0.0002, -0.02);
    fs << "avg_reprojection_error" << 0.21;
  }
  // The mount of an existing camera.toml stays.
  CameraFile before;
  before.intrinsics = truth();
  before.mount.height = 0.77;
  write_camera_file(out, before);
  const auto r = run_mrnav(dir, "calibrate --import " + quoted(yaml) + " -o " + quoted(out));
  ASSERT_EQ(r.status, 0) << r.err;
  const CameraFile c = read_camera_file(out);
  EXPECT_EQ(c.intrinsics.width, 1280);
  EXPECT_EQ(c.intrinsics.height, 720);
  EXPECT_DOUBLE_EQ(c.intrinsics.fx, 910.5);
  EXPECT_DOUBLE_EQ(c.intrinsics.fy, 908.0);
  EXPECT_DOUBLE_EQ(c.intrinsics.cx, 641.25);
  EXPECT_DOUBLE_EQ(c.intrinsics.cy, 359.75);
  const std::array<double, 5> d = {-0.31, 0.11, 0.0007, -0.0002, -0.02};
  EXPECT_EQ(c.intrinsics.distortion, d);
  EXPECT_DOUBLE_EQ(c.mount.height, 0.77);
}

const char* kRosCameraInfo = R"(image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [612.3, 0, 318.9, 0, 611.8, 244.1, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.112, -0.245, 0.0011, -0.0004, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [620.1, 0, 319.2, 0, 0, 621.4, 244.0, 0, 0, 0, 1, 0]
)";

TEST(CalibrateImport, RosCameraInfoYaml) {
  const fs::path dir = test::scratch_dir(), yaml = dir / "camera_info.yaml", out = dir / "camera.toml";
  write_text(yaml, kRosCameraInfo);
  const auto r = run_mrnav(dir, "calibrate --import " + quoted(yaml) + " -o " + quoted(out) + " --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out)["format"], "ROS camera_info");
  const Intrinsics k = read_camera_file(out).intrinsics;
  EXPECT_EQ(k.width, 640);
  EXPECT_EQ(k.height, 480);
  EXPECT_DOUBLE_EQ(k.fx, 612.3);
  EXPECT_DOUBLE_EQ(k.fy, 611.8);
  EXPECT_DOUBLE_EQ(k.cx, 318.9);
  EXPECT_DOUBLE_EQ(k.cy, 244.1);
  const std::array<double, 5> d = {0.112, -0.245, 0.0011, -0.0004, 0};
  EXPECT_EQ(k.distortion, d);
}

// Each broken file: exit 2, one line naming the file and the key, and no camera.toml.
TEST(CalibrateImport, BadFilesNameTheFileAndTheKey) {
  const fs::path dir = test::scratch_dir(), out = dir / "camera.toml";
  const std::string ros = kRosCameraInfo;
  auto replace = [&](const std::string& from, const std::string& to) {
    std::string s = ros;
    s.replace(s.find(from), from.size(), to);
    return s;
  };
  const std::vector<std::tuple<std::string, std::string, std::string>> cases = {
      {"no-matrix.yaml", replace("camera_matrix:", "camera_matrx:"), "key 'camera_matrix' is missing"},
      {"no-width.yaml", replace("image_width: 640", "width: 640"), "key 'image_width' is missing"},
      {"fisheye.yaml", replace("plumb_bob", "equidistant"), "distortion_model 'equidistant'"},
      {"short.yaml", replace("0, 0, 1]\ndistortion_model", "0]\ndistortion_model"), "camera_matrix"},
      {"skew.yaml", replace("612.3, 0, 318.9", "612.3, 4, 318.9"), "camera_matrix: expected [fx 0 cx"},
      {"nodist.yaml", replace("distortion_coefficients:", "distortion_coefs:"), "key 'distortion_coefficients'"},
      {"garbage.yaml", "{[: not yaml\n", "garbage.yaml"},
  };
  for (const auto& [name, text, what] : cases) {
    write_text(dir / name, text);
    const auto r = run_mrnav(dir, "calibrate --import " + quoted(dir / name) + " -o " + quoted(out));
    EXPECT_EQ(r.status, 2) << name << ": " << r.err;
    EXPECT_NE(r.err.find((dir / name).string()), std::string::npos) << name << ": " << r.err;
    EXPECT_NE(r.err.find(what), std::string::npos) << name << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << name;
  }
}

}  // namespace
