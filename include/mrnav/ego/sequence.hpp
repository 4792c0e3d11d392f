#pragma once
// Sequences on disk that `mrnav ego --sequence` and `mrnav bases learn` read, with their ground truth:
//  - a rendered or recorded sequence (the simulator's layout, `mrnav sim render`): frames/%06d.png,
//    optional depth/%06d.png (16-bit, millimetres), flow/%06d.flo (exact flow i -> i+1), poses.txt (TUM:
//    `t tx ty tz qx qy qz qw`, world from camera, camera axes x right / y down / z forward), odometry.txt
//    (`t x y theta`: the robot's odometry, metres and radians) and camera.toml (with an optional
//    `depth_scale`, metres per depth unit, default 0.001);
//  - an RGB-D pair in the layout of the TUM RGB-D pair of the evaluation data (docs/testing.md): img_prev.png, img_curr.png,
//    dep_prev.png (16-bit, metres * 5000), pose_prev.txt and pose_curr.txt (`tx ty tz qx qy qz qw`);
//  - a recorded image folder in the layout of the evaluation data's recorded sequences (KITTI, TUM; docs/testing.md): the frames as PNGs in
//    image_0/, rgb/ or images/ (in name order), intrinsics.txt (`key value` lines: width, height, fx, fy,
//    cx, cy and optionally k1 k2 p1 p2 k3 or d0..d4; other keys ignored) and optionally groundtruth.txt
//    (TUM with timestamps, world from camera), matched to the frames by the timestamp in the file name
//    (within 20 ms) or, failing that, one row per frame in order.
// Every reader throws InputError naming the file and what is wrong with it.
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "mrnav/core/camera_file.hpp"
#include "mrnav/core/image.hpp"
#include "mrnav/ego/motion.hpp"

namespace mrnav::ego {

class Sequence {
 public:
  enum class Layout { Render, RgbdPair, Recorded };

  Layout layout() const { return layout_; }
  const std::filesystem::path& dir() const { return dir_; }
  const CameraFile& camera() const { return camera_; }
  bool has_mount() const { return has_mount_; }  // camera.toml present (it carries the mount)
  int frames() const { return frames_; }
  bool has_poses() const { return !poses_.empty(); }
  bool has_odometry() const { return !odometry_.empty(); }
  bool has_depth(int i) const;
  bool has_flow(int i) const;
  double depth_scale() const { return depth_scale_; }  // file units per metre

  ImageF frame(int i) const;         // grey, 0..255
  ImageF depth(int i) const;         // metres, 0 = no reading
  FlowField flow(int i) const;       // exact flow i -> i+1 (render layout)
  Motion motion(int i) const;        // ground truth i -> i+1 (requires poses)
  Motion motion(int i, int j) const; // ground truth i -> j
  const Eigen::Isometry3d& pose(int i) const { return poses_[size_t(i)]; }
  // The camera's displacement i -> i+1 from the robot's odometry and the camera mount (metres).
  std::optional<double> odometry_distance(int i) const;
  std::filesystem::path frame_path(int i) const;

  friend Sequence read_sequence(const std::filesystem::path&, const std::optional<Intrinsics>&, double);

 private:
  Layout layout_ = Layout::Render;
  std::filesystem::path dir_;
  CameraFile camera_;
  bool has_mount_ = false;
  int frames_ = 0;
  double depth_scale_ = 1000.0;
  std::vector<Eigen::Isometry3d> poses_;
  std::vector<Pose2> odometry_;
  std::vector<std::filesystem::path> files_;  // the frames of a recorded folder
};

// intrinsics.txt of a recorded folder (the layout above); InputError naming the file and line.
Intrinsics read_intrinsics_txt(const std::filesystem::path& path);

// Reads the layout found in `dir`. `intrinsics` overrides (or, for the RGB-D pair, supplies) the camera;
// its width and height are taken from the frames. depth_scale <= 0: the layout's default.
Sequence read_sequence(const std::filesystem::path& dir, const std::optional<Intrinsics>& intrinsics,
                       double depth_scale = 0.0);

// TUM pose line(s): `[t] tx ty tz qx qy qz qw`.
std::vector<Eigen::Isometry3d> read_tum_poses(const std::filesystem::path& path, bool with_time);

// Depth accuracy of an estimate against ground truth (both metres, 0 = none), over pixels valid in both.
struct DepthError {
  double abs_rel = 0;      // mean |d - d_gt| / d_gt
  double within_125 = 0;   // share with max(d / d_gt, d_gt / d) < 1.25
  double median_ratio = 0; // median d_gt / d (1 when the scale is right)
  size_t pixels = 0;       // compared pixels
  double coverage = 0;     // compared / pixels with ground truth
};
// `align_median`: scale the estimate by the median ratio first (for an estimate without metric scale).
DepthError depth_error(const ImageF& estimate, const ImageF& truth, bool align_median);

// Every stride-th pixel of an image (the grid of level_intrinsics(k, w', h', stride, stride)).
ImageF subsample(const ImageF& image, int stride);
// The camera of that grid (image size ceil(n / stride)).
CameraFile subsampled_camera(const CameraFile& camera, int stride);

// A grey float image from a file (8-bit or colour; colour converted with ITU-R 601 luma).
ImageF read_grey_float(const std::filesystem::path& path);
// A 16-bit depth image as metres (value / scale).
ImageF read_depth_metres(const std::filesystem::path& path, double scale);

}  // namespace mrnav::ego
