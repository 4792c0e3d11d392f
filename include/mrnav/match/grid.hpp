#pragma once
// Occupancy grids in the ROBOT frame (x forward, y left, metres) from metric depth: back-project, keep
// the points in a height band above the floor, project onto the floor, count per cell, binarize; plus
// a visibility mask (the camera's field-of-view wedge, up to the first occupied cell or the maximum
// range, and where the camera's vertical field of view covers the band), so that unseen cells are
// unknown, not free.
//
// Cell (ix, iy) covers x in [x0 + ix cell, x0 + (ix + 1) cell) and y in [y0 + iy cell, ...). Images
// hold cells with ix as the column index and iy as the row index: grid(ix, iy).
#include <cmath>
#include <cstdint>
#include <expected>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "mrnav/core/error.hpp"
#include "mrnav/core/geometry.hpp"
#include "mrnav/core/image.hpp"

namespace mrnav::match {

struct GridGeometry {
  double cell = 0.05;  // metres
  int nx = 80;         // cells along x (forward)
  int ny = 160;        // cells along y (left)
  double x0 = 0.0;     // robot-frame x of the lower edge of column ix = 0
  double y0 = -4.0;    // robot-frame y of the lower edge of row iy = 0

  bool contains(int ix, int iy) const { return ix >= 0 && iy >= 0 && ix < nx && iy < ny; }
  int ix_of(double x) const { return int(std::floor((x - x0) / cell)); }
  int iy_of(double y) const { return int(std::floor((y - y0) / cell)); }
  Eigen::Vector2d centre(int ix, int iy) const { return {x0 + (ix + 0.5) * cell, y0 + (iy + 0.5) * cell}; }
};

struct GridParams {
  double cell = 0.05;      // cell size, metres (0.005..1)
  double max_range = 4.0;  // metres from the camera; the grid covers x in [0, max_range]
  double lateral_range = 0.0;  // the grid covers y in [-l, l]; 0: l = max_range
  double z_min = 0.05;     // height band above the floor, metres: points below z_min (floor) and
  double z_max = 1.8;      // above z_max (ceiling) are ignored
  int min_points = 2;      // depth pixels needed to call a cell occupied (depth-image input)
  // Seen free only up to measured depth: a bearing with no occupied cell is unknown, not free up to
  // max_range. For depth that misses much of the view (optic flow measures nothing where the scene has
  // no texture or lies near the focus of expansion), where "no depth" does not mean "nothing there".
  bool free_needs_depth = false;

  // Throws InputError naming the parameter and its range.
  void validate() const;
  GridGeometry geometry() const;
};

struct OccupancyGrid {
  GridGeometry geo;
  ImageU8 occupied;  // 1 occupied, 0 not
  ImageU8 seen;      // 1 inside the visibility mask (occupied or seen free), 0 unknown
  // Per cell, how far its depth may lie along the ray from the camera (one standard deviation of the
  // depth projected onto the floor, metres; 0 where unknown), and the camera's robot-frame position the
  // rays start from. Empty unless built by from_depth_with_spread: a GridMatcher on this grid as its
  // goal then widens each cell's kernel along its ray.
  ImageF spread;
  Eigen::Vector2d spread_origin = Eigen::Vector2d::Zero();

  OccupancyGrid() = default;
  explicit OccupancyGrid(const GridGeometry& g) : geo(g), occupied(g.nx, g.ny, 0), seen(g.nx, g.ny, 0) {}
  // Centres of the occupied cells, robot frame.
  std::vector<Eigen::Vector2d> occupied_points() const;
  int occupied_count() const;
  int seen_count() const;
  // The robot's free path straight ahead: the near edge (robot-frame x, metres) of the min_cells-th
  // nearest occupied cell ahead of the robot (x > 0) whose centre lies within half_width of its axis
  // (|y| <= half_width); +inf when fewer are there. min_cells > 1 ignores a stray cell of noisy depth.
  double clear_ahead(double half_width, int min_cells) const;
  // Which side ahead is freer, for turning away from an obstacle: +1 left, -1 right, 0 neither. Each
  // side's score is its seen-free cells less its occupied cells ahead of the robot (0 < x <= range).
  int freer_side(double range) const;
};

// Builds grids from one camera's depth. Inputs:
//  - a metric depth image: depth(u, v) = z in the camera frame (metres, along the optical axis, as
//    Kinect and the simulator give it); 0 or NaN = no reading; intrinsics without distortion
//    (undistort first). Every valid pixel in the band within max_range counts toward its cell;
//  - or the compact per-column buffer the egomotion stage hands over: for each image column u, the
//    forward distance (metres, along the robot's x axis from the camera) of the nearest point in the
//    band, 0 when the column saw nothing in the band within max_range; column u at distance d is the
//    floor point x = forward + d, y = -(u - cx) d / fx (Arkin's ground-plane projection, level-camera
//    bearing). column_depth() computes that buffer from a depth image, with the same conventions.
//
// Contract: built at setup (it checks the camera and parameters, throwing InputError, and tabulates
// every pixel's ray in the robot frame); the per-frame calls are const, never throw, and may run
// concurrently.
class GridBuilder {
 public:
  GridBuilder(const Intrinsics& k, const CameraMount& mount, const GridParams& params);

  Expected<OccupancyGrid> from_depth(const ImageF& depth) const;
  // The same with each pixel's depth standard deviation (metres, the depth's size; 0 = none): each
  // occupied cell's spread is the mean over its points of that deviation projected onto the floor.
  Expected<OccupancyGrid> from_depth_with_spread(const ImageF& depth, const ImageF& depth_sigma) const;
  Expected<OccupancyGrid> from_columns(std::span<const float> column_depth) const;
  Expected<std::vector<float>> column_depth(const ImageF& depth) const;
  // Recomputes grid.seen from grid.occupied: cells inside the horizontal field of view, within
  // max_range, where the vertical field of view covers the band, and not behind an occupied cell
  // seen from the camera (with free_needs_depth: and on a bearing that has one). The from_* calls end
  // with it.
  void compute_visibility(OccupancyGrid& grid) const;

  const Intrinsics& intrinsics() const { return k_; }
  const CameraMount& mount() const { return mount_; }
  const GridParams& params() const { return params_; }

 private:
  std::string check_depth(const ImageF& depth) const;
  Expected<OccupancyGrid> build(const ImageF& depth, const ImageF* depth_sigma) const;
  Intrinsics k_;
  CameraMount mount_;
  GridParams params_;
  GridGeometry geo_;
  std::vector<Eigen::Vector3f> rays_;  // per pixel: robot-frame direction of the ray with camera z = 1
  Eigen::Vector3d origin_;             // camera centre, robot frame
  double left_ = 0, right_ = 0;        // horizontal field of view, bearings from the camera
  double e_top_ = 0, e_bottom_ = 0;    // vertical field of view at the centre column, elevations
};

// One-shot conveniences for tools and tests: a GridBuilder, then the call; they throw InputError
// where the builder's call would return an error.
OccupancyGrid grid_from_depth(const ImageF& depth, const Intrinsics& k, const CameraMount& mount,
                              const GridParams& params);
std::vector<float> nearest_column_depth(const ImageF& depth, const Intrinsics& k, const CameraMount& mount,
                                        const GridParams& params);
OccupancyGrid grid_from_columns(std::span<const float> column_depth, const Intrinsics& k, const CameraMount& mount,
                                const GridParams& params);

}  // namespace mrnav::match
