#pragma once
// The camera model shared by every egomotion and depth kernel (shaders/common/ego.glsl is its float twin):
// pinhole intrinsics with Brown-Conrady distortion on normalised coordinates, as OpenCV defines it:
//   n = (x, y) undistorted normalised, r2 = x^2 + y^2, radial = 1 + k1 r2 + k2 r2^2 + k3 r2^3,
//   xd = x radial + 2 p1 x y + p2 (r2 + 2 x^2),  yd = y radial + p1 (r2 + 2 y^2) + 2 p2 x y,
//   pixel = (fx xd + cx, fy yd + cy).
// Camera axes: x right, y down, z forward (geometry.hpp). Motion between frames A and B: x_A = R_AB x_B + t_AB.
//
// The motion field (Longuet-Higgins & Prazdny; docs/algorithms.md A 2.3) in normalised coordinates, for a small
// motion m = (t, omega) of B relative to A (R_AB = exp([omega]x), t_AB = t) and a point of inverse depth rho:
//   flow_n = rho * A_n(n) t + B_n(n) omega,
//   A_n = [[-1, 0, x], [0, -1, y]],   B_n = [[x y, -(1 + x^2), y], [1 + y^2, -x y, -x]],
// and in pixels W = J(n) [rho A_n | B_n] with J the Jacobian of the pixel with respect to n.
#include <optional>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "mrnav/core/geometry.hpp"

namespace mrnav::ego {

using Matrix23 = Eigen::Matrix<double, 2, 3>;
using Matrix26 = Eigen::Matrix<double, 2, 6>;
using Vector6 = Eigen::Matrix<double, 6, 1>;
using Matrix6 = Eigen::Matrix<double, 6, 6>;

class CameraModel {
 public:
  CameraModel() = default;
  explicit CameraModel(const Intrinsics& k) : k_(k) {}
  const Intrinsics& intrinsics() const { return k_; }
  bool distorted() const { return k_.distorted(); }

  // Undistorted normalised -> distorted normalised.
  Eigen::Vector2d distort(const Eigen::Vector2d& n) const;
  // d(distorted normalised) / d(normalised).
  Eigen::Matrix2d distort_jacobian(const Eigen::Vector2d& n) const;
  // Undistorted normalised -> pixel, and its Jacobian (pixels per normalised unit).
  Eigen::Vector2d pixel(const Eigen::Vector2d& n) const;
  Eigen::Matrix2d pixel_jacobian(const Eigen::Vector2d& n) const;
  // Pixel -> undistorted normalised (Newton on the distortion, from the distorted point). Empty when the
  // iteration does not converge to 1e-10 (outside the model's invertible region).
  std::optional<Eigen::Vector2d> normalized(double u, double v) const;

 private:
  Intrinsics k_;
};

// The motion-field matrices at undistorted normalised coordinates n.
Matrix23 translation_basis_n(const Eigen::Vector2d& n);  // A_n
Matrix23 rotation_basis_n(const Eigen::Vector2d& n);     // B_n

// The undistortion map of an image: interleaved (x, y) normalised coordinates of every pixel centre,
// row-major (2 * width * height floats). Pixels where undistortion fails get the distorted coordinates.
std::vector<float> normalized_map(const Intrinsics& k);

// Parses "fx,fy,cx,cy[,k1,k2,p1,p2,k3]" (the --intrinsics option) for an image of width x height.
// Throws InputError naming `what` on a malformed list.
Intrinsics parse_intrinsics(std::string_view text, int width, int height, std::string_view what = "--intrinsics");

// Intrinsics of a pyramid level whose pixel x maps to level-0 pixel x * scale (the IPOL zoom convention
// used by vision::ImageOps::resample): f / scale, c / scale, same distortion.
Intrinsics level_intrinsics(const Intrinsics& k0, int width, int height, double scale_x, double scale_y);

}  // namespace mrnav::ego
