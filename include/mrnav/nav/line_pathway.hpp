#pragma once
// The line pathway's matcher: Fast Line Finder lines of the current frame (grouped on the CPU from the
// GPU's per-pixel stage, GpuOutput::line_pixels) against the goal's lines, then from the image
// similarity to the goal's pose in the robot frame.
//
//  1. Correspondence and similarity: structure mapping then PMHT (match::match_lines) when there is no
//     tracked goal; with one, PMHT started from the similarity the prediction implies
//     (match::image_similarity_from_pose at matcher.line_scene_depth_m). A ground robot's camera does
//     not roll: a similarity turned by more than matcher.line_max_rotation_deg is no match.
//  2. Ground plane where the lines allow: corresponding lines that lie below the horizon in both views
//     are put on the floor through the camera mount (a level camera at a known height sees the floor
//     point at distance h fy / (v - cy)) and a rigid motion of the floor plane is fitted to them
//     (point-to-line least squares on the segments' ends, reweighted), which gives the full metric
//     pose when at least three such lines with two directions agree.
//  3. Otherwise the similarity alone: the goal camera's principal ray meets the scene at the scene depth
//     D; the current image shows that point P at bearing atan((u_p - cx) / fx) and depth D / s (s the
//     similarity's scale), and the goal is D behind P along the goal heading, taken from the tracked
//     estimate (or, before there is one, along the line of sight to P).
// Confidence: the matcher's (SME/PMHT) confidence; the floor fit's inlier share when it is used.
// Residual: the similarity's RMS line residual in pixels.
//
// Contract: built at setup (make_line_matcher may throw InputError); match() is called from one thread
// per frame and never throws.
#include <memory>
#include <optional>
#include <span>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "mrnav/daemon/config.hpp"
#include "mrnav/daemon/stages.hpp"
#include "mrnav/match/lines.hpp"
#include "mrnav/nav/controller.hpp"
#include "mrnav/nav/goal.hpp"

namespace mrnav::nav {

// The floor point a pixel sees (robot frame, metres): the ray through (u, v) meets z = 0. nullopt at or
// above the horizon and beyond max_range_m.
std::optional<Eigen::Vector2d> floor_point(double u, double v, const Intrinsics& k, const CameraMount& mount,
                                           double max_range_m);

// A line put on the floor: both ends below the horizon and within range. `line` indexes the line set.
struct FloorSegment {
  Eigen::Vector2d a, b;
  int line = -1;
};
std::vector<FloorSegment> floor_segments(std::span<const match::Line> lines, const Intrinsics& k,
                                         const CameraMount& mount, double max_range_m);

// Rigid motion of the floor plane T_GC (current robot frame -> goal robot frame) from corresponding floor
// segments (pairs of indices into `goal` and `current`): Gauss-Newton on the distances of the current
// segments' ends to the goal segments' lines, Huber weights (5 cm), three rounds dropping pairs beyond
// max(5 cm, 3 x the median). nullopt with fewer than three pairs left or a singular system.
struct FloorFit {
  Pose2 current_in_goal;
  int pairs = 0, inliers = 0;
  double rms_m = 0.0;             // RMS end-to-line distance of the inliers
  double direction_spread = 0.0;  // largest angle between inlier directions (mod pi), radians
};
std::optional<FloorFit> fit_floor(std::span<const FloorSegment> goal, std::span<const FloorSegment> current,
                                  std::span<const std::pair<int, int>> pairs, const Pose2& start = {});

std::unique_ptr<daemon::Matcher> make_line_matcher(const daemon::DaemonConfig& config, const GoalLines& goal,
                                                   const std::optional<Intrinsics>& goal_camera,
                                                   std::shared_ptr<GoalTracker> tracker);

// The lines the pathway keeps from a processed frame: FLF grouping of its line pixels, the longest
// matcher.line_max_lines.
match::LineSet detect_goal_lines(const daemon::DaemonConfig& config, const daemon::GpuOutput& frame);

}  // namespace mrnav::nav
