#pragma once
// PMHT line matcher (Streit & Luginbuhl 1995, as EM; docs/algorithms.md B 4): goal lines are targets,
// current lines are measurements, each measurement comes from one target or from clutter, and a target
// may produce several measurements (a broken edge). One unknown similarity T maps the goal into the
// current image.
//
//  E-step: w_mr = pi_m p_m(z_r | T) / (pi_0 p_0 + sum_k pi_k p_k(z_r | T)), with
//    p_m = N(perpendicular distances of z_r to T g_m; sigma) (mean over the segment)
//        * extent term (the part of z_r beyond the ends of T g_m, Gaussian) / |T g_m|
//        * von Mises on the doubled angle difference (undirected), concentration from sigma_angle
//        * polarity agreement (when both are known),
//    p_0 = uniform over the scene's area, angles and polarity;
//  M-step: T <- argmin sum w_mr * integral over z_r of the squared distance to g_m (point-to-line,
//    Simpson's rule over each measurement's ends and midpoint), which in the goal frame is linear in
//    (s cos, s sin, tx, ty) of T^-1: one 4x4 solve per iteration; priors pi from the weights;
//  annealing: sigma from sigma0 down to sigma_min by `anneal` per iteration (and the angle likewise);
//    stop when T changes by less than tol_deg and tol_px once sigma is at its floor, or after
//    max_iterations.
//
// Result (LineMatch): goal_to_current; correspondences: each measurement whose best target has
// w >= 0.5 (weight w); inliers: their number; confidence: the mean over goal lines of the fraction of
// their (mapped) length explained by weighted measurements, capped at 1; log_likelihood; iterations.
#include <span>

#include "mrnav/core/geometry.hpp"
#include "mrnav/match/similarity.hpp"
#include "mrnav/match/sme.hpp"

namespace mrnav::match {

struct PmhtParams {
  double sigma0_px = 20.0;       // initial perpendicular noise (large: EM is local)
  double sigma_min_px = 1.0;     // floor
  double angle_sigma0_deg = 15.0;
  double angle_sigma_min_deg = 2.0;
  double anneal = 0.85;          // per iteration
  double clutter_prior = 0.3;    // initial pi_0
  bool update_priors = true;
  double polarity_agree = 0.95;  // P(same polarity | the measurement is of this target)
  int max_iterations = 50;
  double tol_deg = 0.1;
  double tol_px = 0.5;
  bool with_scale = true;

  void validate() const;
};

// EM from `init` (the SME result, a grid match, or a previous frame's answer). Never throws.
LineMatch match_pmht(std::span<const Line> goal, std::span<const Line> current, const Similarity2& init,
                     const PmhtParams& params = {});

// The usual chain: SME for the correspondence and a first transform, then PMHT from it (from the
// identity when SME finds nothing). structural_score is SME's.
LineMatch match_lines(std::span<const Line> goal, std::span<const Line> current, const SmeParams& sme = {},
                      const PmhtParams& pmht = {});

// A start for PMHT from the grid pathway: the image similarity (goal image -> current image) that a
// ground-plane pose predicts for a scene at depth_m ahead of the goal camera. The goal image's
// principal point (a point at that depth on the optical axis) goes where the current camera sees it,
// and the image scales by the ratio of the two depths; a ground robot does not roll, so theta = 0.
// Exact for that point and a level camera; a first guess elsewhere (parallax), which EM refines.
Similarity2 image_similarity_from_pose(const Pose2& goal_in_current, const Intrinsics& k, const CameraMount& mount,
                                       double depth_m);

}  // namespace mrnav::match
