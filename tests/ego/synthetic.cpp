#include "synthetic.hpp"

#include <cmath>
#include <limits>

namespace mrnav::test {
namespace {

uint32_t hash3(int32_t i, int32_t j, uint32_t s) {
  uint32_t h = static_cast<uint32_t>(i) * 0x8da6b343u ^ static_cast<uint32_t>(j) * 0xd8163841u ^ s * 0xcb1ab31fu;
  h ^= h >> 13;
  h *= 0x5bd1e995u;
  h ^= h >> 15;
  return h;
}

double lattice(int32_t i, int32_t j, uint32_t s) { return (hash3(i, j, s) & 0xffffff) / double(0xffffff); }

// C2 value noise (quintic fade) on a unit lattice.
double value_noise(double x, double y, uint32_t s) {
  const double fx = std::floor(x), fy = std::floor(y);
  const auto i = static_cast<int32_t>(fx), j = static_cast<int32_t>(fy);
  const double tx = x - fx, ty = y - fy;
  auto fade = [](double t) { return t * t * t * (t * (t * 6 - 15) + 10); };
  const double u = fade(tx), v = fade(ty);
  const double a = lattice(i, j, s), b = lattice(i + 1, j, s), c = lattice(i, j + 1, s), d = lattice(i + 1, j + 1, s);
  return (a * (1 - u) + b * u) * (1 - v) + (c * (1 - u) + d * u) * v;
}

// Surface ids: 0..5 room faces (-x, +x, -y, +y, -z, +z), 6 + 6 b + f faces of box b.
Eigen::Vector2d surface_coords(int face, const Eigen::Vector3d& p) {
  switch (face % 6) {
    case 0:
    case 1: return {p.y(), p.z()};
    case 2:
    case 3: return {p.x(), p.z()};
    default: return {p.x(), p.y()};
  }
}

// Ray against an axis-aligned box: entry (outside) or exit (inside) distance and face.
std::optional<std::pair<double, int>> slab(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& lo,
                                           const Eigen::Vector3d& hi, bool inside) {
  double t_enter = -std::numeric_limits<double>::infinity(), t_exit = std::numeric_limits<double>::infinity();
  int f_enter = -1, f_exit = -1;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-15) {
      if (o[a] < lo[a] || o[a] > hi[a]) return std::nullopt;
      continue;
    }
    double t0 = (lo[a] - o[a]) / d[a], t1 = (hi[a] - o[a]) / d[a];
    int f0 = 2 * a, f1 = 2 * a + 1;
    if (t0 > t1) std::swap(t0, t1), std::swap(f0, f1);
    if (t0 > t_enter) t_enter = t0, f_enter = f0;
    if (t1 < t_exit) t_exit = t1, f_exit = f1;
  }
  if (t_enter > t_exit) return std::nullopt;
  if (inside) return t_exit > 0 ? std::optional(std::pair(t_exit, f_exit)) : std::nullopt;
  return t_enter > 1e-9 ? std::optional(std::pair(t_enter, f_enter)) : std::nullopt;
}

}  // namespace

double SyntheticScene::texture(int id, const Eigen::Vector3d& p) const {
  const Eigen::Vector2d c = surface_coords(id, p) / texture_scale;
  const uint32_t s = seed * 977u + static_cast<uint32_t>(id) * 131u + (id >= 6 ? boxes[size_t((id - 6) / 6)].seed : 0u);
  double v = 0, total = 0;
  const double cells[] = {0.5, 0.25, 0.12, 0.06};
  const double amps[] = {1.0, 0.8, 0.6, 0.45};
  for (int o = 0; o < 4; ++o) {
    v += amps[o] * value_noise(c.x() / cells[o] + 17.3 * o, c.y() / cells[o] - 5.1 * o, s + uint32_t(o));
    total += amps[o];
  }
  return 20.0 + 215.0 * (v / total);
}

std::optional<std::pair<double, int>> SyntheticScene::cast(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                                                           bool moved) const {
  auto best = slab(origin, dir, room_lo, room_hi, true);
  for (size_t b = 0; b < boxes.size(); ++b) {
    const Eigen::Vector3d off = moved ? boxes[b].offset_b : Eigen::Vector3d::Zero();
    if (auto h = slab(origin, dir, boxes[b].lo + off, boxes[b].hi + off, false); h && (!best || h->first < best->first))
      best = std::pair(h->first, 6 + 6 * static_cast<int>(b) + h->second);
  }
  return best;
}

ImageF SyntheticScene::render(const Intrinsics& k, const Eigen::Isometry3d& t_wc, bool moved, int supersample) const {
  ImageF img(k.width, k.height);
  const Eigen::Vector3d o = t_wc.translation();
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      double sum = 0;
      for (int sy = 0; sy < supersample; ++sy)
        for (int sx = 0; sx < supersample; ++sx) {
          const double u = x + (sx + 0.5) / supersample - 0.5, v = y + (sy + 0.5) / supersample - 0.5;
          const Eigen::Vector3d d = t_wc.linear() * k.ray(u, v);
          const auto hit = cast(o, d, moved);
          if (!hit) continue;
          Eigen::Vector3d p = o + hit->first * d;
          if (moved && hit->second >= 6) p -= boxes[size_t((hit->second - 6) / 6)].offset_b;
          sum += texture(hit->second, p);
        }
      img(x, y) = static_cast<float>(sum / (supersample * supersample));
    }
  return img;
}

ImageF SyntheticScene::depth(const Intrinsics& k, const Eigen::Isometry3d& t_wc, bool moved) const {
  ImageF z(k.width, k.height);
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      const auto hit = cast(t_wc.translation(), t_wc.linear() * k.ray(x, y), moved);
      z(x, y) = hit ? static_cast<float>(hit->first) : 0.0f;  // ray has z = 1: distance along it is Z
    }
  return z;
}

FlowField SyntheticScene::flow(const Intrinsics& k, const Eigen::Isometry3d& t_wa, const Eigen::Isometry3d& t_wb,
                               bool mark_unknown) const {
  FlowField f(k.width, k.height);
  const Eigen::Isometry3d t_bw = t_wb.inverse();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      const Eigen::Vector3d d = t_wa.linear() * k.ray(x, y);
      const auto hit = cast(t_wa.translation(), d, false);
      if (!hit) {
        f.u(x, y) = f.v(x, y) = nan;
        continue;
      }
      Eigen::Vector3d p = t_wa.translation() + hit->first * d;
      if (hit->second >= 6) p += boxes[size_t((hit->second - 6) / 6)].offset_b;
      const Eigen::Vector3d pb = t_bw * p;
      const Eigen::Vector2d q = k.project(pb);
      f.u(x, y) = static_cast<float>(q.x() - x);
      f.v(x, y) = static_cast<float>(q.y() - y);
      if (!mark_unknown) continue;
      bool ok = pb.z() > 1e-6 && q.x() >= 0 && q.y() >= 0 && q.x() <= k.width - 1 && q.y() <= k.height - 1;
      if (ok) {
        const Eigen::Vector3d db = t_wb.linear() * k.ray(q.x(), q.y());
        const auto hb = cast(t_wb.translation(), db, true);
        ok = hb && std::abs(hb->first - pb.z()) < 1e-4 * pb.z();
      }
      if (!ok) f.u(x, y) = f.v(x, y) = nan;
    }
  return f;
}

Eigen::Isometry3d camera_pose(double x, double y, double heading, double height, double tilt, double forward) {
  Eigen::Isometry3d t_wr = Eigen::Isometry3d::Identity();
  t_wr.linear() = Eigen::AngleAxisd(heading, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  t_wr.translation() = Eigen::Vector3d(x, y, 0.0);
  CameraMount mount{.height = height, .forward = forward, .tilt = tilt};
  return t_wr * mount.robot_from_camera();
}

Intrinsics test_camera(int width, int height) {
  Intrinsics k;
  k.width = width, k.height = height;
  k.fx = k.fy = 0.5 * width / std::tan(deg2rad(30.0));
  k.cx = 0.5 * (width - 1), k.cy = 0.5 * (height - 1);
  return k;
}

}  // namespace mrnav::test
