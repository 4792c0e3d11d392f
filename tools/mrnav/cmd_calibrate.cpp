// mrnav calibrate: a camera's intrinsics and lens distortion from views of a chessboard or a ChArUco board (a folder of
// images or a live V4L2 camera) with OpenCV's calibration, written as mrnav's camera.toml; or an
// OpenCV calibration YAML / ROS camera_info YAML imported into camera.toml. docs/calibration.md.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <optional>
#include <regex>
#include <set>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "command.hpp"
#include "mrnav/core/camera_file.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/pipeline/source.hpp"
#include "mrnav/pipeline/v4l2.hpp"
#include "mrnav/vision/ref.hpp"

namespace mrnav::cli {
namespace {

namespace fs = std::filesystem;

struct CalibrateOptions {
  std::string source;  // DIR or v4l2:/dev/videoN
  std::string import;  // FILE.yaml
  std::string board = "9x6";
  double square = 0.025;
  bool charuco = false;          // a ChArUco board (OpenCV contrib aruco) instead of a chessboard
  double marker = 0;             // ChArUco: the markers' side, metres (0: 0.7 squares)
  std::string dictionary = "5x5_100";
  std::string out;
  std::string dump;
  int views = 20;           // v4l2: views to take
  double interval = 1.0;    // v4l2: seconds between views taken
  double timeout = 300.0;   // v4l2: give up after this many seconds
  bool json = false;
};

// The calibration target: a chessboard (`board` counts its inner corners) or a ChArUco board (`board`
// counts its squares; markers in the white squares name every corner, so that a view need not show it
// whole).
struct Target {
  cv::Size board;
  double square = 0;
  cv::Ptr<cv::aruco::CharucoBoard> charuco;  // null for a chessboard
  std::string describe() const {
    return charuco ? fmt::format("{}x{} ChArUco", board.width, board.height)
                   : fmt::format("{}x{}", board.width, board.height);
  }
};

// The corners found in one image, and where they are on the board (metres, z = 0).
struct Detection {
  std::vector<cv::Point2f> corners;
  std::vector<int> ids;  // ChArUco corner ids (empty for a chessboard: every corner, row by row)
  std::vector<cv::Point3f> object;
};

// One image in which the board was found.
struct View {
  std::string name;  // file name (or frame-NNN for a camera)
  cv::Mat image;     // 8-bit grey
  Detection found;
};

cv::Size parse_board(const std::string& s, bool charuco) {
  int cols = 0, rows = 0;
  char x = 0, extra = 0;
  const int least = charuco ? 3 : 2;
  if (std::sscanf(s.c_str(), "%d%c%d%c", &cols, &x, &rows, &extra) != 3 || (x != 'x' && x != 'X') || cols < least ||
      rows < least || cols > 100 || rows > 100)
    throw InputError(fmt::format("--board '{}': expected COLSxROWS {}, e.g. {}", s,
                                 charuco ? "squares" : "inner corners", charuco ? "7x5" : "9x6"));
  // With equal counts a chessboard's corner order is ambiguous up to a quarter turn (two views of one
  // pose may be numbered differently); a board whose counts differ has one order. ChArUco's markers
  // number the corners.
  if (cols == rows && !charuco) throw InputError(fmt::format("--board '{}': use a board whose two counts differ", s));
  return {cols, rows};
}

// "5x5_100" -> cv::aruco::DICT_5X5_100 (OpenCV's predefined dictionaries, 4x4 to 7x7, 50 to 1000 markers).
int parse_dictionary(const std::string& s) {
  int bits = 0, bits2 = 0, count = 0;
  char extra = 0;
  const std::vector<int> counts = {50, 100, 250, 1000};
  if (std::sscanf(s.c_str(), "%dx%d_%d%c", &bits, &bits2, &count, &extra) == 3 && bits == bits2 && bits >= 4 &&
      bits <= 7) {
    const auto c = std::find(counts.begin(), counts.end(), count);
    if (c != counts.end()) return (bits - 4) * 4 + int(c - counts.begin());
  }
  throw InputError(fmt::format("--dictionary '{}': expected NxN_M with N 4 to 7 and M 50, 100, 250 or 1000, e.g. 5x5_100", s));
}

Target make_target(const CalibrateOptions& o) {
  Target t;
  t.board = parse_board(o.board, o.charuco);
  t.square = o.square;
  if (o.charuco) {
    const double marker = o.marker > 0 ? o.marker : 0.7 * o.square;
    if (marker >= o.square) throw InputError(fmt::format("--marker {}: must be smaller than --square {}", marker, o.square));
    t.charuco = cv::aruco::CharucoBoard::create(t.board.width, t.board.height, float(o.square), float(marker),
                                                cv::aruco::getPredefinedDictionary(parse_dictionary(o.dictionary)));
  }
  return t;
}

std::optional<Detection> find_charuco(const cv::Mat& grey, const Target& t) {
  std::vector<std::vector<cv::Point2f>> markers;
  std::vector<int> marker_ids;
  cv::aruco::detectMarkers(grey, t.charuco->dictionary, markers, marker_ids);
  if (marker_ids.empty()) return std::nullopt;
  Detection d;
  cv::aruco::interpolateCornersCharuco(markers, marker_ids, grey, t.charuco, d.corners, d.ids);
  // Four points fix a view's pose; six keep it from resting on one row of corners.
  if (d.corners.size() < 6) return std::nullopt;
  for (int id : d.ids) d.object.push_back(t.charuco->chessboardCorners[size_t(id)]);
  return d;
}

// Finds the board's corners and refines them to a fraction of a pixel.
std::optional<Detection> find_corners(const cv::Mat& grey, const Target& t) {
  if (t.charuco) return find_charuco(grey, t);
  const cv::Size board = t.board;
  std::vector<cv::Point2f> corners;
  if (!cv::findChessboardCorners(grey, board, corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE))
    return std::nullopt;
  // The search window must stay inside the squares around a corner, or the neighbouring corners pull
  // it: a third of the smallest corner spacing, at most OpenCV's usual 11.
  double spacing = 1e9;
  for (int r = 0; r < board.height; ++r)
    for (int c = 0; c < board.width; ++c) {
      const cv::Point2f p = corners[size_t(r * board.width + c)];
      if (c + 1 < board.width) spacing = std::min(spacing, double(cv::norm(p - corners[size_t(r * board.width + c + 1)])));
      if (r + 1 < board.height)
        spacing = std::min(spacing, double(cv::norm(p - corners[size_t((r + 1) * board.width + c)])));
    }
  const int half = std::clamp(int(spacing / 3.0), 2, 11);
  cv::cornerSubPix(grey, corners, cv::Size(half, half), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3));
  Detection d;
  d.corners = std::move(corners);
  for (int r = 0; r < board.height; ++r)
    for (int c = 0; c < board.width; ++c) d.object.emplace_back(float(c * t.square), float(r * t.square), 0.0f);
  return d;
}

bool is_image(const fs::path& p) {
  static const std::set<std::string> kinds = {".png", ".jpg", ".jpeg", ".pgm", ".ppm", ".bmp", ".tif", ".tiff"};
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return kinds.contains(e);
}

std::vector<View> views_from_dir(const fs::path& dir, const Target& board, cv::Size& size, int& images) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw InputError(fmt::format("{}: not a directory (nor v4l2:/dev/videoN)", dir.string()));
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (!e.is_regular_file() || !is_image(e.path())) continue;
    // The pictures an earlier run wrote into the folder are not views (the undistorted one has another
    // lens).
    const std::string stem = e.path().stem().string();
    if (stem.ends_with("-corners") || stem.ends_with("-undistorted")) {
      spdlog::info("{}: left out (a picture mrnav calibrate writes)", e.path().filename().string());
      continue;
    }
    files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) throw InputError(fmt::format("{}: no images (png, jpg, pgm, ppm, bmp, tif)", dir.string()));
  std::vector<View> views;
  for (const auto& f : files) {
    cv::Mat grey = cv::imread(f.string(), cv::IMREAD_GRAYSCALE);
    if (grey.empty()) throw InputError(fmt::format("{}: not an image OpenCV can read", f.string()));
    if (size.area() == 0) size = grey.size();
    if (grey.size() != size)
      throw InputError(fmt::format("{}: {}x{}, but {} is {}x{}: every view must come from the same camera mode",
                                   f.string(), grey.cols, grey.rows, files.front().string(), size.width, size.height));
    auto corners = find_corners(grey, board);
    spdlog::info("{}: {}", f.filename().string(), corners ? "board found" : "no board");
    if (corners) views.push_back({f.filename().string(), grey, std::move(*corners)});
  }
  images = int(files.size());
  return views;
}

// Live: frames from the camera through the daemon's V4L2 source; a frame is a view when the board is in
// it and at least `interval` seconds have passed since the last view taken (so that the user moves it).
std::vector<View> views_from_v4l2(const std::string& path, const CalibrateOptions& o, const Target& board, cv::Size& size,
                                  int& images, double& fps) {
  MonotonicClock clock;
  pipeline::SourceOptions::V4l2 v4l2;
  pipeline::V4l2Source source(path, v4l2, pipeline::make_kernel_v4l2(), clock);
  fps = v4l2.fps;
  spdlog::info("{}: show the {} board from different angles and distances; {} views wanted", source.describe(),
               board.describe(), o.views);
  pipeline::Frame frame;
  std::vector<View> views;
  const int64_t start = clock.now_ns();
  int64_t last_view = 0;
  while (int(views.size()) < o.views) {
    if (ns_to_s(clock.now_ns() - start) > o.timeout)
      throw Error(fmt::format("{}: {} of {} views after {} s; the board was not found often enough", path,
                              views.size(), o.views, o.timeout));
    const auto r = source.capture(frame, 200);
    if (r.status == pipeline::CaptureStatus::Timeout) continue;
    if (r.status != pipeline::CaptureStatus::Frame) {
      spdlog::warn("{}", r.message);
      if (r.status == pipeline::CaptureStatus::End) break;
      continue;
    }
    ++images;
    if (views.size() > 0 && ns_to_s(frame.stamp.t_ns - last_view) < o.interval) continue;
    const ImageF f = vision::ref::u8_to_float(frame.pixels, frame.width, frame.height, frame.row_bytes, frame.format);
    cv::Mat grey(frame.height, frame.width, CV_8U);
    for (int y = 0; y < frame.height; ++y)
      for (int x = 0; x < frame.width; ++x) grey.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(f(x, y));
    auto corners = find_corners(grey, board);
    if (!corners) continue;
    size = grey.size();
    last_view = frame.stamp.t_ns;
    views.push_back({fmt::format("frame-{:03d}.png", views.size() + 1), grey, std::move(*corners)});
    spdlog::info("view {}/{}", views.size(), o.views);
  }
  return views;
}

void write_rgb_png(const fs::path& path, const cv::Mat& bgr) {
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  io::write_png_rgb(path, rgb.cols, rgb.rows, rgb.ptr<uint8_t>());
}

// The detected corners (OpenCV's coloured rows) with the calibrated model's reprojections as white
// circles, and the view undistorted with the calibrated model.
void write_pictures(const View& v, const std::vector<cv::Point2f>& reprojected, const Target& t, const cv::Mat& camera,
                    const cv::Mat& distortion, const fs::path& corners_png, const fs::path& undistorted_png) {
  cv::Mat bgr;
  cv::cvtColor(v.image, bgr, cv::COLOR_GRAY2BGR);
  if (t.charuco) cv::aruco::drawDetectedCornersCharuco(bgr, v.found.corners, cv::noArray(), cv::Scalar(0, 0, 255));
  else cv::drawChessboardCorners(bgr, t.board, v.found.corners, true);
  for (const auto& p : reprojected) cv::circle(bgr, p, 6, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  write_rgb_png(corners_png, bgr);
  cv::Mat undistorted;
  cv::undistort(v.image, undistorted, camera, distortion);
  cv::cvtColor(undistorted, bgr, cv::COLOR_GRAY2BGR);
  write_rgb_png(undistorted_png, bgr);
}

// What an existing camera.toml says beyond the intrinsics (mount, fps, depth scale) is kept.
CameraFile start_from(const fs::path& out) {
  std::error_code ec;
  if (!fs::exists(out, ec)) return {};
  CameraFile c = read_camera_file(out);
  spdlog::info("{}: keeping its mount, fps and depth_scale", out.string());
  return c;
}

// mrnavd reads the camera from its own file: the same keys, in its [camera] section.
void print_mrnavd_camera(const Intrinsics& k) {
  fmt::print("for mrnavd.toml:\n[camera]\nwidth = {}\nheight = {}\nfx = {:.6g}\nfy = {:.6g}\ncx = {:.6g}\ncy = {:.6g}\n"
             "distortion = [{:.6g}, {:.6g}, {:.6g}, {:.6g}, {:.6g}]\n",
             k.width, k.height, k.fx, k.fy, k.cx, k.cy, k.distortion[0], k.distortion[1], k.distortion[2],
             k.distortion[3], k.distortion[4]);
}

int run_calibrate(const CalibrateOptions& o) {
  if (!(o.square > 0) || o.square > 10) throw InputError(fmt::format("--square {}: expected metres, > 0", o.square));
  const Target board = make_target(o);
  const fs::path out = o.out;
  cv::Size size;
  int images = 0;
  std::optional<double> fps;
  std::vector<View> views;
  if (o.source.starts_with("v4l2:")) {
    if (o.views < 3) throw InputError("--views: at least 3");
    double f = 0;
    views = views_from_v4l2(o.source.substr(5), o, board, size, images, f);
    fps = f;
  } else {
    views = views_from_dir(o.source, board, size, images);
  }
  // Zhang's planar method needs three views for the five intrinsics with skew; fewer cannot calibrate.
  if (views.size() < 3)
    throw InputError(fmt::format("{}: the {} board was found in {} of {} images; at least 3 are needed (10 or "
                                 "more from different angles give a good calibration)",
                                 o.source, board.describe(), views.size(), images));
  if (views.size() < 10) spdlog::warn("{} views: 10 or more from different angles give a better calibration", views.size());

  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> image;
  for (const auto& v : views) object.push_back(v.found.object), image.push_back(v.found.corners);
  cv::Mat camera, distortion;
  std::vector<cv::Mat> rvecs, tvecs;
  const double rms = cv::calibrateCamera(object, image, size, camera, distortion, rvecs, tvecs);
  if (!std::isfinite(rms) || camera.at<double>(0, 0) <= 0 || camera.at<double>(1, 1) <= 0)
    throw Error(fmt::format("{}: the calibration did not converge (RMS {})", o.source, rms));

  // Per view: the RMS distance between the detected corners and the model's reprojection.
  std::vector<double> view_rms;
  std::vector<std::vector<cv::Point2f>> reprojected(views.size());
  for (size_t i = 0; i < views.size(); ++i) {
    cv::projectPoints(object[i], rvecs[i], tvecs[i], camera, distortion, reprojected[i]);
    double sum = 0;
    for (size_t j = 0; j < object[i].size(); ++j) {
      const cv::Point2f d = reprojected[i][j] - image[i][j];
      sum += d.dot(d);
    }
    view_rms.push_back(std::sqrt(sum / double(object[i].size())));
  }

  CameraFile cam = start_from(out);
  auto& k = cam.intrinsics;
  k.width = size.width, k.height = size.height;
  k.fx = camera.at<double>(0, 0), k.fy = camera.at<double>(1, 1);
  k.cx = camera.at<double>(0, 2), k.cy = camera.at<double>(1, 2);
  for (int i = 0; i < 5; ++i) k.distortion[size_t(i)] = distortion.at<double>(i);
  if (fps) cam.fps = *fps;

  // Pictures: every view into --dump DIR; else the first view beside the output.
  std::vector<std::string> pictures;
  const auto picture = [&](const fs::path& a, const fs::path& b, size_t i) {
    write_pictures(views[i], reprojected[i], board, camera, distortion, a, b);
    pictures.push_back(a.string());
    pictures.push_back(b.string());
  };
  if (!o.dump.empty()) {
    fs::create_directories(o.dump);
    for (size_t i = 0; i < views.size(); ++i) {
      const std::string stem = fs::path(views[i].name).stem().string();
      if (o.source.starts_with("v4l2:")) {  // keep the camera's views, to calibrate again from the folder
        const cv::Mat& g = views[i].image;
        ImageU8 grey(g.cols, g.rows);
        std::copy(g.datastart, g.dataend, grey.pixels().begin());
        io::write_png(fs::path(o.dump) / views[i].name, grey);
      }
      picture(fs::path(o.dump) / (stem + "-corners.png"), fs::path(o.dump) / (stem + "-undistorted.png"), i);
    }
  } else {
    const fs::path base = out.parent_path() / out.stem();
    picture(base.string() + "-corners.png", base.string() + "-undistorted.png", 0);
  }

  write_camera_file(out, cam,
                    fmt::format("mrnav calibrate {} --board {}{} --square {}: {} of {} images show the board, RMS "
                                "reprojection error {:.3f} px",
                                o.source, o.board, o.charuco ? " --charuco" : "", o.square, views.size(), images, rms));

  nlohmann::json j;
  j["out"] = o.out;
  j["images"] = images;
  j["views"] = views.size();
  j["rms_px"] = rms;
  j["size"] = {size.width, size.height};
  j["fx"] = k.fx, j["fy"] = k.fy, j["cx"] = k.cx, j["cy"] = k.cy;
  j["distortion"] = k.distortion;
  nlohmann::json per_view = nlohmann::json::array();
  for (size_t i = 0; i < views.size(); ++i) per_view.push_back({{"name", views[i].name}, {"rms_px", view_rms[i]}});
  j["per_view"] = per_view;
  j["pictures"] = pictures;
  if (o.json) {
    print_json(j.dump());
  } else {
    for (size_t i = 0; i < views.size(); ++i) fmt::print("  {}: RMS {:.3f} px\n", views[i].name, view_rms[i]);
    fmt::print("wrote {}: {}x{}, fx {:.2f} fy {:.2f} cx {:.2f} cy {:.2f}, distortion [{:.4g}, {:.4g}, {:.4g}, {:.4g}, "
               "{:.4g}]; {} of {} images, RMS reprojection error {:.3f} px\n",
               o.out, size.width, size.height, k.fx, k.fy, k.cx, k.cy, k.distortion[0], k.distortion[1],
               k.distortion[2], k.distortion[3], k.distortion[4], views.size(), images, rms);
    fmt::print("pictures: {}\n", fmt::join(pictures, ", "));
    print_mrnavd_camera(k);
  }
  return kExitOk;
}

// --- import -----------------------------------------------------------------------------------------

// A matrix node of either format: OpenCV's !!opencv-matrix (rows, cols, dt, data) or ROS's (rows, cols,
// data); both are maps with a `data` sequence.
std::vector<double> read_matrix(const cv::FileNode& root, const std::string& file, const std::string& key,
                                int rows, int cols_min, int cols_max) {
  const cv::FileNode n = root[key];
  if (n.empty()) throw InputError(fmt::format("{}: key '{}' is missing", file, key));
  const cv::FileNode data = n.isMap() ? n["data"] : n;
  if (!data.isSeq()) throw InputError(fmt::format("{}: {}: expected a matrix with a 'data' list", file, key));
  std::vector<double> v;
  for (const auto& e : data) {
    if (!e.isReal() && !e.isInt()) throw InputError(fmt::format("{}: {}.data: expected numbers", file, key));
    v.push_back(e.real());
  }
  const int count = int(v.size());
  if (n.isMap() && !n["rows"].empty() && !n["cols"].empty() && int(n["rows"]) * int(n["cols"]) != count)
    throw InputError(fmt::format("{}: {}: rows x cols is {} x {} but data has {} numbers", file, key, int(n["rows"]),
                                 int(n["cols"]), count));
  if (count < rows * cols_min || count > rows * cols_max)
    throw InputError(fmt::format("{}: {}: {} numbers; expected {}", file, key, count,
                                 cols_min == cols_max ? fmt::format("{}", rows * cols_min)
                                                      : fmt::format("{} to {}", rows * cols_min, rows * cols_max)));
  for (double x : v)
    if (!std::isfinite(x)) throw InputError(fmt::format("{}: {}: a number is not finite", file, key));
  return v;
}

int read_size(const cv::FileNode& root, const std::string& file, const std::string& key) {
  const cv::FileNode n = root[key];
  if (n.empty()) throw InputError(fmt::format("{}: key '{}' is missing (camera.toml needs the image size)", file, key));
  if (!n.isInt() || int(n) < 1 || int(n) > 16384)
    throw InputError(fmt::format("{}: {}: expected a whole number of pixels, 1 to 16384", file, key));
  return int(n);
}

int run_import(const CalibrateOptions& o) {
  const std::string file = o.import;
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) throw InputError(fmt::format("{}: no such file", file));
  // OpenCV's YAML reader wants its "%YAML:1.0" directive, which ROS's files do not have.
  std::string text = io::read_text(file);
  const bool directive = text.starts_with("%YAML");
  if (!directive) text = "%YAML:1.0\n" + text;
  cv::FileStorage fsx;
  try {
    fsx.open(text, cv::FileStorage::READ | cv::FileStorage::MEMORY | cv::FileStorage::FORMAT_YAML);
  } catch (const cv::Exception& e) {
    // OpenCV says "... in function '(LINE): WHAT'"; the line counts the directive added above.
    std::smatch m;
    const std::string what = e.what();
    if (std::regex_search(what, m, std::regex(R"(\((\d+)\): ([^']*))")))
      throw InputError(fmt::format("{}:{}: not YAML OpenCV can read: {}", file, std::stoi(m[1]) - (directive ? 0 : 1),
                                   m[2].str()));
    throw InputError(fmt::format("{}: not a YAML file OpenCV can read: {}", file, e.err));
  }
  if (!fsx.isOpened()) throw InputError(fmt::format("{}: not a YAML file OpenCV can read", file));
  const cv::FileNode root = fsx.root();
  // ROS camera_info names its model; OpenCV's files do not (theirs is the same Brown-Conrady model).
  std::string format = "OpenCV";
  if (const cv::FileNode m = root["distortion_model"]; !m.empty()) {
    format = "ROS camera_info";
    const std::string model = m.isString() ? std::string(m) : "";
    if (model != "plumb_bob" && model != "rational_polynomial")
      throw InputError(fmt::format("{}: distortion_model '{}': mrnav's model is plumb_bob (k1 k2 p1 p2 k3)", file, model));
  }
  CameraFile cam = start_from(o.out);
  auto& k = cam.intrinsics;
  k.width = read_size(root, file, "image_width");
  k.height = read_size(root, file, "image_height");
  const auto m = read_matrix(root, file, "camera_matrix", 3, 3, 3);
  if (m[1] != 0 || m[3] != 0 || m[6] != 0 || m[7] != 0 || m[8] != 1 || !(m[0] > 0) || !(m[4] > 0))
    throw InputError(fmt::format("{}: camera_matrix: expected [fx 0 cx; 0 fy cy; 0 0 1] with fx, fy > 0 (mrnav has "
                                 "no skew)",
                                 file));
  k.fx = m[0], k.fy = m[4], k.cx = m[2], k.cy = m[5];
  // 4 (k3 = 0), 5, or OpenCV's longer forms whose terms past the fifth are all zero.
  const auto d = read_matrix(root, file, "distortion_coefficients", 1, 4, 14);
  for (size_t i = 5; i < d.size(); ++i)
    if (d[i] != 0)
      throw InputError(fmt::format("{}: distortion_coefficients: term {} is {}; mrnav's model has only k1 k2 p1 p2 k3",
                                   file, i + 1, d[i]));
  k.distortion = {};
  for (size_t i = 0; i < std::min<size_t>(5, d.size()); ++i) k.distortion[i] = d[i];
  write_camera_file(o.out, cam, fmt::format("mrnav calibrate --import {} ({} calibration)", file, format));
  if (o.json) {
    nlohmann::json j;
    j["out"] = o.out;
    j["import"] = file;
    j["format"] = format;
    j["size"] = {k.width, k.height};
    j["fx"] = k.fx, j["fy"] = k.fy, j["cx"] = k.cx, j["cy"] = k.cy;
    j["distortion"] = k.distortion;
    print_json(j.dump());
  } else {
    fmt::print("wrote {} from {} ({}): {}x{}, fx {:.2f} fy {:.2f} cx {:.2f} cy {:.2f}\n", o.out, file, format, k.width,
               k.height, k.fx, k.fy, k.cx, k.cy);
    print_mrnavd_camera(k);
  }
  return kExitOk;
}

Runner setup(CLI::App& cmd) {
  auto o = std::make_shared<CalibrateOptions>();
  cmd.add_option("SOURCE", o->source, "a folder of chessboard images, or v4l2:/dev/videoN for a live camera");
  cmd.add_option("--import", o->import, "an OpenCV calibration YAML or a ROS camera_info YAML to convert instead");
  cmd.add_option("--board", o->board, "the chessboard's inner corners, COLSxROWS (with --charuco: its squares)")
      ->capture_default_str();
  cmd.add_flag("--charuco", o->charuco, "the board is a ChArUco board (markers in its white squares)");
  cmd.add_option("--marker", o->marker, "ChArUco: the markers' side, metres (default: 0.7 squares)");
  cmd.add_option("--dictionary", o->dictionary, "ChArUco: the markers' dictionary, NxN_M")->capture_default_str();
  cmd.add_option("--square", o->square, "the side of one square, metres (only the extrinsics depend on it)")
      ->capture_default_str();
  cmd.add_option("-o,--out", o->out, "the camera.toml to write (its mount, fps and depth_scale are kept)")->required();
  cmd.add_option("--dump", o->dump, "write every view's corner and undistorted pictures here (default: the first "
                                    "view's, beside the output)");
  cmd.add_option("--views", o->views, "v4l2: views to take")->capture_default_str();
  cmd.add_option("--interval", o->interval, "v4l2: seconds between views taken")->capture_default_str();
  cmd.add_option("--timeout", o->timeout, "v4l2: give up after this many seconds")->capture_default_str();
  cmd.add_flag("--json", o->json, "Print one JSON object");
  return [o] {
    if (o->source.empty() == o->import.empty()) throw InputError("give either SOURCE (a folder or v4l2:/dev/videoN) or --import FILE");
    return o->import.empty() ? run_calibrate(*o) : run_import(*o);
  };
}

Register reg(nullptr, "calibrate", "Camera intrinsics and distortion from chessboard views, or imported; writes camera.toml",
             setup);

}  // namespace
}  // namespace mrnav::cli
