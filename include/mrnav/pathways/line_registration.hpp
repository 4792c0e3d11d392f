#pragma once
// The line pathway's registration in pose space (pathways/line_pathway.hpp).
//
// Why not the image similarity: between the goal view and a view from metres behind it there is no
// similarity for a scene with depth (objects at different distances shift by different amounts), so
// structure mapping and PMHT (match::match_lines) recover it only near the goal
// (ClosedLoop.LinesReachTheGoalFromAnOffsetStart needs the pose-space registration). What a ground robot needs is its pose, three numbers, and the goal's lines fix it once
// they are in 3D: each goal line's ends at the depth the goal recording saw there (the sensor depth on
// the nearer side of the line: an edge belongs to the occluding surface), or, without depth, on the
// floor through the camera mount when both ends lie below the horizon (the ground plane "where the
// lines allow"). Lines with neither are left out. At the goal itself every lifted line projects back
// onto its goal-image line whatever the error of its depth, so depth errors shrink to nothing as the
// robot closes in.
//
// Registration is EM in the spirit of PMHT (Streit & Luginbuhl; match/pmht.hpp) with the pose as the
// unknown instead of a similarity: goal lines are targets, projected into the current image at the
// candidate pose g = T_robot_goal (near-clipped, then clipped to the image); current lines are
// measurements, each of one target (several may share one: broken edges) or of clutter (uniform over
// the image and direction).
//  E-step: w_mr = pi_m p_m(z_r) / (pi_0 p_0 + sum_k pi_k p_k(z_r)) with
//    p_m = N(D; sigma) / (L_m + 2 sigma_e)          D^2 = mean squared distance of z_r to the target's
//                                                    line along z_r, (d1^2 + d1 d2 + d2^2) / 3
//        * von Mises(directed angle; kappa)          directed: a flipped polarity is another edge;
//                                                    kappa from angle_sigma and the measurement's length
//        * N(e; sigma_e)                             e: the part of z_r beyond the projected segment
//  M-step: one damped Gauss-Newton step on sum w_mr n_r D_mr^2 / (2 sigma^2) (n_r = L_r / 10 clamped to
//    [1, 10]: a long measurement weighs more) plus a Gaussian prior around the start (prior_m,
//    prior_deg) that keeps the direction along the line of sight, which far bearings say little
//    about, from wandering when the lines do not fix it; numerical Jacobian of the projection.
//  Annealing: sigma from sigma0 to sigma_min over the first two thirds of the iterations.
// Score: sum over measurements of log(1 + sum_m pi_m p_m / (pi_0 p_0)), the log-likelihood ratio of
// the fit against "all clutter". Coverage: the share of the visible targets' projected length that
// matched measurements (w >= 0.5) cover.
//
// Search without a prediction (acquisition): goal poses on a grid (search_x, search_y, search_theta)
// are scored by an oriented chamfer match: the projected targets (the longest search_targets) are
// sampled every few pixels, each sample scores max(0, 1 - d / chamfer_px) - chamfer_miss, with d its
// distance to the nearest current line pixel of a similar direction (one distance transform per 30
// degree direction bin, at half resolution), so that goal lines the image does not show count against
// a pose. Coarse to fine: the grid at twice the steps with twice chamfer_px first, then the fine grid's
// 27 cells around each of its best 2 x seeds distinct maxima; EM runs from the best `seeds` distinct
// fine maxima. The result is the EM fit of the best score; its confidence 1 - (best rival's score /
// its score), the rival being the best fit farther than rival_m / rival_deg from it.
//
// Contract: LineRegistrar is built at setup (it owns its goal lines and every work buffer: nothing is
// allocated per frame once warmed up at a size); register_from() and search() are called from one
// thread and never throw. The free functions are thread-compatible and never throw.
#include <array>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "mrnav/core/geometry.hpp"
#include "mrnav/core/image.hpp"
#include "mrnav/match/lines.hpp"
#include "mrnav/nav/goal.hpp"

namespace mrnav::pathways {

struct Line3 {
  Eigen::Vector3d a, b;  // ends in the goal robot frame (x forward, y left, z up), a -> b as the 2D line
  int line = -1;         // the goal line it was lifted from
};

struct LineRegParams {
  double floor_range_m = 4.0;  // lifting to the floor: ends farther than this are not trusted
  double sigma0_px = 6.0;      // EM: initial perpendicular noise
  double sigma_min_px = 1.0;
  double angle_sigma_deg = 4.0;
  double clutter = 0.3;        // EM: prior of a measurement being clutter
  int iterations = 15;
  double prior_m = 0.5, prior_deg = 10.0;  // EM: Gaussian prior around the start
  double min_length_px = 8.0;  // projected goal lines shorter than this are not targets
  // Search over the goal's pose in the robot frame without a prediction.
  double search_x_min = -0.5, search_x_max = 9.5, search_x_step = 0.5;
  double search_y = 3.5, search_y_step = 0.25;
  double search_theta_deg = 44.0, search_theta_step_deg = 2.0;
  int search_targets = 40;     // the longest lifted goal lines take part in the grid search
  double chamfer_px = 6.0, chamfer_miss = 0.25;
  int seeds = 12;
  double rival_m = 0.5, rival_deg = 10.0;
};

// Camera z at the two ends of each line from a metric depth image (camera z; NaN or <= 0 = none) of the
// lines' view, registered to it (lines in a width x height image; the depth image may be of another
// size: pixel centres are scaled; 0 = the depth's size): at five points along the line the depth a few pixels to either side is read and the
// nearer side's kept; 1/z (affine along the image of any 3D line) is fitted to them by least squares
// and evaluated at the ends. NaN where fewer than three points have depth, where the fit is off by
// more than 10% at a point (the line crosses a depth edge) or where it gives no positive depth.
std::vector<nav::EndDepths> line_end_depths(std::span<const match::Line> lines, const ImageF& depth, int width = 0,
                                       int height = 0);

// Goal lines in 3D: from the ends' depths where known (`depths` empty or one per line), else on the
// floor when both ends lie below the horizon within floor_range_m.
std::vector<Line3> lift_goal_lines(std::span<const match::Line> lines, std::span<const nav::EndDepths> depths,
                                   const Intrinsics& k, const CameraMount& mount, const LineRegParams& p);

struct LineRegFit {
  Pose2 goal_in_robot;
  int visible = 0;          // targets projecting into the image at the fit
  int matched = 0;          // of those, with a measurement of posterior weight >= 0.5
  double coverage = 0.0;    // share of the visible targets' length the matched measurements cover
  double rms_px = 0.0;      // RMS distance of the matched measurements to their targets' lines
  double score = 0.0;       // log-likelihood ratio against clutter
  double confidence = 0.0;  // search: 1 - rival / score; register_from: coverage
  int iterations = 0;
};

class LineRegistrar {
 public:
  LineRegistrar(std::vector<Line3> goal, const Intrinsics& k, const CameraMount& mount, const LineRegParams& p);
  ~LineRegistrar();
  LineRegistrar(LineRegistrar&&) noexcept;
  LineRegistrar& operator=(LineRegistrar&&) noexcept;

  const std::vector<Line3>& goal() const { return goal_; }
  const Intrinsics& intrinsics() const { return k_; }
  const LineRegParams& params() const { return p_; }

  // EM from a predicted goal pose. nullopt when fewer than three targets are matched.
  std::optional<LineRegFit> register_from(std::span<const match::Line> current, const Pose2& start);
  // Grid search, then EM from its best distinct maxima. nullopt when no seed gives a fit.
  std::optional<LineRegFit> search(std::span<const match::Line> current);
  // The chamfer score of one pose (the search's measure), for tests and probes; call after search()
  // or prepare_chamfer() on the same lines.
  void prepare_chamfer(std::span<const match::Line> current);
  double chamfer_score(const Pose2& goal_in_robot, double chamfer_px = 0.0) const;  // 0: params' chamfer_px

 private:
  struct Work;
  std::vector<Line3> goal_;
  Intrinsics k_;
  CameraMount mount_;
  LineRegParams p_;
  std::unique_ptr<Work> impl_;
};

}  // namespace mrnav::pathways
