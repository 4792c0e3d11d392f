#pragma once
// Robust two-view motion from a dense flow field, with no depth (docs/egomotion.md):
//   1. a grid of correspondences x_A -> x_A + flow (every grid_step pixels; unknown flow and points that
//      leave the image dropped), both undistorted to normalised coordinates (CameraModel::normalized: Newton on OpenCV's model);
//   2. the five-point essential matrix in RANSAC or LMedS (cv::findEssentialMat) and its cheirality
//      (cv::recoverPose) on a random subset, as the initial motion;
//   3. iteratively reweighted Levenberg-Marquardt over every correspondence on the Sampson error,
//      rotation on SO(3) (R <- exp([dw]x) R) and translation on the unit sphere (two tangent steps),
//      Cauchy weights at a scale from the median absolute residual, floored at the flow's precision;
//   4. the sandwich covariance H^-1 (sum (w r)^2 J^T J) H^-1, H = J^T W J, of the last pass
//      (correspondences taken as independent: dense flow is correlated over a few pixels);
//   5. degeneracies: a rotation-only fit (the infinite homography K R K^-1) and a general homography,
//      each robust, against the noise of the essential fit: pure rotation / standing still (translational
//      parallax within the noise: the direction is unknown, the rotation is the rotation-only fit's) and
//      a planar scene (a homography explains the flow as well as the essential matrix).
// CPU work (Eigen and OpenCV): a few ten thousand correspondences a pair. The per-correspondence sums of
// the refinement are the kind of reduction ego_epipolar.comp does on the GPU, where they could move.
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "mrnav/core/geometry.hpp"
#include "mrnav/core/image.hpp"
#include "mrnav/ego/motion.hpp"

namespace mrnav::ego {

// Global pre-warp of B before the flow is computed again (docs/egomotion.md, "Pre-warp for large
// motion"): none; the infinite homography of a first estimate's rotation; or a robust homography fitted
// to the first estimate's correspondences.
enum class Prewarp { None, Rotation, Homography };
Prewarp parse_prewarp(const std::string& name);  // "none", "rotation", "homography" (InputError otherwise)

struct TwoViewParams {
  int grid_step = 4;               // pixels between grid correspondences (both axes)
  int border = 4;                  // grid points this close to the image edge are left out
  // With a backward flow (B -> A): correspondences whose round trip x -> x + u_AB -> back misses x by
  // more than this (pixels) are left out (occlusions, independent motion, flow that failed).
  double fb_threshold_px = 0.5;
  bool lmeds = false;              // initialiser: LMedS instead of RANSAC
  double ransac_threshold_px = 1.0;  // RANSAC inlier distance (pixels)
  double ransac_confidence = 0.999;
  int init_points = 3000;          // correspondences the initialiser sees (a random subset; all when fewer)
  bool multi_start = true;         // also refine from the axis-aligned starts (two_view.cpp)
  int iterations = 100;            // refinement passes, at most (IRLS converges linearly)
  double cauchy_c = 2.3849;        // Cauchy threshold in robust sigmas (95% efficiency at the Gaussian)
  double min_sigma_px = 0.02;      // floor of the robust scale: the flow's precision, pixels
  // A model "explains the flow" when its robust residual is within this many noise sigmas of the
  // essential fit's (both as 1D errors: see two_view.cpp).
  double degenerate_ratio = 2.0;
  int min_points = 30;
  uint64_t seed = 1;               // of the initialiser's subset and of RANSAC
  Prewarp prewarp = Prewarp::None;  // two_view_flows: the pre-warp for large motion
  int prewarp_passes = 1;           // two_view_flows: pre-warps, each from the previous pass's estimate
};

enum TwoViewFlag : uint32_t {
  kTwoViewFewPoints = 1u << 0,     // too few correspondences: no estimate
  kTwoViewNoInit = 1u << 1,        // the five-point initialiser found no essential matrix
  kTwoViewPureRotation = 1u << 2,  // no translational parallax above the noise: direction unknown
  kTwoViewStill = 1u << 3,         // no motion above the noise at all (standing still)
  kTwoViewPlanar = 1u << 4,        // a homography explains the flow: the scene is (nearly) one plane
  kTwoViewNotConverged = 1u << 5,  // the refinement still moved at its last pass
};

struct TwoViewEstimate {
  Motion motion;                    // R_AB and the unit direction of t_AB (zero under pure rotation)
  Motion initial;                   // the five-point initialiser's (for comparison)
  // Covariance of (rotation of R_AB in radians, 3; translation direction in radians on its tangent plane,
  // 2), and the one-sigma figures from it, in degrees.
  Eigen::Matrix<double, 5, 5> covariance = Eigen::Matrix<double, 5, 5>::Zero();
  double rotation_sigma_deg = 0, direction_sigma_deg = 0;
  double sigma_px = 0;              // robust scale of the Sampson error at the end
  double rotation_only_px = 0;      // robust 1D residual of the rotation-only fit
  double homography_px = 0;         // robust 1D residual of the homography fit
  double inlier_share = 0;          // sum of Cauchy weights / correspondences
  int points = 0;                   // correspondences used
  int iterations = 0;
  uint32_t flags = 0;

  bool ok() const { return !(flags & (kTwoViewFewPoints | kTwoViewNoInit)); }
  bool has_direction() const { return ok() && !(flags & (kTwoViewPureRotation | kTwoViewStill)); }
  std::vector<std::string> flag_names() const;
};

// Correspondences in undistorted normalised coordinates (z = 1 plane) of A and B.
struct Correspondences {
  std::vector<Eigen::Vector2d> a, b;
  size_t size() const { return a.size(); }
};
// The grid of a flow field of A (unknown flow and points that leave the image dropped), forward-backward
// consistent when `backward` (the flow B -> A) is given.
Correspondences flow_correspondences(const FlowField& flow, const Intrinsics& k, const TwoViewParams& p,
                                     const FlowField* backward = nullptr);
// Pixels to undistorted normalised coordinates (CameraModel::normalized; NaN where it does not converge).
std::vector<Eigen::Vector2d> undistort_points(std::span<const Eigen::Vector2d> pixels, const Intrinsics& k);

// `focal` converts the normalised residuals to pixels (thresholds and the reported scales).
TwoViewEstimate estimate_two_view(const Correspondences& c, double focal, const TwoViewParams& p = {});
TwoViewEstimate estimate_two_view(const FlowField& flow, const Intrinsics& k, const TwoViewParams& p = {},
                                  const FlowField* backward = nullptr);

// Sampson distance (normalised units) of a correspondence under x_A = R_AB x_B + t_AB.
double sampson_error(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Motion& m);
// The refinement's step (dw, d): R <- exp([dw]x) R and the unit t moved by d on its tangent plane, and
// the derivatives of every correspondence's Sampson distance in it (one row each), as the refinement
// uses them (exposed for tests/ego/test_two_view.cpp).
Motion retract_two_view(const Motion& m, const Eigen::Matrix<double, 5, 1>& step);
Eigen::MatrixXd sampson_jacobian(const Correspondences& c, const Motion& m);

// The pre-warp (two_view_flows). `h` maps pixels of A to pixels of B (homogeneous, h x ~ x_B) of the
// pinhole camera K; with a distorted `k` (same K) it maps the undistorted rays, so the pixel map is
// undistort, K^-1 h K, distort (the default `k`: no distortion, h on the pixels themselves).
// warp_homography: B resampled at h x (bilinear); where h x is outside B the pixel of `fill` (A, the same
// size) is taken, so the warped image has no artificial edge for the flow to lock on to.
ImageF warp_homography(const ImageF& b, const Eigen::Matrix3d& h, const ImageF& fill, const Intrinsics& k = {});
// The flow A -> B of a flow A -> B' with B'(x) = B(h x): x -> h (x + f'(x)), unknown where f' is unknown
// or its end lands outside B (so the fill of warp_homography gives no correspondence).
FlowField compose_prewarp(const FlowField& residual, const Eigen::Matrix3d& h, int width_b, int height_b,
                          const Intrinsics& k = {});
// The pre-warp homography of an estimate: rotation, the infinite homography K R_AB^T K^-1; homography,
// the robust fit to `c` (normalised, x_B ~ H x_A) carried to pixels. The identity when there is nothing to fit.
Eigen::Matrix3d prewarp_homography(Prewarp kind, const TwoViewEstimate& e, const Correspondences& c,
                                   const Intrinsics& k);

// Flow A -> B and B -> A for the two-view estimate, from the plain flows `forward` and `backward` (the
// caller's, computed or cached). With p.prewarp: the plain flows give a first estimate,
// its homography h pre-warps B (and h^-1 pre-warps A for the backward flow), the flows of A to the warped B
// (and of B to the warped A) are computed and composed back (compose_prewarp), p.prewarp_passes times.
// Large rotations (1 s gaps of a hand-held camera) leave a residual flow that TV-L1 follows.
struct TwoViewFlows {
  FlowField forward, backward;
  Eigen::Matrix3d homography = Eigen::Matrix3d::Identity();  // the last pre-warp (identity: none)
  int flow_runs = 0;
};
using FlowFunction = std::function<FlowField(const ImageF& from, const ImageF& to)>;
TwoViewFlows two_view_flows(const ImageF& a, const ImageF& b, const Intrinsics& k, const TwoViewParams& p,
                            const FlowFunction& flow, FlowField forward, FlowField backward);

// The feature-based peer: OpenCV ORB (n_features, FAST threshold 20), brute-force Hamming matching with
// cross-check, the same undistortion, cv::findEssentialMat (RANSAC, 0.999, threshold_px) and
// cv::recoverPose. Images 8-bit grey. `matches` gets the number of matches, `inliers` RANSAC's.
struct OrbTwoView {
  Motion motion;  // unit t_AB
  int matches = 0, inliers = 0;
  bool ok = false;
};
OrbTwoView orb_two_view(const ImageU8& a, const ImageU8& b, const Intrinsics& k, int n_features = 2000,
                        double threshold_px = 1.0);

}  // namespace mrnav::ego
