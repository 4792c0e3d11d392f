#pragma once
// CPU references of the egomotion and inverse-depth kernels (shaders/ego_*.comp), in double precision.
// Shipped code: the oracle of tests/ego/test_ego_kernels.cpp and the plain CPU path of `mrnav bases learn`.
// Each function names its shader; the shader's header comment gives the equations.
#include <array>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "mrnav/core/image.hpp"
#include "mrnav/ego/camera_model.hpp"
#include "mrnav/ego/motion.hpp"

namespace mrnav::ego {

enum class Robust : int { LeastSquares = 0, Huber = 1, Tukey = 2 };

// The 48 reduction slots (shaders/common/ego.glsl): H upper triangle (21, row-major), b = sum w J r (6),
// then these, then a 16-bin histogram of |r| in half-octaves around the pass's scale s0.
enum Slot : int {
  kSlotB = 21, kSlotWr2 = 27, kSlotW = 28, kSlotCount = 29, kSlotR2 = 30, kSlotTexture = 31, kSlotHistogram = 32
};
inline constexpr int kSlots = 48;
inline constexpr int kHistogramBins = 16;
using Sums = std::array<double, kSlots>;

// How one reduction pass weighs its pixels: robust kind and threshold, and the histogram's scale s0.
struct PassSpec {
  Robust robust = Robust::LeastSquares;
  double threshold = 0;
  double scale = 1;
  int stride = 1;     // every stride-th pixel in x and y
  bool esm = true;    // photometric: the average gradient of A and warped B (else A's alone)
};

// Per-pixel fused inverse-depth state, as the GPU stores it (vec4): rho (1/m when the translation is
// metric), variance of rho, number of fused measurements (0: no estimate), consecutive rejections.
using DepthState = std::vector<Eigen::Vector4f>;

// Which pixels of a depth state count as confident (the compact outputs, the basis feedback).
struct Confident {
  float min_count = 2.0f;
  float rel_sigma = 0.25f;  // sqrt(var) <= rel_sigma * rho
  float rho_min = 1e-3f;    // nearer than 1 km
  bool operator()(const Eigen::Vector4f& s) const {
    return s[2] >= min_count && s[0] > rho_min && s[1] <= rel_sigma * rel_sigma * s[0] * s[0];
  }
};

namespace ref {

// The camera as a kernel sees it: normalised coordinates from the undistortion map (float, as uploaded)
// when distorted, analytic otherwise.
struct Camera {
  CameraModel model;
  const std::vector<float>* nmap = nullptr;  // normalized_map(), required when the model is distorted
  Eigen::Vector2d normalized(int x, int y) const;
};

// ego_photometric.comp: sums of one IRLS pass of the gradient-based estimate.
Sums photometric_sums(const ImageF& a, const ImageF& b, const ImageF& rho, const Camera& cam, const Transfer& xf,
                      const PassSpec& pass);
// ego_flow_fit.comp: sums of one IRLS pass of the fit to a flow field.
Sums flow_fit_sums(const FlowField& flow, const ImageF& rho, const Camera& cam, const Transfer& xf,
                   const PassSpec& pass);

// ego_epipolar.comp: sums of one pass of the depth-free (epipolar) refinement; f: pixels per normalised
// unit for the residual (the mean focal length).
Sums epipolar_sums(const FlowField& flow, const Camera& cam, const Transfer& xf, const PassSpec& pass, double f);

// ego_rotational.comp: translational flow u - u_rot (exact rotation of xf.m, or linear sum omega_k B_k).
FlowField rotational_subtraction(const FlowField& flow, const Camera& cam, const Transfer& xf, bool exact,
                                 const Eigen::Vector3d& omega);

struct DepthUpdateParams {
  double sigma_flow2 = 0.25;  // flow variance, px^2 (<= 0: no measurement, prior kept)
  double a_min2 = 1.0;        // gate on |a|^2 (px per unit inverse depth, squared)
  double chi2_gate = 9.0;     // reject a measurement beyond 3 combined sigmas
  int reset_count = 3;        // restart a pixel after this many rejections in a row
};
// ego_inverse_depth.comp: per-pixel measurement (rho, var; var < 0 = none) and Kalman update.
void inverse_depth_update(const FlowField& trans, const Camera& cam, const Transfer& xf, const DepthState& prior,
                          const DepthUpdateParams& p, DepthState& fused, std::vector<Eigen::Vector2f>& measured);

struct PropagateParams {
  double q_rel = 0.01;            // relative variance inflation per frame
  double q_abs = 1e-6;            // absolute variance added per frame, (1/m)^2
  double basis_rel_sigma = 0.1;   // confident enough to serve as translational basis
  double basis_min_count = 3.0;
  int rounds = 1;                 // fixed-point rounds of the source search (2 measured no better)
};
// ego_propagate.comp: the fused state of A carried into B (gathered), and the next basis.
void propagate(const DepthState& fused_a, const Camera& cam, const Transfer& xf, const ImageF& static_basis,
               const PropagateParams& p, DepthState& prior_b, ImageF& basis_b);

// ego_lowres_depth.comp: depth (metres) per factor x factor cell, 0 where fewer than min_valid confident.
ImageF lowres_depth(const DepthState& state, int width, int height, int factor, int min_valid, const Confident& c);

struct ColumnParams {
  Confident confident;
  double band_lo = 0.05;  // metres above the floor (robot frame z)
  double band_hi = 1.5;
  int support = 3;        // the support-th nearest point picks the column's nearest surface (1..8)
};
// ego_column_depth.comp: per column, (Z, robot x, y, z) of the nearest surface in the band (weighted mean
// of the points within 1.25 of the support-th nearest depth), or zeros.
std::vector<Eigen::Vector4f> column_depth(const DepthState& state, const Camera& cam,
                                          const Eigen::Isometry3d& robot_from_camera, const ColumnParams& p);

}  // namespace ref
}  // namespace mrnav::ego
