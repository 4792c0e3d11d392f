#include "mrnav/ego/sequence.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/core/stats.hpp"
#include "mrnav/ego/camera_model.hpp"

namespace mrnav::ego {
namespace fs = std::filesystem;

namespace {

fs::path numbered(const fs::path& dir, const char* sub, int i, const char* ext) {
  return dir / sub / fmt::format("{:06d}.{}", i, ext);
}

// Numbers of each non-empty, non-comment line.
std::vector<std::vector<double>> read_rows(const fs::path& path) {
  const std::string text = io::read_text(path);
  std::vector<std::vector<double>> rows;
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    std::istringstream ls(line);
    std::vector<double> row;
    std::string tok;
    while (ls >> tok) {
      char* end = nullptr;
      const double v = std::strtod(tok.c_str(), &end);
      if (end != tok.c_str() + tok.size() || !std::isfinite(v))
        throw InputError(fmt::format("{}:{}: '{}' is not a number", path.string(), line_no, tok));
      row.push_back(v);
    }
    if (!row.empty()) rows.push_back(std::move(row));
  }
  return rows;
}

Eigen::Isometry3d pose_from(const std::vector<double>& r, size_t at, const fs::path& path, size_t row) {
  Eigen::Quaterniond q(r[at + 6], r[at + 3], r[at + 4], r[at + 5]);
  if (!(std::abs(q.norm() - 1.0) < 1e-3))
    throw InputError(fmt::format("{}: pose {}: quaternion norm {:.6f} is not 1", path.string(), row + 1, q.norm()));
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = q.normalized().toRotationMatrix();
  t.translation() = Eigen::Vector3d(r[at], r[at + 1], r[at + 2]);
  return t;
}

Eigen::Isometry3d robot_pose3(const Pose2& p) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = Eigen::AngleAxisd(p.theta, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  t.translation() = Eigen::Vector3d(p.x, p.y, 0.0);
  return t;
}

}  // namespace

std::vector<Eigen::Isometry3d> read_tum_poses(const fs::path& path, bool with_time) {
  const auto rows = read_rows(path);
  const size_t n = with_time ? 8 : 7, at = with_time ? 1 : 0;
  std::vector<Eigen::Isometry3d> poses;
  for (size_t i = 0; i < rows.size(); ++i) {
    if (rows[i].size() != n)
      throw InputError(fmt::format("{}: pose {} has {} numbers, expected {} ({}tx ty tz qx qy qz qw)", path.string(),
                                   i + 1, rows[i].size(), n, with_time ? "t " : ""));
    poses.push_back(pose_from(rows[i], at, path, i));
  }
  return poses;
}

ImageF subsample(const ImageF& image, int stride) {
  if (stride <= 1) return image;
  ImageF out((image.width() + stride - 1) / stride, (image.height() + stride - 1) / stride);
  for (int y = 0; y < out.height(); ++y)
    for (int x = 0; x < out.width(); ++x) out(x, y) = image(x * stride, y * stride);
  return out;
}

CameraFile subsampled_camera(const CameraFile& camera, int stride) {
  CameraFile c = camera;
  if (stride <= 1) return c;
  const auto& k = camera.intrinsics;
  c.intrinsics = level_intrinsics(k, (k.width + stride - 1) / stride, (k.height + stride - 1) / stride, stride, stride);
  return c;
}

ImageF read_grey_float(const fs::path& path) {
  const ImageU8 g = io::read_gray(path);
  ImageF f(g.width(), g.height());
  for (size_t i = 0; i < g.size(); ++i) f[i] = g[i];
  return f;
}

ImageF read_depth_metres(const fs::path& path, double scale) {
  const ImageU16 d = io::read_u16(path);
  ImageF f(d.width(), d.height());
  for (size_t i = 0; i < d.size(); ++i) f[i] = static_cast<float>(d[i] / scale);
  return f;
}

Intrinsics read_intrinsics_txt(const fs::path& path) {
  const std::string text = io::read_text(path);
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  Intrinsics k;
  std::map<std::string, double> v;
  while (std::getline(in, line)) {
    ++line_no;
    if (const auto hash = line.find('#'); hash != std::string::npos) line.erase(hash);
    std::istringstream ls(line);
    std::string key, value, extra;
    if (!(ls >> key)) continue;
    if (!(ls >> value) || (ls >> extra))
      throw InputError(fmt::format("{}:{}: expected `key value`", path.string(), line_no));
    char* end = nullptr;
    const double d = std::strtod(value.c_str(), &end);
    if (end != value.c_str() + value.size() || !std::isfinite(d))
      throw InputError(fmt::format("{}:{}: '{}' is not a number", path.string(), line_no, value));
    v[key] = d;
  }
  for (const char* key : {"width", "height", "fx", "fy", "cx", "cy"})
    if (!v.count(key)) throw InputError(fmt::format("{}: no `{}`", path.string(), key));
  k.width = int(v["width"]), k.height = int(v["height"]);
  k.fx = v["fx"], k.fy = v["fy"], k.cx = v["cx"], k.cy = v["cy"];
  if (!(k.fx > 0) || !(k.fy > 0) || k.width <= 0 || k.height <= 0)
    throw InputError(fmt::format("{}: focal lengths and size must be positive", path.string()));
  const char* names[2][5] = {{"k1", "k2", "p1", "p2", "k3"}, {"d0", "d1", "d2", "d3", "d4"}};
  for (const auto& set : names)
    for (int i = 0; i < 5; ++i)
      if (v.count(set[i])) k.distortion[size_t(i)] = v[set[i]];
  return k;
}

namespace {

// The frames of a recorded folder, and their ground truth (matched by time stamp, else in order).
void read_recorded(Sequence& s, const fs::path& dir, std::vector<fs::path>& files,
                   std::vector<Eigen::Isometry3d>& poses) {
  std::error_code ec;
  fs::path images;
  for (const char* sub : {"image_0", "rgb", "images"})
    if (fs::is_directory(dir / sub, ec)) {
      images = dir / sub;
      break;
    }
  if (images.empty()) throw InputError(fmt::format("{}: intrinsics.txt but no image_0/, rgb/ or images/", dir.string()));
  for (const auto& e : fs::directory_iterator(images, ec))
    if (e.path().extension() == ".png") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  if (files.size() < 2) throw InputError(fmt::format("{}: fewer than two PNG frames", images.string()));
  (void)s;
  const fs::path gt = dir / "groundtruth.txt";
  if (!fs::exists(gt, ec)) return;
  const auto rows = read_rows(gt);
  std::vector<double> times;
  std::vector<Eigen::Isometry3d> all;
  for (size_t i = 0; i < rows.size(); ++i) {
    if (rows[i].size() != 8)
      throw InputError(fmt::format("{}: pose {} has {} numbers, expected 8 (t tx ty tz qx qy qz qw)", gt.string(),
                                   i + 1, rows[i].size()));
    times.push_back(rows[i][0]);
    all.push_back(pose_from(rows[i], 1, gt, i));
  }
  // By time stamp: every frame's name is a time with a ground-truth row within 20 ms.
  std::vector<Eigen::Isometry3d> by_time;
  for (const auto& f : files) {
    const std::string stem = f.stem().string();
    char* end = nullptr;
    const double t = std::strtod(stem.c_str(), &end);
    if (end != stem.c_str() + stem.size()) break;
    size_t best = 0;
    for (size_t i = 1; i < times.size(); ++i)
      if (std::abs(times[i] - t) < std::abs(times[best] - t)) best = i;
    if (times.empty() || !(std::abs(times[best] - t) <= 0.02)) break;
    by_time.push_back(all[best]);
  }
  if (by_time.size() == files.size()) {
    poses = std::move(by_time);
  } else if (all.size() == files.size()) {
    poses = std::move(all);
  } else {
    throw InputError(fmt::format("{}: {} poses for {} frames, and the frame names are not its time stamps",
                                 gt.string(), all.size(), files.size()));
  }
}

}  // namespace

Sequence read_sequence(const fs::path& dir, const std::optional<Intrinsics>& intrinsics, double depth_scale) {
  Sequence s;
  s.dir_ = dir;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw InputError(fmt::format("{}: not a directory", dir.string()));
  if (fs::exists(dir / "img_prev.png", ec) && fs::exists(dir / "img_curr.png", ec)) {
    s.layout_ = Sequence::Layout::RgbdPair;
    s.frames_ = 2;
    s.depth_scale_ = depth_scale > 0 ? depth_scale : 5000.0;
    if (fs::exists(dir / "pose_prev.txt", ec) && fs::exists(dir / "pose_curr.txt", ec)) {
      const auto a = read_tum_poses(dir / "pose_prev.txt", false), b = read_tum_poses(dir / "pose_curr.txt", false);
      if (a.size() != 1 || b.size() != 1)
        throw InputError(fmt::format("{}: pose_prev.txt and pose_curr.txt must hold one pose each", dir.string()));
      s.poses_ = {a[0], b[0]};
    }
  } else if (fs::is_directory(dir / "frames", ec)) {
    s.layout_ = Sequence::Layout::Render;
    s.depth_scale_ = depth_scale > 0 ? depth_scale : 1000.0;
    while (fs::exists(numbered(dir, "frames", s.frames_, "png"), ec)) ++s.frames_;
    if (s.frames_ < 2) throw InputError(fmt::format("{}: fewer than two frames in frames/ (000000.png, ...)", dir.string()));
    if (fs::exists(dir / "poses.txt", ec)) {
      s.poses_ = read_tum_poses(dir / "poses.txt", true);
      if (static_cast<int>(s.poses_.size()) < s.frames_)
        throw InputError(fmt::format("{}: {} poses for {} frames", (dir / "poses.txt").string(), s.poses_.size(),
                                     s.frames_));
    }
    if (fs::exists(dir / "odometry.txt", ec)) {
      for (const auto& r : read_rows(dir / "odometry.txt")) {
        if (r.size() < 4)
          throw InputError(fmt::format("{}: odometry rows are `t x y theta`", (dir / "odometry.txt").string()));
        s.odometry_.push_back({r[1], r[2], r[3]});
      }
      if (static_cast<int>(s.odometry_.size()) < s.frames_) s.odometry_.clear();
    }
    if (fs::exists(dir / "camera.toml", ec)) {
      // camera.toml also says how the depth images are scaled (metres per unit; 0 = no depth data).
      s.camera_ = read_camera_file(dir / "camera.toml");
      if (!(depth_scale > 0) && s.camera_.depth_scale > 0) s.depth_scale_ = 1.0 / s.camera_.depth_scale;
      s.has_mount_ = true;
    }
  } else if (fs::exists(dir / "intrinsics.txt", ec)) {
    s.layout_ = Sequence::Layout::Recorded;
    read_recorded(s, dir, s.files_, s.poses_);
    s.frames_ = static_cast<int>(s.files_.size());
    s.camera_.intrinsics = read_intrinsics_txt(dir / "intrinsics.txt");
    s.has_mount_ = false;
  } else {
    throw InputError(fmt::format("{}: neither a rendered sequence (frames/, poses.txt, camera.toml), an RGB-D pair "
                                 "(img_prev.png, img_curr.png) nor a recorded folder (intrinsics.txt, image_0/ or rgb/)",
                                 dir.string()));
  }
  if (intrinsics) {
    s.camera_.intrinsics = *intrinsics;
  } else if (!s.has_mount_ && s.layout_ != Sequence::Layout::Recorded) {
    throw InputError(fmt::format("{}: no camera.toml; give the intrinsics (--intrinsics or --camera)", dir.string()));
  }
  const ImageF f0 = s.frame(0);
  auto& k = s.camera_.intrinsics;
  if (s.layout_ == Sequence::Layout::Recorded && !intrinsics) {
    if (k.width != f0.width() || k.height != f0.height())
      throw InputError(fmt::format("{}: frames are {}x{} but intrinsics.txt says {}x{}", dir.string(), f0.width(),
                                   f0.height(), k.width, k.height));
  } else if (!s.has_mount_ || intrinsics) {
    k.width = f0.width(), k.height = f0.height();
  } else if (k.width != f0.width() || k.height != f0.height()) {
    throw InputError(fmt::format("{}: frames are {}x{} but camera.toml says {}x{}", dir.string(), f0.width(),
                                 f0.height(), k.width, k.height));
  }
  return s;
}

fs::path Sequence::frame_path(int i) const {
  if (layout_ == Layout::RgbdPair) return dir_ / (i == 0 ? "img_prev.png" : "img_curr.png");
  if (layout_ == Layout::Recorded) return files_.at(size_t(i));
  return numbered(dir_, "frames", i, "png");
}

bool Sequence::has_depth(int i) const {
  std::error_code ec;
  if (layout_ == Layout::RgbdPair) return i == 0 && fs::exists(dir_ / "dep_prev.png", ec);
  return fs::exists(numbered(dir_, "depth", i, "png"), ec);
}

bool Sequence::has_flow(int i) const {
  std::error_code ec;
  return layout_ == Layout::Render && fs::exists(numbered(dir_, "flow", i, "flo"), ec);
}

ImageF Sequence::frame(int i) const {
  ImageF f = read_grey_float(frame_path(i));
  if (frames_ > 0 && camera_.intrinsics.width > 0 &&
      (f.width() != camera_.intrinsics.width || f.height() != camera_.intrinsics.height))
    throw InputError(fmt::format("{}: {}x{}, but the sequence is {}x{}", frame_path(i).string(), f.width(), f.height(),
                                 camera_.intrinsics.width, camera_.intrinsics.height));
  return f;
}

ImageF Sequence::depth(int i) const {
  const fs::path p = layout_ == Layout::RgbdPair ? dir_ / "dep_prev.png" : numbered(dir_, "depth", i, "png");
  ImageF d = read_depth_metres(p, depth_scale_);
  if (d.width() != camera_.intrinsics.width || d.height() != camera_.intrinsics.height)
    throw InputError(fmt::format("{}: depth is {}x{}, the frames {}x{}", p.string(), d.width(), d.height(),
                                 camera_.intrinsics.width, camera_.intrinsics.height));
  return d;
}

FlowField Sequence::flow(int i) const {
  const fs::path p = numbered(dir_, "flow", i, "flo");
  FlowField f = io::read_flo(p);
  if (f.width() != camera_.intrinsics.width || f.height() != camera_.intrinsics.height)
    throw InputError(fmt::format("{}: flow is {}x{}, the frames {}x{}", p.string(), f.width(), f.height(),
                                 camera_.intrinsics.width, camera_.intrinsics.height));
  return f;
}

Motion Sequence::motion(int i) const {
  if (poses_.empty()) throw InputError(fmt::format("{}: no ground-truth poses", dir_.string()));
  return Motion::between(poses_[size_t(i)], poses_[size_t(i) + 1]);
}

Motion Sequence::motion(int i, int j) const {
  if (poses_.empty()) throw InputError(fmt::format("{}: no ground-truth poses", dir_.string()));
  return Motion::between(poses_.at(size_t(i)), poses_.at(size_t(j)));
}

std::optional<double> Sequence::odometry_distance(int i) const {
  if (odometry_.empty() || !has_mount_ || i + 1 >= static_cast<int>(odometry_.size())) return std::nullopt;
  const Eigen::Isometry3d t_rc = camera_.mount.robot_from_camera();
  const Eigen::Isometry3d t_ab =
      t_rc.inverse() * robot_pose3(odometry_[size_t(i)]).inverse() * robot_pose3(odometry_[size_t(i) + 1]) * t_rc;
  return t_ab.translation().norm();
}

DepthError depth_error(const ImageF& estimate, const ImageF& truth, bool align_median) {
  DepthError e;
  std::vector<double> ratios;
  size_t with_truth = 0;
  for (size_t i = 0; i < truth.size(); ++i) {
    if (!(truth[i] > 0)) continue;
    ++with_truth;
    if (estimate[i] > 0 && std::isfinite(estimate[i])) ratios.push_back(double(truth[i]) / estimate[i]);
  }
  e.pixels = ratios.size();
  e.coverage = with_truth ? double(e.pixels) / double(with_truth) : 0.0;
  if (ratios.empty()) return e;
  e.median_ratio = stats::median(ratios);
  const double s = align_median ? e.median_ratio : 1.0;
  double sum = 0;
  size_t within = 0;
  for (size_t i = 0; i < truth.size(); ++i) {
    if (!(truth[i] > 0) || !(estimate[i] > 0) || !std::isfinite(estimate[i])) continue;
    const double d = s * estimate[i], g = truth[i];
    sum += std::abs(d - g) / g;
    if (std::max(d / g, g / d) < 1.25) ++within;
  }
  e.abs_rel = sum / double(e.pixels);
  e.within_125 = double(within) / double(e.pixels);
  return e;
}

}  // namespace mrnav::ego
