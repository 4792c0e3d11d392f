#pragma once
// An exactly known scene for the egomotion and depth tests: a textured box room (floor, ceiling, four
// walls) with optional textured boxes inside, seen by a pinhole camera, rendered analytically (ray cast,
// 3x3 supersampling of a smooth multi-octave value-noise texture fixed to each surface), with exact
// depth and exact flow between two camera poses. World frame: x forward, y left, z up (geometry.hpp);
// camera poses T_wc map camera points (x right, y down, z forward) into the world.
#include <optional>
#include <vector>

#include <Eigen/Geometry>

#include "mrnav/core/geometry.hpp"
#include "mrnav/core/image.hpp"

namespace mrnav::test {

struct SceneBox {
  Eigen::Vector3d lo, hi;
  uint32_t seed = 7;
  Eigen::Vector3d offset_b = Eigen::Vector3d::Zero();  // where it has moved to in frame B (a moving object)
};

struct SyntheticScene {
  Eigen::Vector3d room_lo{-1.0, -2.0, 0.0};
  Eigen::Vector3d room_hi{6.0, 2.0, 2.5};
  std::vector<SceneBox> boxes;
  uint32_t seed = 1;
  double texture_scale = 1.0;  // multiplies every texture wavelength

  // Grey value in [20, 235] of the surface point p (world) on surface `id`.
  double texture(int id, const Eigen::Vector3d& p) const;
  // Nearest hit along a world ray: distance along dir (unit not required) and surface id; `moved`
  // renders the boxes at their frame-B positions.
  std::optional<std::pair<double, int>> cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                             bool moved) const;

  // Grey image (float) and z-depth (metres) at pose t_wc.
  ImageF render(const Intrinsics& k, const Eigen::Isometry3d& t_wc, bool moved = false, int supersample = 3) const;
  ImageF depth(const Intrinsics& k, const Eigen::Isometry3d& t_wc, bool moved = false) const;
  // Exact flow of A's pixels into B (static surfaces, boxes moved for B); NaN where occluded in B or
  // out of B's view when mark_unknown.
  FlowField flow(const Intrinsics& k, const Eigen::Isometry3d& t_wa, const Eigen::Isometry3d& t_wb,
                 bool mark_unknown = true) const;
};

// The camera pose of a robot at (x, y, heading) with the camera `height` up and pitched down by `tilt`.
Eigen::Isometry3d camera_pose(double x, double y, double heading, double height, double tilt, double forward = 0.0);

// A small pinhole camera with a 60 degree horizontal field of view.
Intrinsics test_camera(int width, int height);

}  // namespace mrnav::test
