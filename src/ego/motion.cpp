#include "mrnav/ego/motion.hpp"

#include <cmath>

#include "mrnav/core/geometry.hpp"

namespace mrnav::ego {

Eigen::Vector3d rotation_vector(const Eigen::Matrix3d& r) {
  const Eigen::AngleAxisd aa(r);
  return aa.angle() * aa.axis();
}

Eigen::Matrix3d rotation_from_vector(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle < 1e-300) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

Eigen::Matrix3d Motion::rotation_matrix() const { return rotation_from_vector(rotation); }

Eigen::Isometry3d Motion::pose() const {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = rotation_matrix();
  t.translation() = translation;
  return t;
}

Motion Motion::from_pose(const Eigen::Isometry3d& t_ab) {
  return {rotation_vector(t_ab.linear()), t_ab.translation()};
}

Motion Motion::between(const Eigen::Isometry3d& t_wa, const Eigen::Isometry3d& t_wb) {
  return from_pose(t_wa.inverse() * t_wb);
}

double rotation_error_deg(const Eigen::Vector3d& estimated, const Eigen::Vector3d& truth) {
  const Eigen::Matrix3d d = rotation_from_vector(estimated).transpose() * rotation_from_vector(truth);
  return rad2deg(Eigen::AngleAxisd(d).angle());
}

double direction_error_deg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double na = a.norm(), nb = b.norm();
  if (na == 0.0 || nb == 0.0) return 0.0;
  return rad2deg(std::atan2(a.cross(b).norm(), a.dot(b)));
}

Transfer Transfer::of(const Motion& motion) {
  Transfer t;
  t.m = motion.rotation_matrix().transpose();
  t.s = t.m * motion.translation;
  return t;
}

Transfer Transfer::translation_only(const Eigen::Vector3d& t) {
  Transfer x;
  x.s = t;
  return x;
}

std::array<std::array<float, 4>, 3> Transfer::rows() const {
  std::array<std::array<float, 4>, 3> r{};
  for (int i = 0; i < 3; ++i)
    r[i] = {float(m(i, 0)), float(m(i, 1)), float(m(i, 2)), float(s(i))};
  return r;
}

}  // namespace mrnav::ego
