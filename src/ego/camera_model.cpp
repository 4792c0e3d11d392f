#include "mrnav/ego/camera_model.hpp"

#include <charconv>
#include <cmath>
#include <string>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"

namespace mrnav::ego {

Eigen::Vector2d CameraModel::distort(const Eigen::Vector2d& n) const {
  const auto& d = k_.distortion;
  const double x = n.x(), y = n.y(), r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (d[0] + r2 * (d[1] + r2 * d[4]));
  return {x * radial + 2.0 * d[2] * x * y + d[3] * (r2 + 2.0 * x * x),
          y * radial + d[2] * (r2 + 2.0 * y * y) + 2.0 * d[3] * x * y};
}

Eigen::Matrix2d CameraModel::distort_jacobian(const Eigen::Vector2d& n) const {
  const auto& d = k_.distortion;
  const double x = n.x(), y = n.y(), r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (d[0] + r2 * (d[1] + r2 * d[4]));
  const double dr = 2.0 * d[0] + r2 * (4.0 * d[1] + 6.0 * d[4] * r2);  // d radial / d(x or y) = dr * (x or y)
  Eigen::Matrix2d j;
  j(0, 0) = radial + dr * x * x + 2.0 * d[2] * y + 6.0 * d[3] * x;
  j(0, 1) = dr * x * y + 2.0 * d[2] * x + 2.0 * d[3] * y;
  j(1, 0) = dr * x * y + 2.0 * d[2] * x + 2.0 * d[3] * y;
  j(1, 1) = radial + dr * y * y + 6.0 * d[2] * y + 2.0 * d[3] * x;
  return j;
}

Eigen::Vector2d CameraModel::pixel(const Eigen::Vector2d& n) const {
  const Eigen::Vector2d nd = distorted() ? distort(n) : n;
  return {k_.fx * nd.x() + k_.cx, k_.fy * nd.y() + k_.cy};
}

Eigen::Matrix2d CameraModel::pixel_jacobian(const Eigen::Vector2d& n) const {
  Eigen::Matrix2d j = distorted() ? distort_jacobian(n) : Eigen::Matrix2d::Identity();
  j.row(0) *= k_.fx;
  j.row(1) *= k_.fy;
  return j;
}

std::optional<Eigen::Vector2d> CameraModel::normalized(double u, double v) const {
  const Eigen::Vector2d nd((u - k_.cx) / k_.fx, (v - k_.cy) / k_.fy);
  if (!distorted()) return nd;
  Eigen::Vector2d n = nd;
  for (int it = 0; it < 50; ++it) {
    const Eigen::Vector2d e = distort(n) - nd;
    if (e.norm() < 1e-10) return n;
    const Eigen::Matrix2d j = distort_jacobian(n);
    if (std::abs(j.determinant()) < 1e-9) return std::nullopt;
    n -= j.inverse() * e;
    if (!n.allFinite() || n.norm() > 1e3) return std::nullopt;
  }
  return (distort(n) - nd).norm() < 1e-10 ? std::optional(n) : std::nullopt;
}

Matrix23 translation_basis_n(const Eigen::Vector2d& n) {
  Matrix23 a;
  a << -1, 0, n.x(), 0, -1, n.y();
  return a;
}

Matrix23 rotation_basis_n(const Eigen::Vector2d& n) {
  const double x = n.x(), y = n.y();
  Matrix23 b;
  b << x * y, -(1 + x * x), y, 1 + y * y, -x * y, -x;
  return b;
}

std::vector<float> normalized_map(const Intrinsics& k) {
  const CameraModel cam(k);
  std::vector<float> map(static_cast<size_t>(k.width) * static_cast<size_t>(k.height) * 2);
  size_t i = 0;
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      const auto n = cam.normalized(x, y);
      const Eigen::Vector2d v = n ? *n : Eigen::Vector2d((x - k.cx) / k.fx, (y - k.cy) / k.fy);
      map[i++] = static_cast<float>(v.x());
      map[i++] = static_cast<float>(v.y());
    }
  return map;
}

Intrinsics parse_intrinsics(std::string_view text, int width, int height, std::string_view what) {
  std::vector<double> v;
  size_t pos = 0;
  while (pos <= text.size()) {
    const size_t comma = std::min(text.find(',', pos), text.size());
    std::string item(text.substr(pos, comma - pos));
    while (!item.empty() && item.front() == ' ') item.erase(item.begin());
    while (!item.empty() && item.back() == ' ') item.pop_back();
    double d = 0;
    const auto [p, ec] = std::from_chars(item.data(), item.data() + item.size(), d);
    if (item.empty() || ec != std::errc() || p != item.data() + item.size() || !std::isfinite(d))
      throw InputError(fmt::format("{}: '{}' is not a number (expected fx,fy,cx,cy[,k1,k2,p1,p2,k3])", what, item));
    v.push_back(d);
    pos = comma + 1;
  }
  if (v.size() != 4 && v.size() != 9)
    throw InputError(fmt::format("{}: {} values given, expected 4 (fx,fy,cx,cy) or 9 (with k1,k2,p1,p2,k3)", what,
                                 v.size()));
  if (v[0] <= 0 || v[1] <= 0) throw InputError(fmt::format("{}: focal lengths must be positive", what));
  Intrinsics k;
  k.fx = v[0], k.fy = v[1], k.cx = v[2], k.cy = v[3];
  k.width = width, k.height = height;
  if (v.size() == 9)
    for (size_t i = 0; i < 5; ++i) k.distortion[i] = v[4 + i];
  return k;
}

Intrinsics level_intrinsics(const Intrinsics& k0, int width, int height, double scale_x, double scale_y) {
  Intrinsics k = k0;
  k.fx = k0.fx / scale_x, k.cx = k0.cx / scale_x;
  k.fy = k0.fy / scale_y, k.cy = k0.cy / scale_y;
  k.width = width, k.height = height;
  return k;
}

}  // namespace mrnav::ego
