// CPU references of shaders/ego_*.comp in double precision (see include/mrnav/ego/ref.hpp).
#include "mrnav/ego/ref.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "mrnav/vision/ref.hpp"

namespace mrnav::ego::ref {
namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;
using Row = std::array<double, 6>;

// ego_row: h^T [rho A_n | B_n] for a gradient h in normalised units.
Row motion_row(const Vector2d& n, const Vector2d& h, double rho) {
  const double x = n.x(), y = n.y();
  return {-rho * h.x(),
          -rho * h.y(),
          rho * (h.x() * x + h.y() * y),
          h.x() * x * y + h.y() * (1 + y * y),
          -h.x() * (1 + x * x) - h.y() * x * y,
          h.x() * y - h.y() * x};
}

double robust_weight(double r_abs, Robust mode, double k) {
  if (mode == Robust::Huber) return r_abs <= k ? 1.0 : k / r_abs;
  if (mode == Robust::Tukey) {
    const double q = r_abs / k;
    return q < 1.0 ? (1 - q * q) * (1 - q * q) : 0.0;
  }
  return 1.0;
}

void histogram(Sums& acc, double r_abs, double s0) {
  const int bin = std::clamp(static_cast<int>(std::floor(2.0 * std::log2(std::max(r_abs, 1e-30) / s0))) + 8, 0, 15);
  acc[size_t(kSlotHistogram + bin)] += 1;
}

void accumulate(Sums& acc, const Row& j, double r, double w) {
  int k = 0;
  for (int a = 0; a < 6; ++a) {
    for (int b = a; b < 6; ++b) acc[k++] += w * j[a] * j[b];
    acc[kSlotB + a] += w * j[a] * r;
  }
}

// ego_transfer: X = M (n, 1) - rho s; false when not in front of B.
bool transfer(const Vector2d& n, double rho, const Transfer& xf, Vector3d& X) {
  X = xf.m * Vector3d(n.x(), n.y(), 1.0) - rho * xf.s;
  return X.z() > 1e-6;
}

bool known(float v) { return v == v && std::abs(v) < 1e9f; }
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// Pixel of X and d(pixel)/d(rho) for dX/drho = -s (ego_inverse_depth.comp).
Vector2d transfer_derivative(const CameraModel& model, const Vector3d& X, const Vector3d& s, Vector2d& a) {
  const Vector2d nb = X.head<2>() / X.z();
  const Vector2d dn = (-s.head<2>() * X.z() + X.head<2>() * s.z()) / (X.z() * X.z());
  a = model.pixel_jacobian(nb) * dn;
  return model.pixel(nb);
}

}  // namespace

Eigen::Vector2d Camera::normalized(int x, int y) const {
  const auto& k = model.intrinsics();
  if (model.distorted() && nmap) {
    const size_t i = (static_cast<size_t>(y) * static_cast<size_t>(k.width) + static_cast<size_t>(x)) * 2;
    return {(*nmap)[i], (*nmap)[i + 1]};
  }
  return {(x - k.cx) / k.fx, (y - k.cy) / k.fy};
}

Sums photometric_sums(const ImageF& a, const ImageF& b, const ImageF& rho, const Camera& cam, const Transfer& xf,
                      const PassSpec& pass) {
  Sums acc{};
  const int w = a.width(), h = a.height(), step = std::max(pass.stride, 1);
  for (int y = 0; y < h; y += step)
    for (int x = 0; x < w; x += step) {
      const Vector2d n = cam.normalized(x, y);
      const double r_inv = rho(x, y);
      Vector3d X;
      if (!transfer(n, r_inv, xf, X)) continue;
      const Vector2d q = cam.model.pixel(X.head<2>() / X.z());
      if (!(q.x() >= 0 && q.y() >= 0 && q.x() <= w - 1 && q.y() <= h - 1)) continue;
      using vision::ref::sample_bilinear;
      const double ib_q = sample_bilinear(b, q.x(), q.y());
      const int xl = std::max(x - 1, 0), xr = std::min(x + 1, w - 1), yu = std::max(y - 1, 0),
                yd = std::min(y + 1, h - 1);
      const Vector2d ga(0.5 * (double(a(xr, y)) - a(xl, y)), 0.5 * (double(a(x, yd)) - a(x, yu)));
      Vector2d g = ga;
      if (pass.esm) {
        const Vector2d gb(0.5 * (sample_bilinear(b, q.x() + 1, q.y()) - sample_bilinear(b, q.x() - 1, q.y())),
                          0.5 * (sample_bilinear(b, q.x(), q.y() + 1) - sample_bilinear(b, q.x(), q.y() - 1)));
        g = 0.5 * (ga + gb);
      }
      const Vector2d hn = cam.model.pixel_jacobian(n).transpose() * g;
      const double r = ib_q - a(x, y);
      const double wt = robust_weight(std::abs(r), pass.robust, pass.threshold);
      accumulate(acc, motion_row(n, hn, r_inv), r, wt);
      acc[kSlotWr2] += wt * r * r;
      acc[kSlotW] += wt;
      acc[kSlotCount] += 1;
      acc[kSlotR2] += r * r;
      acc[kSlotTexture] += ga.squaredNorm();
      histogram(acc, std::abs(r), pass.scale);
    }
  return acc;
}

Sums flow_fit_sums(const FlowField& flow, const ImageF& rho, const Camera& cam, const Transfer& xf,
                   const PassSpec& pass) {
  Sums acc{};
  const int w = flow.width(), h = flow.height(), step = std::max(pass.stride, 1);
  for (int y = 0; y < h; y += step)
    for (int x = 0; x < w; x += step) {
      const float u = flow.u(x, y), v = flow.v(x, y);
      if (!known(u) || !known(v)) continue;
      const Vector2d n = cam.normalized(x, y);
      const double r_inv = rho(x, y);
      Vector3d X;
      if (!transfer(n, r_inv, xf, X)) continue;
      const Vector2d e = cam.model.pixel(X.head<2>() / X.z()) - Vector2d(x + double(u), y + double(v));
      const Eigen::Matrix2d j = cam.model.pixel_jacobian(n);
      const double e2 = e.squaredNorm();
      const double wt = robust_weight(std::sqrt(e2), pass.robust, pass.threshold);
      accumulate(acc, motion_row(n, j.row(0).transpose(), r_inv), e.x(), wt);
      accumulate(acc, motion_row(n, j.row(1).transpose(), r_inv), e.y(), wt);
      acc[kSlotWr2] += wt * e2;
      acc[kSlotW] += wt;
      acc[kSlotCount] += 1;
      acc[kSlotR2] += e2;
      histogram(acc, std::sqrt(e2), pass.scale);
    }
  return acc;
}

Sums epipolar_sums(const FlowField& flow, const Camera& cam, const Transfer& xf, const PassSpec& pass, double f) {
  Sums acc{};
  const int w = flow.width(), h = flow.height(), step = std::max(pass.stride, 1);
  const Eigen::Matrix3d rot = xf.m.transpose();
  const Vector3d t = rot * xf.s;
  for (int y = 0; y < h; y += step)
    for (int x = 0; x < w; x += step) {
      const float u = flow.u(x, y), v = flow.v(x, y);
      if (!known(u) || !known(v)) continue;
      const Vector2d na = cam.normalized(x, y);
      const auto nb = cam.model.normalized(x + double(u), y + double(v));
      if (!nb) continue;
      const Vector3d ra(na.x(), na.y(), 1.0), rb(nb->x(), nb->y(), 1.0);
      const Vector3d rrb = rot * rb;
      const Vector3d l = t.cross(rrb);
      const double l2 = l.head<2>().squaredNorm();
      if (!(l2 > 1e-20)) continue;
      const double sc = f / std::sqrt(l2);
      const Vector3d dt = rrb.cross(ra);
      const Vector3d dw = rb.cross(rot.transpose() * ra.cross(t));
      const double r = sc * t.dot(dt);
      const double wt = robust_weight(std::abs(r), pass.robust, pass.threshold);
      accumulate(acc, Row{sc * dt.x(), sc * dt.y(), sc * dt.z(), sc * dw.x(), sc * dw.y(), sc * dw.z()}, r, wt);
      acc[kSlotWr2] += wt * r * r;
      acc[kSlotW] += wt;
      acc[kSlotCount] += 1;
      acc[kSlotR2] += r * r;
      histogram(acc, std::abs(r), pass.scale);
    }
  return acc;
}

FlowField rotational_subtraction(const FlowField& flow, const Camera& cam, const Transfer& xf, bool exact,
                                 const Eigen::Vector3d& omega) {
  const int w = flow.width(), h = flow.height();
  FlowField out(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float u = flow.u(x, y), v = flow.v(x, y);
      if (!known(u) || !known(v)) {
        out.u(x, y) = out.v(x, y) = kNaN;
        continue;
      }
      const Vector2d n = cam.normalized(x, y);
      Vector2d rot;
      if (exact) {
        Vector3d X;
        if (!transfer(n, 0.0, xf, X)) {
          out.u(x, y) = out.v(x, y) = kNaN;
          continue;
        }
        rot = cam.model.pixel(X.head<2>() / X.z()) - Vector2d(x, y);
      } else {
        rot = cam.model.pixel_jacobian(n) * rotation_basis_n(n) * omega;
      }
      out.u(x, y) = static_cast<float>(u - rot.x());
      out.v(x, y) = static_cast<float>(v - rot.y());
    }
  return out;
}

void inverse_depth_update(const FlowField& trans, const Camera& cam, const Transfer& xf, const DepthState& prior,
                          const DepthUpdateParams& p, DepthState& fused, std::vector<Eigen::Vector2f>& measured) {
  const int w = trans.width(), h = trans.height();
  fused.assign(size_t(w) * size_t(h), Eigen::Vector4f::Zero());
  measured.assign(size_t(w) * size_t(h), Eigen::Vector2f(0, -1));
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t i = size_t(y) * size_t(w) + size_t(x);
      Eigen::Vector2d m(0, -1);
      [&] {
        if (p.sigma_flow2 <= 0) return;
        const float ux = trans.u(x, y), uy = trans.v(x, y);
        if (!known(ux) || !known(uy)) return;
        const Vector2d n = cam.normalized(x, y);
        Vector3d X;
        if (!transfer(n, 0.0, xf, X)) return;
        Vector2d a;
        const Vector2d p0 = transfer_derivative(cam.model, X, xf.s, a);
        const Vector2d obs = p0 + Vector2d(ux, uy);
        double a2 = a.squaredNorm();
        if (!(a2 >= p.a_min2)) return;
        double r = a.dot(obs - p0) / a2;
        if (!transfer(n, r, xf, X)) return;
        const Vector2d p1 = transfer_derivative(cam.model, X, xf.s, a);
        a2 = a.squaredNorm();
        if (!(a2 >= p.a_min2)) return;
        r += a.dot(obs - p1) / a2;
        m = {r, p.sigma_flow2 / a2};
      }();
      measured[i] = m.cast<float>();
      const Eigen::Vector4d pr = prior[i].cast<double>();
      Eigen::Vector4d st = pr;
      if (m.y() > 0) {
        if (pr.z() <= 0) {
          st = {m.x(), m.y(), 1, 0};
        } else {
          const double d = m.x() - pr.x(), total = m.y() + pr.y();
          if (d * d > p.chi2_gate * total)
            st = pr.w() + 1 >= p.reset_count ? Eigen::Vector4d(m.x(), m.y(), 1, 0)
                                              : Eigen::Vector4d(pr.x(), pr.y(), pr.z(), pr.w() + 1);
          else
            st = {pr.x() + pr.y() / total * d, pr.y() * m.y() / total, pr.z() + 1, 0};
        }
      }
      fused[i] = st.cast<float>();
    }
}

namespace {

// ego_propagate.comp's normalized_sub: bilinear in the undistortion map, analytic without distortion.
Vector2d normalized_sub(const Camera& cam, const Vector2d& p) {
  const auto& k = cam.model.intrinsics();
  if (!(cam.model.distorted() && cam.nmap)) return {(p.x() - k.cx) / k.fx, (p.y() - k.cy) / k.fy};
  const int w = k.width, h = k.height;
  const int x0 = std::clamp(int(std::floor(p.x())), 0, w - 1), y0 = std::clamp(int(std::floor(p.y())), 0, h - 1);
  const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const double tx = std::clamp(p.x() - x0, 0.0, 1.0), ty = std::clamp(p.y() - y0, 0.0, 1.0);
  auto at = [&](int x, int y) { return cam.normalized(x, y); };
  return (at(x0, y0) * (1 - tx) + at(x1, y0) * tx) * (1 - ty) + (at(x0, y1) * (1 - tx) + at(x1, y1) * tx) * ty;
}

// ego_propagate.comp's sample_state: the nearest neighbour with an estimate is the one with the
// largest bilinear weight (the first of 00, 10, 01, 11 on ties).
Eigen::Vector4d sample_state(const DepthState& s, int w, int h, const Vector2d& p) {
  const int x0 = int(std::floor(p.x())), y0 = int(std::floor(p.y()));
  const double tx = p.x() - x0, ty = p.y() - y0;
  Eigen::Vector4d st[4];
  double wt[4];
  int nearest = -1;
  double best = -1.0;
  for (int k = 0; k < 4; ++k) {
    const int qx = x0 + (k & 1), qy = y0 + (k >> 1);
    const bool inside = qx >= 0 && qy >= 0 && qx < w && qy < h;
    st[k] = inside ? Eigen::Vector4d(s[size_t(qy) * size_t(w) + size_t(qx)].cast<double>()) : Eigen::Vector4d::Zero();
    wt[k] = ((k & 1) ? tx : 1 - tx) * ((k >> 1) ? ty : 1 - ty);
    if (st[k][2] > 0 && wt[k] > best) best = wt[k], nearest = k;
  }
  if (nearest < 0) return Eigen::Vector4d::Zero();
  const Eigen::Vector4d ref = st[nearest];
  double sw = 0, sr = 0, sv = 0;
  for (int k = 0; k < 4; ++k) {
    if (st[k][2] <= 0 || std::abs(st[k][0] - ref[0]) > 0.15 * std::abs(ref[0])) continue;  // kSurface
    sw += wt[k], sr += wt[k] * st[k][0], sv += wt[k] * st[k][1];
  }
  return sw > 0 ? Eigen::Vector4d(sr / sw, sv / sw, ref[2], ref[3]) : ref;
}

}  // namespace

void propagate(const DepthState& fused_a, const Camera& cam, const Transfer& xf, const ImageF& static_basis,
               const PropagateParams& p, DepthState& prior_b, ImageF& basis_b) {
  const auto& k = cam.model.intrinsics();
  const int w = k.width, h = k.height;
  const Eigen::Matrix3d r = xf.m.transpose();
  const Vector3d t = r * xf.s;
  prior_b.assign(size_t(w) * size_t(h), Eigen::Vector4f::Zero());
  basis_b = static_basis;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t i = size_t(y) * size_t(w) + size_t(x);
      const Vector2d nq = cam.normalized(x, y);
      Eigen::Vector4d src = fused_a[i].cast<double>();
      double rho_b = std::max(src[2] > 0 ? src[0] : 0.0, 0.0);
      Eigen::Vector4d out = Eigen::Vector4d::Zero();
      for (int round = 0; round < p.rounds; ++round) {
        const Vector3d pa = r * Vector3d(nq.x(), nq.y(), 1.0) + rho_b * t;
        if (!(pa.z() > 1e-6)) break;
        const Vector2d xa = cam.model.pixel(pa.head<2>() / pa.z());
        if (!(xa.x() > -1 && xa.y() > -1 && xa.x() < w && xa.y() < h)) break;
        src = sample_state(fused_a, w, h, xa);
        if (src[2] <= 0) break;
        Vector3d X;
        const Vector2d na = normalized_sub(cam, xa);
        if (!transfer(na, std::max(src[0], 0.0), xf, X)) break;
        const double c = xf.m.row(2).dot(Vector3d(na.x(), na.y(), 1.0));
        const double jac = c / (X.z() * X.z());
        rho_b = std::max(src[0] / X.z(), 0.0);
        out = {src[0] / X.z(), jac * jac * src[1] * (1 + p.q_rel) + p.q_abs, src[2], src[3]};
      }
      prior_b[i] = out.cast<float>();
      const double rs = p.basis_rel_sigma;
      if (out[2] >= p.basis_min_count && out[0] > 0 && out[1] <= rs * rs * out[0] * out[0])
        basis_b(x, y) = static_cast<float>(out[0]);
    }
}

ImageF lowres_depth(const DepthState& state, int width, int height, int factor, int min_valid, const Confident& c) {
  const int ow = (width + factor - 1) / factor, oh = (height + factor - 1) / factor;
  ImageF out(ow, oh);
  for (int cy = 0; cy < oh; ++cy)
    for (int cx = 0; cx < ow; ++cx) {
      double sw = 0, swr = 0;
      int valid = 0;
      for (int y = cy * factor; y < std::min((cy + 1) * factor, height); ++y)
        for (int x = cx * factor; x < std::min((cx + 1) * factor, width); ++x) {
          const Eigen::Vector4f& st = state[size_t(y) * size_t(width) + size_t(x)];
          if (!c(st)) continue;
          const double wt = 1.0 / std::max<double>(st[1], 1e-20);
          sw += wt;
          swr += wt * st[0];
          ++valid;
        }
      out(cx, cy) = valid >= min_valid && swr > 0 ? static_cast<float>(sw / swr) : 0.0f;
    }
  return out;
}

std::vector<Eigen::Vector4f> column_depth(const DepthState& state, const Camera& cam,
                                          const Eigen::Isometry3d& robot_from_camera, const ColumnParams& p) {
  const auto& k = cam.model.intrinsics();
  const int w = k.width, h = k.height;
  const int support = std::clamp(p.support, 1, 8);
  std::vector<Eigen::Vector4f> out(size_t(w), Eigen::Vector4f::Zero());
  for (int x = 0; x < w; ++x) {
    struct Point {
      double z, rho, var;
      Vector3d robot;
    };
    std::vector<Point> pts;
    for (int y = 0; y < h; ++y) {
      const Eigen::Vector4f& st = state[size_t(y) * size_t(w) + size_t(x)];
      if (!p.confident(st)) continue;
      const Vector2d n = cam.normalized(x, y);
      const Vector3d pr = robot_from_camera * (Vector3d(n.x(), n.y(), 1.0) / double(st[0]));
      if (pr.z() < p.band_lo || pr.z() > p.band_hi) continue;
      pts.push_back({1.0 / st[0], st[0], st[1], pr});
    }
    if (static_cast<int>(pts.size()) < support) continue;
    std::vector<double> zs;
    for (const auto& q : pts) zs.push_back(q.z);
    std::nth_element(zs.begin(), zs.begin() + (support - 1), zs.end());
    const double limit = zs[size_t(support - 1)] * 1.25;  // ego_column_depth's kCluster
    double sw = 0, swr = 0;
    Vector3d swp = Vector3d::Zero();
    for (const auto& q : pts) {
      if (q.z > limit) continue;
      const double wt = 1.0 / std::max(q.var, 1e-20);
      sw += wt, swr += wt * q.rho, swp += wt * q.robot;
    }
    const Vector3d mp = swp / sw;
    out[size_t(x)] = Eigen::Vector4f(float(sw / swr), float(mp.x()), float(mp.y()), float(mp.z()));
  }
  return out;
}

}  // namespace mrnav::ego::ref
