#pragma once
// The motion between two camera frames A and B, in the convention of every ego interface:
//   x_A = R_AB x_B + t_AB   (the pose of B seen from A; camera axes x right, y down, z forward)
// with R_AB as an axis-angle vector `rotation` (radians) and t_AB as `translation`. Small motions give
// the motion field u = W(x) (t, omega) of camera_model.hpp with omega = rotation.
#include <array>

#include <Eigen/Geometry>

namespace mrnav::ego {

struct Motion {
  Eigen::Vector3d rotation = Eigen::Vector3d::Zero();     // axis-angle of R_AB, radians
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();  // t_AB (units of the translational bases)

  Eigen::Matrix3d rotation_matrix() const;
  Eigen::Isometry3d pose() const;  // T_AB
  static Motion from_pose(const Eigen::Isometry3d& t_ab);
  // Relative motion from two world-from-camera poses: T_AB = T_WA^-1 T_WB.
  static Motion between(const Eigen::Isometry3d& t_wa, const Eigen::Isometry3d& t_wb);
};

Eigen::Vector3d rotation_vector(const Eigen::Matrix3d& r);
Eigen::Matrix3d rotation_from_vector(const Eigen::Vector3d& w);

// Angle in degrees between two rotations (of R_est^T R_true).
double rotation_error_deg(const Eigen::Vector3d& estimated, const Eigen::Vector3d& truth);
// Angle in degrees between two directions; 0 when either is zero.
double direction_error_deg(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

// What the kernels receive (shaders/common/ego.glsl): M = R^T and s = R^T t, so that pixel n of A with
// inverse depth rho lands in B at proj(M (n, 1) - rho s). `translation_only` is [I | t] (the linear model
// after the linear rotational subtraction).
struct Transfer {
  Eigen::Matrix3d m = Eigen::Matrix3d::Identity();
  Eigen::Vector3d s = Eigen::Vector3d::Zero();
  static Transfer of(const Motion& motion);
  static Transfer translation_only(const Eigen::Vector3d& t);
  // Rows (m_i0, m_i1, m_i2, s_i) as floats for the push constants.
  std::array<std::array<float, 4>, 3> rows() const;
};

}  // namespace mrnav::ego
