#pragma once
// The line pathway's registration in pose space (nav/line_pathway.hpp).
//
// Why not the image similarity: between the goal view and a view from metres behind it there is no
// similarity for a scene with depth (in lab-6m the crates stand 1.6 m beyond the goal, the far wall
// 4.5 m): structure mapping and PMHT (match::match_lines) recover it only within about 1 m of the goal
// at 320x240 (README, "Closed-loop navigation"). What a ground robot needs is its pose, three numbers,
// and the goal's lines fix it once they are in 3D: each goal line's ends at the depth the goal
// recording saw there (the sensor depth on the nearer side of the line: an edge belongs to the
// occluding surface), or, without depth, on the floor through the camera mount when both ends lie
// below the horizon (the ground plane "where the lines allow"). Lines with neither are left out.
//
// Registration is EM in the spirit of PMHT (Streit & Luginbuhl; match/pmht.hpp) with the pose as the
// unknown instead of a similarity: goal lines are targets, projected into the current image at the
// pose g = T_robot_goal; current lines are measurements of a target or clutter (uniform over the image
// and direction). E-step: posterior association weights from the perpendicular distances of a
// measurement's ends to the projected target (Gaussian, sigma annealed from sigma0 to sigma_min), the
// directed angle (von Mises; a flipped polarity is another edge), and the part of the measurement
// outside the projected segment. M-step: Gauss-Newton on the weighted squared end-to-line distances
// (numerical Jacobian of the projection), with a Gaussian prior around the start that keeps the
// direction along the line of sight, which bearings far away say little about, from wandering.
// Without a prediction, a grid search over goal poses scores every candidate by the chamfer distance
// of the projected goal lines to the current line pixels, and EM runs from its best distinct maxima;
// the best fit's confidence is how much it beats the best rival farther than rival_m / rival_deg.
//
// Contract: plain functions and value types, thread-compatible; they never throw.
#include <array>
#include <optional>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "mrnav/core/geometry.hpp"
#include "mrnav/core/image.hpp"
#include "mrnav/match/lines.hpp"

namespace mrnav::nav {

struct Line3 {
  Eigen::Vector3d a, b;  // ends in the goal robot frame (x forward, y left, z up), a -> b as the 2D line
};

struct LineRegParams {
  double floor_range_m = 4.0;   // lifting to the floor: ends farther than this are not trusted
  double sigma0_px = 6.0;       // EM: initial perpendicular noise
  double sigma_min_px = 1.0;
  double angle_sigma_deg = 6.0;
  double clutter = 0.3;         // EM: prior of a measurement being clutter
  int iterations = 20;
  double prior_m = 0.5, prior_deg = 10.0;  // EM: Gaussian prior around the start
  double min_length_px = 6.0;   // projected goal lines shorter than this are not targets
  // Grid search without a prediction, over the goal's pose in the robot frame.
  double search_x_min = -0.5, search_x_max = 9.5, search_y = 3.5, search_step_m = 0.25;
  double search_theta_deg = 44.0, search_step_deg = 2.0;
  int seeds = 8;
  double rival_m = 0.5, rival_deg = 10.0;
};

// Camera z at the two ends of each line from a metric depth image (camera z, NaN or 0 = none) of the
// lines' view: on the nearer side of the line, sampled 15% in from each end and extrapolated linearly
// in inverse depth; NaN where the depth has nothing.
using EndDepths = std::array<float, 2>;
std::vector<EndDepths> line_end_depths(std::span<const match::Line> lines, const ImageF& depth);

// Goal lines in 3D: from the ends' depths where known (`depths` may be empty), else on the floor when
// both ends lie below the horizon within floor_range_m. `index` receives the line each came from.
std::vector<Line3> lift_goal_lines(std::span<const match::Line> lines, std::span<const EndDepths> depths,
                                   const Intrinsics& k, const CameraMount& mount, const LineRegParams& p,
                                   std::vector<int>* index = nullptr);

struct LineRegFit {
  Pose2 goal_in_robot;
  int visible = 0;          // goal lines projecting into the image at the fit
  int matched = 0;          // of those, with a measurement of posterior weight >= 0.5
  double rms_px = 0.0;      // end-to-line residual of the matched pairs
  double score = 0.0;       // sum over visible targets of the best association's likelihood ratio
  double confidence = 0.0;  // in [0, 1]
};

// EM from a predicted goal pose. nullopt when fewer than three targets are matched.
std::optional<LineRegFit> register_lines(std::span<const Line3> goal, std::span<const match::Line> current,
                                         const Intrinsics& k, const CameraMount& mount, const Pose2& start,
                                         const LineRegParams& p);
// Grid search, then EM from its best distinct maxima.
std::optional<LineRegFit> search_lines(std::span<const Line3> goal, std::span<const match::Line> current,
                                       const Intrinsics& k, const CameraMount& mount, const LineRegParams& p);

}  // namespace mrnav::nav
