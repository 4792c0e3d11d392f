#include "mrnav/match/grid.hpp"

#include <algorithm>
#include <limits>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"

namespace mrnav::match {

void GridParams::validate() const {
  auto bad = [](const char* name, double v, const char* range) {
    throw InputError(fmt::format("grid parameter {}: {} is out of range {}", name, v, range));
  };
  if (!(cell >= 0.005 && cell <= 1.0)) bad("cell", cell, "[0.005, 1] m");
  if (!(max_range > cell && max_range <= 100.0)) bad("max_range", max_range, "(cell, 100] m");
  if (!(z_min >= -10.0 && z_min < z_max)) bad("z_min", z_min, "[-10, z_max) m");
  if (!(z_max <= 10.0)) bad("z_max", z_max, "(z_min, 10] m");
  if (min_points < 1 || min_points > 100000) bad("min_points", min_points, "[1, 100000]");
  if (!(lateral_range >= 0 && lateral_range <= 100.0)) bad("lateral_range", lateral_range, "[0, 100] m");
  const GridGeometry g = geometry();
  if (double(g.nx) * g.ny > 16e6) bad("cells", double(g.nx) * g.ny, "at most 16e6");
}

GridGeometry GridParams::geometry() const {
  GridGeometry g;
  g.cell = cell;
  g.nx = std::max(1, int(std::ceil(max_range / cell - 1e-9)));
  const int half = std::max(1, int(std::ceil((lateral_range > 0 ? lateral_range : max_range) / cell - 1e-9)));
  g.ny = 2 * half;
  g.x0 = 0.0;
  g.y0 = -half * cell;
  return g;
}

std::vector<Eigen::Vector2d> OccupancyGrid::occupied_points() const {
  std::vector<Eigen::Vector2d> pts;
  for (int iy = 0; iy < geo.ny; ++iy)
    for (int ix = 0; ix < geo.nx; ++ix)
      if (occupied(ix, iy)) pts.push_back(geo.centre(ix, iy));
  return pts;
}

int OccupancyGrid::occupied_count() const { return int(std::count(occupied.pixels().begin(), occupied.pixels().end(), 1)); }
int OccupancyGrid::seen_count() const { return int(std::count(seen.pixels().begin(), seen.pixels().end(), 1)); }

double OccupancyGrid::clear_ahead(double half_width, int min_cells) const {
  // Column by column from the robot outwards, counting the corridor's occupied cells.
  int found = 0;
  const int iy0 = std::max(0, geo.iy_of(-half_width)), iy1 = std::min(geo.ny - 1, geo.iy_of(half_width));
  for (int ix = std::max(0, geo.ix_of(0.0)); ix < geo.nx; ++ix) {
    const double near = geo.x0 + ix * geo.cell;
    for (int iy = iy0; iy <= iy1; ++iy) {
      const Eigen::Vector2d c = geo.centre(ix, iy);
      if (c.x() <= 0.0 || std::abs(c.y()) > half_width || !occupied(ix, iy)) continue;
      if (++found >= std::max(1, min_cells)) return std::max(0.0, near);
    }
  }
  return std::numeric_limits<double>::infinity();
}

int OccupancyGrid::freer_side(double range) const {
  long left = 0, right = 0;
  const int ix1 = std::min(geo.nx - 1, geo.ix_of(range));
  for (int ix = std::max(0, geo.ix_of(0.0)); ix <= ix1; ++ix)
    for (int iy = 0; iy < geo.ny; ++iy) {
      const Eigen::Vector2d c = geo.centre(ix, iy);
      if (c.x() <= 0.0 || c.x() > range || c.y() == 0.0 || !seen(ix, iy)) continue;
      (c.y() > 0.0 ? left : right) += occupied(ix, iy) ? -1 : 1;
    }
  return left > right ? 1 : right > left ? -1 : 0;
}

GridBuilder::GridBuilder(const Intrinsics& k, const CameraMount& mount, const GridParams& params)
    : k_(k), mount_(mount), params_(params) {
  params_.validate();
  if (!(k.fx > 0 && k.fy > 0) || k.width < 1 || k.height < 1 || k.width > 16384 || k.height > 16384)
    throw InputError(fmt::format("grid: intrinsics fx {} fy {} size {}x{} are not a camera", k.fx, k.fy, k.width, k.height));
  if (!(std::isfinite(mount.height) && std::isfinite(mount.forward) && std::abs(mount.tilt) < kPi / 2))
    throw InputError(fmt::format("grid: camera mount height {} forward {} tilt {} rad is not usable", mount.height,
                                 mount.forward, mount.tilt));
  geo_ = params_.geometry();
  const Eigen::Isometry3d rc = mount.robot_from_camera();
  const Eigen::Matrix3d r = rc.linear();
  origin_ = rc.translation();
  rays_.resize(size_t(k.width) * size_t(k.height));
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u) rays_[size_t(v) * size_t(k.width) + size_t(u)] = (r * k.ray(u, v)).cast<float>();
  auto ray = [&](double u, double v) { return Eigen::Vector3d(r * k.ray(u, v)); };
  // Horizontal field of view: the narrowest bearings of the image's side edges over its rows (a
  // tilted camera's edge columns are not vertical planes).
  left_ = kPi, right_ = -kPi;
  for (double v : {-0.5, k.cy, k.height - 0.5}) {
    const Eigen::Vector3d a = ray(-0.5, v), b = ray(k.width - 0.5, v);
    if (a.x() > 0) left_ = std::min(left_, std::atan2(a.y(), a.x()));
    if (b.x() > 0) right_ = std::max(right_, std::atan2(b.y(), b.x()));
  }
  auto elevation = [](const Eigen::Vector3d& d) { return std::atan2(d.z(), std::hypot(d.x(), d.y())); };
  e_top_ = elevation(ray(k.cx, -0.5)), e_bottom_ = elevation(ray(k.cx, k.height - 0.5));
}

std::string GridBuilder::check_depth(const ImageF& depth) const {
  if (depth.width() != k_.width || depth.height() != k_.height)
    return fmt::format("grid: depth image {}x{} does not match the camera's {}x{}", depth.width(), depth.height(),
                       k_.width, k_.height);
  return {};
}

namespace {
bool valid_depth(float d) { return std::isfinite(d) && d > 0.0f; }
}  // namespace

void GridBuilder::compute_visibility(OccupancyGrid& grid) const {
  const GridGeometry& g = grid.geo;
  const Eigen::Vector2d cam(mount_.forward, 0.0);
  const double h = mount_.height;
  std::fill(grid.seen.pixels().begin(), grid.seen.pixels().end(), uint8_t{0});
  if (!(left_ > right_)) return;
  // Angular z-buffer of the nearest occupied cell per bearing bin.
  const double bin = 0.5 * g.cell / params_.max_range;
  const int bins = int(std::ceil((left_ - right_) / bin)) + 1;
  std::vector<double> nearest(size_t(bins), std::numeric_limits<double>::infinity());
  auto bin_of = [&](double b) { return int(std::floor((b - right_) / bin)); };
  const double half_diag = 0.5 * std::sqrt(2.0) * g.cell;
  for (int iy = 0; iy < g.ny; ++iy)
    for (int ix = 0; ix < g.nx; ++ix) {
      if (!grid.occupied(ix, iy)) continue;
      const Eigen::Vector2d d = g.centre(ix, iy) - cam;
      const double rng = d.norm();
      if (rng <= half_diag) continue;
      const double b = std::atan2(d.y(), d.x()), ext = std::asin(std::min(1.0, half_diag / rng));
      for (int i = std::max(0, bin_of(b - ext)); i <= std::min(bins - 1, bin_of(b + ext)); ++i)
        nearest[size_t(i)] = std::min(nearest[size_t(i)], rng);
    }
  for (int iy = 0; iy < g.ny; ++iy)
    for (int ix = 0; ix < g.nx; ++ix) {
      if (grid.occupied(ix, iy)) {
        grid.seen(ix, iy) = 1;
        continue;
      }
      const Eigen::Vector2d d = g.centre(ix, iy) - cam;
      const double rng = d.norm();
      if (rng > params_.max_range || d.x() <= 0) continue;
      const double b = std::atan2(d.y(), d.x());
      if (b > left_ || b < right_) continue;
      // The band [z_min, z_max] at this range must meet the vertical field of view.
      if (std::atan2(params_.z_max - h, rng) < e_bottom_ || std::atan2(params_.z_min - h, rng) > e_top_) continue;
      const int i = std::clamp(bin_of(b), 0, bins - 1);
      if (params_.free_needs_depth && std::isinf(nearest[size_t(i)])) continue;
      if (rng <= nearest[size_t(i)] + half_diag) grid.seen(ix, iy) = 1;
    }
}

Expected<OccupancyGrid> GridBuilder::from_depth(const ImageF& depth) const { return build(depth, nullptr); }

Expected<OccupancyGrid> GridBuilder::from_depth_with_spread(const ImageF& depth, const ImageF& depth_sigma) const {
  if (!depth_sigma.same_size(depth))
    return fail("grid: depth deviation image {}x{} does not match the depth's {}x{}", depth_sigma.width(),
                depth_sigma.height(), depth.width(), depth.height());
  return build(depth, &depth_sigma);
}

Expected<OccupancyGrid> GridBuilder::build(const ImageF& depth, const ImageF* depth_sigma) const {
  if (std::string e = check_depth(depth); !e.empty()) return fail(e);
  OccupancyGrid grid(geo_);
  const GridGeometry& g = grid.geo;
  Image<int32_t> count(g.nx, g.ny, 0);
  ImageF spread_sum;
  if (depth_sigma) {
    spread_sum = ImageF(g.nx, g.ny, 0.0f);
    grid.spread_origin = origin_.head<2>();
  }
  const float r2 = float(params_.max_range * params_.max_range);
  for (size_t i = 0; i < depth.size(); ++i) {
    const float z = depth[i];
    if (!valid_depth(z)) continue;
    const Eigen::Vector3f p = rays_[i] * z;  // relative to the camera centre
    const double pz = p.z() + origin_.z();
    if (pz < params_.z_min || pz > params_.z_max) continue;
    if (p.x() * p.x() + p.y() * p.y() > r2) continue;
    const int ix = g.ix_of(p.x() + origin_.x()), iy = g.iy_of(p.y() + origin_.y());
    if (!g.contains(ix, iy)) continue;
    ++count(ix, iy);
    // A depth error dz moves the point by dz times the ray's floor component (the ray has camera z = 1).
    if (depth_sigma) spread_sum(ix, iy) += std::max(0.0f, (*depth_sigma)[i]) * rays_[i].head<2>().norm();
  }
  for (size_t i = 0; i < count.size(); ++i) grid.occupied[i] = count[i] >= params_.min_points ? 1 : 0;
  if (depth_sigma) {
    grid.spread = ImageF(g.nx, g.ny, 0.0f);
    for (size_t i = 0; i < count.size(); ++i)
      if (grid.occupied[i]) grid.spread[i] = spread_sum[i] / float(count[i]);
  }
  compute_visibility(grid);
  return grid;
}

Expected<std::vector<float>> GridBuilder::column_depth(const ImageF& depth) const {
  if (std::string e = check_depth(depth); !e.empty()) return fail(e);
  std::vector<float> out(size_t(depth.width()), 0.0f);
  const float r2 = float(params_.max_range * params_.max_range);
  for (int v = 0; v < depth.height(); ++v)
    for (int u = 0; u < depth.width(); ++u) {
      const size_t i = size_t(v) * size_t(depth.width()) + size_t(u);
      const float z = depth[i];
      if (!valid_depth(z)) continue;
      const Eigen::Vector3f p = rays_[i] * z;
      const double pz = p.z() + origin_.z();
      if (pz < params_.z_min || pz > params_.z_max) continue;
      if (p.x() <= 0 || p.x() * p.x() + p.y() * p.y() > r2) continue;
      float& o = out[size_t(u)];
      if (o == 0.0f || p.x() < o) o = p.x();
    }
  return out;
}

Expected<OccupancyGrid> GridBuilder::from_columns(std::span<const float> column_depth) const {
  if (column_depth.size() != size_t(k_.width))
    return fail("grid: {} column depths for an image {} columns wide", column_depth.size(), k_.width);
  OccupancyGrid grid(geo_);
  const GridGeometry& g = grid.geo;
  for (size_t u = 0; u < column_depth.size(); ++u) {
    const float d = column_depth[u];
    if (!valid_depth(d)) continue;
    const double y = -(double(u) - k_.cx) * d / k_.fx;
    if (std::hypot(double(d), y) > params_.max_range) continue;
    const int ix = g.ix_of(mount_.forward + d), iy = g.iy_of(y);
    if (g.contains(ix, iy)) grid.occupied(ix, iy) = 1;
  }
  compute_visibility(grid);
  return grid;
}

namespace {
template <class T>
T or_throw(Expected<T> r) {
  if (!r) throw InputError(r.error().what);
  return std::move(*r);
}
}  // namespace

OccupancyGrid grid_from_depth(const ImageF& depth, const Intrinsics& k, const CameraMount& mount,
                              const GridParams& params) {
  return or_throw(GridBuilder(k, mount, params).from_depth(depth));
}

std::vector<float> nearest_column_depth(const ImageF& depth, const Intrinsics& k, const CameraMount& mount,
                                        const GridParams& params) {
  return or_throw(GridBuilder(k, mount, params).column_depth(depth));
}

OccupancyGrid grid_from_columns(std::span<const float> column_depth, const Intrinsics& k, const CameraMount& mount,
                                const GridParams& params) {
  return or_throw(GridBuilder(k, mount, params).from_columns(column_depth));
}

}  // namespace mrnav::match
