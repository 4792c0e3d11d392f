#include "mrnav/ego/two_view.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <optional>
#include <random>

#include <Eigen/Cholesky>
#include <fmt/core.h>
#include <Eigen/Geometry>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/features2d.hpp>

#include "mrnav/core/error.hpp"
#include "mrnav/core/log.hpp"
#include "mrnav/core/stats.hpp"
#include "mrnav/ego/camera_model.hpp"

namespace mrnav::ego {

std::vector<std::string> TwoViewEstimate::flag_names() const {
  std::vector<std::string> n;
  if (flags & kTwoViewFewPoints) n.emplace_back("few_points");
  if (flags & kTwoViewNoInit) n.emplace_back("no_essential");
  if (flags & kTwoViewPureRotation) n.emplace_back("pure_rotation");
  if (flags & kTwoViewStill) n.emplace_back("standing_still");
  if (flags & kTwoViewPlanar) n.emplace_back("planar_scene");
  if (flags & kTwoViewNotConverged) n.emplace_back("not_converged");
  return n;
}

namespace {

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

// Two unit vectors spanning the tangent plane of the unit sphere at t.
Eigen::Matrix<double, 3, 2> tangent_basis(const Eigen::Vector3d& t) {
  const Eigen::Vector3d helper = std::abs(t.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  Eigen::Matrix<double, 3, 2> b;
  b.col(0) = t.cross(helper).normalized();
  b.col(1) = t.cross(b.col(0)).normalized();
  return b;
}

double sampson(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Matrix3d& e) {
  const Eigen::Vector3d ha(a.x(), a.y(), 1.0), hb(b.x(), b.y(), 1.0);
  const Eigen::Vector3d eb = e * hb, eta = e.transpose() * ha;
  const double d2 = eb.x() * eb.x() + eb.y() * eb.y() + eta.x() * eta.x() + eta.y() * eta.y();
  return d2 > 0 ? ha.dot(eb) / std::sqrt(d2) : 0.0;
}

// Robust scale of zero-mean residuals: 1.4826 x the median absolute value (the Gaussian's sigma).
// The median by selection, not a sort (stats::median's interpolation between the middle two): the
// refinement takes it every pass.
double mad_sigma(const Eigen::VectorXd& r) {
  std::vector<double> a(size_t(r.size()));
  for (Eigen::Index i = 0; i < r.size(); ++i) a[size_t(i)] = std::abs(r(i));
  if (a.empty()) return 0.0;
  const size_t mid = (a.size() - 1) / 2;
  std::nth_element(a.begin(), a.begin() + std::ptrdiff_t(mid), a.end());
  double m = a[mid];
  if (a.size() % 2 == 0) m = 0.5 * (m + *std::min_element(a.begin() + std::ptrdiff_t(mid) + 1, a.end()));
  return 1.4826 * m;
}

// Result of one robust fit: the state, its scale and the normal matrix of the last pass.
template <class State>
struct FitResult {
  State state;
  double sigma = 0;
  Eigen::MatrixXd normal;  // J^T W J at the solution
  Eigen::MatrixXd spread;  // sum (w r)^2 J^T J: the sandwich's meat (see covariance())
  double weight_share = 0;
  int iterations = 0;
  bool converged = false;
};

// Iteratively reweighted Levenberg-Marquardt on Cauchy weights: each pass takes the scale from the
// current residuals (MAD, floored), the weights from it, a numerical Jacobian (central differences, the
// residuals are cheap) and a damped Gauss-Newton step accepted only when it lowers the Cauchy cost at that
// scale. `residuals(state)` returns every residual; `retract(state, delta)` applies a step of P parameters.
// The sandwich (Huber) covariance of an M-estimate, H^-1 (sum (w r)^2 J^T J) H^-1: with no outliers it is
// sigma^2 H^-1, and down-weighted correspondences add what they do (tests/ego/test_two_view.cpp checks
// the errors against it).
template <class State>
Eigen::MatrixXd covariance(const FitResult<State>& f) {
  const Eigen::MatrixXd hinv = f.normal.ldlt().solve(Eigen::MatrixXd::Identity(f.normal.rows(), f.normal.cols()));
  return hinv * f.spread * hinv;
}

// Residuals and their Jacobian (rows: residuals, columns: the P parameters of a step) at a state.
struct Linearised {
  Eigen::VectorXd r;
  Eigen::MatrixXd j;
};

// Central differences of `residuals` through `retract` (for the models whose residuals are cheap and
// whose Jacobian nobody wrote down).
template <class State, class Residuals, class Retract>
auto numeric_linearisation(int params, const Residuals& residuals, const Retract& retract) {
  return [=](const State& state) {
    constexpr double kStep = 1e-6;
    Linearised l{residuals(state), {}};
    l.j.resize(l.r.size(), params);
    for (int k = 0; k < params; ++k) {
      Eigen::VectorXd d = Eigen::VectorXd::Zero(params);
      d(k) = kStep;
      const Eigen::VectorXd rp = residuals(retract(state, d));
      d(k) = -kStep;
      const Eigen::VectorXd rm = residuals(retract(state, d));
      l.j.col(k) = (rp - rm) / (2 * kStep);
    }
    return l;
  };
}

template <class State, class Residuals, class Linearise, class Retract>
FitResult<State> robust_fit(State state, const Residuals& residuals, const Linearise& linearise,
                            const Retract& retract, int iterations, double cauchy_c, double min_sigma) {
  FitResult<State> out;
  double lambda = 1e-4;
  auto cost = [&](const Eigen::VectorXd& r, double c) {
    double s = 0;
    for (Eigen::Index i = 0; i < r.size(); ++i) s += std::log1p((r(i) / c) * (r(i) / c));
    return s;
  };
  for (int it = 0; it < iterations; ++it) {
    out.iterations = it + 1;
    const auto [r, j] = linearise(state);
    const double sigma = std::max(mad_sigma(r), min_sigma);
    const double c = cauchy_c * sigma;
    Eigen::VectorXd w(r.size());
    for (Eigen::Index i = 0; i < r.size(); ++i) w(i) = 1.0 / (1.0 + (r(i) / c) * (r(i) / c));
    const Eigen::MatrixXd h = j.transpose() * w.asDiagonal() * j;
    const Eigen::VectorXd g = j.transpose() * (w.array() * r.array()).matrix();
    out.normal = h;
    out.spread = j.transpose() * (w.array() * r.array()).square().matrix().asDiagonal() * j;
    out.sigma = sigma;
    out.weight_share = w.sum() / double(std::max<Eigen::Index>(w.size(), 1));
    const double c0 = cost(r, c);
    bool accepted = false;
    Eigen::VectorXd delta;
    for (int tries = 0; tries < 8 && !accepted; ++tries) {
      Eigen::MatrixXd hd = h;
      hd.diagonal() *= 1.0 + lambda;
      delta = -hd.ldlt().solve(g);
      if (!delta.allFinite()) break;
      const State next = retract(state, delta);
      if (cost(residuals(next), c) <= c0) {
        state = next;
        accepted = true;
        lambda = std::max(lambda * 0.1, 1e-8);
      } else {
        lambda *= 10;
      }
    }
    spdlog::debug("two-view fit pass {}: sigma {:.4g} weight share {:.3f} |step| {:.3g} accepted {} lambda {:.2g}", it,
                  sigma, out.weight_share, delta.size() ? delta.norm() : 0.0, accepted, lambda);
    if (!accepted || delta.norm() < 1e-9) {
      out.converged = true;
      break;
    }
  }
  out.state = state;
  return out;
}

struct EssentialState {
  Eigen::Matrix3d r;  // R_AB
  Eigen::Vector3d t;  // unit t_AB
};

Eigen::VectorXd sampson_residuals(const Correspondences& c, const EssentialState& s) {
  const Eigen::Matrix3d e = skew(s.t) * s.r;
  Eigen::VectorXd out(Eigen::Index(c.size()));
  for (size_t i = 0; i < c.size(); ++i) out(Eigen::Index(i)) = sampson(c.a[i], c.b[i], e);
  return out;
}

// The Sampson residuals and their derivatives in the five step parameters of the essential retraction
// below (dw: R <- exp([dw]x) R, so dE/dw_k = [t]x [e_k]x R; d: t <- t + B d, so dE/dd_k = [B_k]x R).
// With n = a^T E b and D the sum of the four squared epipolar-line terms, r = n / sqrt(D) and
// dr = dn / sqrt(D) - n dD / (2 D^1.5). tests/ego/test_two_view.cpp checks it against central differences.
Linearised sampson_linearisation(const Correspondences& c, const EssentialState& s,
                                 const Eigen::Matrix<double, 3, 2>& tangent) {
  const Eigen::Matrix3d tx = skew(s.t), e = tx * s.r;
  std::array<Eigen::Matrix3d, 5> de;
  for (int k = 0; k < 3; ++k) de[size_t(k)] = tx * skew(Eigen::Vector3d::Unit(k)) * s.r;
  for (int k = 0; k < 2; ++k) de[size_t(3 + k)] = skew(tangent.col(k)) * s.r;
  Linearised l{Eigen::VectorXd(Eigen::Index(c.size())), Eigen::MatrixXd(Eigen::Index(c.size()), 5)};
  for (size_t i = 0; i < c.size(); ++i) {
    const Eigen::Vector3d ha(c.a[i].x(), c.a[i].y(), 1.0), hb(c.b[i].x(), c.b[i].y(), 1.0);
    const Eigen::Vector3d eb = e * hb, eta = e.transpose() * ha;
    const double n = ha.dot(eb);
    const double d = eb.x() * eb.x() + eb.y() * eb.y() + eta.x() * eta.x() + eta.y() * eta.y();
    const auto row = Eigen::Index(i);
    if (!(d > 0)) {
      l.r(row) = 0;
      l.j.row(row).setZero();
      continue;
    }
    const double sd = std::sqrt(d);
    l.r(row) = n / sd;
    for (size_t k = 0; k < 5; ++k) {
      const Eigen::Vector3d deb = de[k] * hb, deta = de[k].transpose() * ha;
      const double dn = ha.dot(deb);
      const double dd = 2 * (eb.x() * deb.x() + eb.y() * deb.y() + eta.x() * deta.x() + eta.y() * deta.y());
      l.j(row, Eigen::Index(k)) = dn / sd - n * dd / (2 * d * sd);
    }
  }
  return l;
}

// Transfer residuals of x_A ~ R x_B (two per correspondence).
Eigen::VectorXd rotation_residuals(const Correspondences& c, const Eigen::Matrix3d& r) {
  Eigen::VectorXd out(2 * Eigen::Index(c.size()));
  for (size_t i = 0; i < c.size(); ++i) {
    const Eigen::Vector3d p = r * Eigen::Vector3d(c.b[i].x(), c.b[i].y(), 1.0);
    out(2 * Eigen::Index(i)) = p.x() / p.z() - c.a[i].x();
    out(2 * Eigen::Index(i) + 1) = p.y() / p.z() - c.a[i].y();
  }
  return out;
}

std::vector<cv::Point2d> to_cv(const std::vector<Eigen::Vector2d>& v, const std::vector<size_t>& idx) {
  std::vector<cv::Point2d> out;
  out.reserve(idx.size());
  for (size_t i : idx) out.emplace_back(v[i].x(), v[i].y());
  return out;
}

// The five-point essential matrix (RANSAC or LMedS) and the cheirality check, on normalised points:
// x_A = R x_B + t with OpenCV's points1 = B, points2 = A.
std::optional<EssentialState> five_point(const std::vector<cv::Point2d>& pa, const std::vector<cv::Point2d>& pb,
                                         double threshold, double confidence, bool lmeds, int* inliers = nullptr) {
  if (pa.size() < 5) return std::nullopt;
  const cv::Mat k = cv::Mat::eye(3, 3, CV_64F);
  cv::Mat mask;
  const cv::Mat e = cv::findEssentialMat(pb, pa, k, lmeds ? cv::LMEDS : cv::RANSAC, confidence, threshold, mask);
  if (e.rows != 3 || e.cols != 3) return std::nullopt;
  cv::Mat r, t;
  const int good = cv::recoverPose(e, pb, pa, k, r, t, mask);
  if (inliers) *inliers = good;
  if (good < 5) return std::nullopt;
  EssentialState s;
  cv::cv2eigen(r, s.r);
  Eigen::Vector3d tv;
  cv::cv2eigen(t, tv);
  if (!(tv.norm() > 0) || !s.r.allFinite()) return std::nullopt;
  s.t = tv.normalized();
  return s;
}

// +1 when more of the correspondences (Cauchy-weighted by their Sampson error) triangulate in front of
// both cameras with t than with -t, else -1: x_A = R x_B + t, depths from l_A a = l_B R b + t.
double cheirality_sign(const Correspondences& c, const EssentialState& s, double scale) {
  const Eigen::Matrix3d e = skew(s.t) * s.r;
  double plus = 0, minus = 0;
  for (size_t i = 0; i < c.size(); ++i) {
    const Eigen::Vector3d a(c.a[i].x(), c.a[i].y(), 1.0), rb = s.r * Eigen::Vector3d(c.b[i].x(), c.b[i].y(), 1.0);
    Eigen::Matrix<double, 3, 2> m;
    m.col(0) = a, m.col(1) = -rb;
    const Eigen::Vector2d l = (m.transpose() * m).ldlt().solve(m.transpose() * s.t);
    const double r = sampson(c.a[i], c.b[i], e) / scale;
    const double w = 1.0 / (1.0 + r * r);
    if (l(0) > 0 && l(1) > 0) plus += w;
    if (l(0) < 0 && l(1) < 0) minus += w;  // the same point with -t
  }
  return plus >= minus ? 1.0 : -1.0;
}

}  // namespace

Motion retract_two_view(const Motion& m, const Eigen::Matrix<double, 5, 1>& step) {
  const Eigen::Vector3d t = m.translation.normalized();
  return {rotation_vector(rotation_from_vector(step.head<3>()) * m.rotation_matrix()),
          (t + tangent_basis(t) * step.tail<2>()).normalized()};
}

Eigen::MatrixXd sampson_jacobian(const Correspondences& c, const Motion& m) {
  const EssentialState s{m.rotation_matrix(), m.translation.normalized()};
  return sampson_linearisation(c, s, tangent_basis(s.t)).j;
}

double sampson_error(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Motion& m) {
  return sampson(a, b, skew(m.translation) * m.rotation_matrix());
}

std::vector<Eigen::Vector2d> undistort_points(std::span<const Eigen::Vector2d> pixels, const Intrinsics& k) {
  const CameraModel cam(k);
  std::vector<Eigen::Vector2d> out;
  out.reserve(pixels.size());
  for (const auto& p : pixels) {
    if (!cam.distorted()) {
      out.emplace_back((p.x() - k.cx) / k.fx, (p.y() - k.cy) / k.fy);
    } else {
      const auto n = cam.normalized(p.x(), p.y());
      out.push_back(n ? *n : Eigen::Vector2d(std::nan(""), std::nan("")));
    }
  }
  return out;
}

namespace {

// Bilinear sample of an image at (x, y) inside it.
double bilinear(const ImageF& img, double x, double y) {
  const int x0 = std::clamp(int(std::floor(x)), 0, img.width() - 2), y0 = std::clamp(int(std::floor(y)), 0, img.height() - 2);
  const double fx = x - x0, fy = y - y0;
  return (1 - fy) * ((1 - fx) * img(x0, y0) + fx * img(x0 + 1, y0)) + fy * ((1 - fx) * img(x0, y0 + 1) + fx * img(x0 + 1, y0 + 1));
}

}  // namespace

Correspondences flow_correspondences(const FlowField& flow, const Intrinsics& k, const TwoViewParams& p,
                                     const FlowField* backward) {
  const int step = std::max(p.grid_step, 1), border = std::max(p.border, 0);
  std::vector<Eigen::Vector2d> pa, pb;
  for (int y = border; y < flow.height() - border; y += step)
    for (int x = border; x < flow.width() - border; x += step) {
      const float u = flow.u(x, y), v = flow.v(x, y);
      if (!flow_known(u, v)) continue;
      const double bx = x + u, by = y + v;
      if (bx < 0 || by < 0 || bx > flow.width() - 1 || by > flow.height() - 1) continue;
      if (backward) {
        const double ub = bilinear(backward->u, bx, by), vb = bilinear(backward->v, bx, by);
        if (!flow_known(float(ub), float(vb)) || std::hypot(u + ub, v + vb) > p.fb_threshold_px) continue;
      }
      pa.emplace_back(x, y);
      pb.emplace_back(bx, by);
    }
  const auto na = undistort_points(pa, k), nb = undistort_points(pb, k);
  Correspondences c;
  for (size_t i = 0; i < na.size(); ++i)
    if (na[i].allFinite() && nb[i].allFinite()) c.a.push_back(na[i]), c.b.push_back(nb[i]);
  return c;
}

TwoViewEstimate estimate_two_view(const FlowField& flow, const Intrinsics& k, const TwoViewParams& p,
                                  const FlowField* backward) {
  return estimate_two_view(flow_correspondences(flow, k, p, backward), 0.5 * (k.fx + k.fy), p);
}

TwoViewEstimate estimate_two_view(const Correspondences& c, double focal, const TwoViewParams& p) {
  TwoViewEstimate est;
  est.points = int(c.size());
  if (est.points < std::max(p.min_points, 5)) {
    est.flags |= kTwoViewFewPoints;
    return est;
  }
  const double min_sigma = p.min_sigma_px / focal;

  // The rotation-only model, from the identity: what the flow is without translational parallax.
  const auto rot_retract = [](const Eigen::Matrix3d& r, const Eigen::VectorXd& d) -> Eigen::Matrix3d {
    return rotation_from_vector(d.head<3>()) * r;
  };
  const auto rot_residuals = [&](const Eigen::Matrix3d& r) { return rotation_residuals(c, r); };
  const auto rot = robust_fit<Eigen::Matrix3d>(
      Eigen::Matrix3d::Identity(), rot_residuals,
      numeric_linearisation<Eigen::Matrix3d>(3, rot_residuals, rot_retract), rot_retract, p.iterations, p.cauchy_c,
      min_sigma);
  // Its per-axis transfer error is comparable with the 1D Sampson error (the distance across the epipolar
  // line of a point with isotropic noise has the same sigma).
  est.rotation_only_px = rot.sigma * focal;

  // The initialiser on a random subset (the same subset every run: seeded).
  std::vector<size_t> idx(c.size());
  std::iota(idx.begin(), idx.end(), size_t{0});
  std::mt19937_64 rng(p.seed);
  if (int(idx.size()) > p.init_points) {
    std::shuffle(idx.begin(), idx.end(), rng);
    idx.resize(size_t(p.init_points));
  }
  const auto pa = to_cv(c.a, idx), pb = to_cv(c.b, idx);
  cv::setRNGSeed(int(p.seed & 0x7fffffff));
  const auto init = five_point(pa, pb, p.ransac_threshold_px / focal, p.ransac_confidence, p.lmeds);

  // Refinement from several starts: the five-point estimate, and the rotation-only rotation with the
  // translation along each camera axis and the diagonals between them. Forward motion with a narrow view
  // has local minima that trade a sideways translation against a rotation (the bas-relief ambiguity),
  // and RANSAC on a subset lands in them on real flow (`mrnav bench ego`); the Cauchy cost of the
  // refined start with the least median Sampson error wins.
  std::vector<EssentialState> starts;
  if (init) {
    est.initial.rotation = rotation_vector(init->r);
    est.initial.translation = init->t;
    starts.push_back(*init);
  }
  if (p.multi_start)
    for (const Eigen::Vector3d& t : {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, 1, 0),
                                     Eigen::Vector3d(1, 0, 1), Eigen::Vector3d(-1, 0, 1), Eigen::Vector3d(0, 1, 1),
                                     Eigen::Vector3d(0, -1, 1)})
      starts.push_back({rot.state, t.normalized()});
  const auto retract = [](const EssentialState& s, const Eigen::VectorXd& d) {
    EssentialState n;
    n.r = rotation_from_vector(d.head<3>()) * s.r;
    n.t = (s.t + tangent_basis(s.t) * d.tail<2>()).normalized();
    return n;
  };
  std::vector<FitResult<EssentialState>> fits;
  for (const auto& s0 : starts)
    fits.push_back(robust_fit<EssentialState>(
        s0, [&](const EssentialState& s) { return sampson_residuals(c, s); },
        [&](const EssentialState& s) { return sampson_linearisation(c, s, tangent_basis(s.t)); }, retract,
        p.iterations, p.cauchy_c, min_sigma));
  std::optional<FitResult<EssentialState>> ess;
  if (!fits.empty()) {
    // The least median of squares among the refined starts (their robust scale is the MAD).
    for (const auto& f : fits)
      if (!ess || f.sigma < ess->sigma) ess = f;
    // The sign of t: the one that puts more of the (weighted) points in front of both cameras.
    ess->state.t *= cheirality_sign(c, ess->state, p.cauchy_c * ess->sigma);
  }

  // The noise of the flow: the essential fit's scale, or (no essential matrix) the floor.
  const double noise = ess ? ess->sigma : min_sigma;
  est.sigma_px = noise * focal;
  const bool no_parallax = rot.sigma <= p.degenerate_ratio * noise;
  if (!ess && !no_parallax) {
    est.flags |= kTwoViewNoInit;
    return est;
  }

  // Standing still: the flow itself is within the noise (median |flow| against the Rayleigh median).
  std::vector<double> mag(c.size());
  for (size_t i = 0; i < c.size(); ++i) mag[i] = (c.a[i] - c.b[i]).norm();
  const double still_px = stats::median(mag) / 1.1774;

  if (ess) {
    est.motion.rotation = rotation_vector(ess->state.r);
    est.motion.translation = ess->state.t;
    est.iterations = ess->iterations;
    est.inlier_share = ess->weight_share;
    if (!ess->converged) est.flags |= kTwoViewNotConverged;
    est.covariance = covariance(*ess);
  }
  if (no_parallax) {
    est.flags |= kTwoViewPureRotation;
    if (still_px <= p.degenerate_ratio * noise) est.flags |= kTwoViewStill;
    est.motion.rotation = rotation_vector(rot.state);
    est.covariance.topLeftCorner<3, 3>() = covariance(rot);
    if (!ess) est.inlier_share = rot.weight_share, est.iterations = rot.iterations;
  }
  est.rotation_sigma_deg = rad2deg(std::sqrt(std::max(est.covariance.topLeftCorner<3, 3>().trace(), 0.0)));
  est.direction_sigma_deg = rad2deg(std::sqrt(std::max(est.covariance.bottomRightCorner<2, 2>().trace(), 0.0)));

  // A general homography on the same subset, its transfer error over every correspondence: a planar
  // scene (with translation) is one that it explains as well as the essential matrix.
  if (!no_parallax) {
    cv::Mat mask;
    const cv::Mat hm = cv::findHomography(pb, pa, cv::RANSAC, p.ransac_threshold_px / focal, mask, 2000,
                                          p.ransac_confidence);
    if (hm.rows == 3 && hm.cols == 3) {
      Eigen::Matrix3d he;
      cv::cv2eigen(hm, he);
      Eigen::VectorXd r(2 * Eigen::Index(c.size()));
      for (size_t i = 0; i < c.size(); ++i) {
        const Eigen::Vector3d q = he * Eigen::Vector3d(c.b[i].x(), c.b[i].y(), 1.0);
        r(2 * Eigen::Index(i)) = q.x() / q.z() - c.a[i].x();
        r(2 * Eigen::Index(i) + 1) = q.y() / q.z() - c.a[i].y();
      }
      est.homography_px = std::max(mad_sigma(r), min_sigma) * focal;
      if (est.homography_px <= p.degenerate_ratio * est.sigma_px) est.flags |= kTwoViewPlanar;
    }
  }
  return est;
}

Prewarp parse_prewarp(const std::string& name) {
  if (name == "none") return Prewarp::None;
  if (name == "rotation") return Prewarp::Rotation;
  if (name == "homography") return Prewarp::Homography;
  throw InputError(fmt::format("unknown pre-warp '{}' (expected none, rotation or homography)", name));
}

namespace {

// The pre-warp's map of a pixel of A to a pixel of B (empty: behind the camera). Pinhole: the pixel
// homography h itself. With lens distortion h is a homography of the undistorted rays, so the pixel is
// undistorted, mapped by K^-1 h K and distorted again; a pinhole h on distorted pixels would leave the
// difference of the two to the residual flow (DistortedRotationPrewarpGoesThroughTheLensModel in
// tests/ego/test_two_view.cpp).
class PrewarpMap {
 public:
  PrewarpMap(const Eigen::Matrix3d& h, const Intrinsics& k) : h_(h), cam_(k) {
    if (!cam_.distorted()) return;
    Eigen::Matrix3d km;
    km << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1;
    hn_ = km.inverse() * h * km;
    // The distortion polynomial folds back far outside the image: rays beyond the widest one of the
    // image's border (its corners and edge midpoints) are outside B.
    for (const double u : {0.0, 0.5 * (k.width - 1), double(k.width - 1)})
      for (const double v : {0.0, 0.5 * (k.height - 1), double(k.height - 1)})
        if (const auto n = cam_.normalized(u, v)) max_r2_ = std::max(max_r2_, n->squaredNorm());
  }
  std::optional<Eigen::Vector2d> operator()(double x, double y) const {
    if (!cam_.distorted()) {
      const Eigen::Vector3d q = h_ * Eigen::Vector3d(x, y, 1.0);
      if (!(q.z() > 0)) return std::nullopt;
      return Eigen::Vector2d(q.x() / q.z(), q.y() / q.z());
    }
    const auto n = cam_.normalized(x, y);
    if (!n) return std::nullopt;
    const Eigen::Vector3d q = hn_ * n->homogeneous();
    if (!(q.z() > 0)) return std::nullopt;
    const Eigen::Vector2d nb = q.head<2>() / q.z();
    if (nb.squaredNorm() > max_r2_) return std::nullopt;
    return cam_.pixel(nb);
  }

 private:
  Eigen::Matrix3d h_, hn_;
  CameraModel cam_;
  double max_r2_ = 0;
};

}  // namespace

ImageF warp_homography(const ImageF& b, const Eigen::Matrix3d& h, const ImageF& fill, const Intrinsics& k) {
  const PrewarpMap map(h, k);
  ImageF out(fill.width(), fill.height());
  for (int y = 0; y < out.height(); ++y)
    for (int x = 0; x < out.width(); ++x) {
      const auto q = map(x, y);
      const bool inside = q && q->x() >= 0 && q->y() >= 0 && q->x() <= b.width() - 1 && q->y() <= b.height() - 1;
      out(x, y) = inside ? float(bilinear(b, q->x(), q->y())) : fill(x, y);
    }
  return out;
}

FlowField compose_prewarp(const FlowField& residual, const Eigen::Matrix3d& h, int width_b, int height_b,
                          const Intrinsics& k) {
  constexpr float kUnknown = 1e10f;  // the .flo convention (flow_known)
  const PrewarpMap map(h, k);
  FlowField out(residual.width(), residual.height(), kUnknown);
  for (int y = 0; y < out.height(); ++y)
    for (int x = 0; x < out.width(); ++x) {
      const float u = residual.u(x, y), v = residual.v(x, y);
      if (!flow_known(u, v)) continue;
      const auto q = map(x + u, y + v);
      if (!q || q->x() < 0 || q->y() < 0 || q->x() > width_b - 1 || q->y() > height_b - 1) continue;
      out.u(x, y) = float(q->x() - x);
      out.v(x, y) = float(q->y() - y);
    }
  return out;
}

Eigen::Matrix3d prewarp_homography(Prewarp kind, const TwoViewEstimate& e, const Correspondences& c,
                                   const Intrinsics& k) {
  Eigen::Matrix3d km;
  km << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1;
  Eigen::Matrix3d hn = Eigen::Matrix3d::Identity();  // normalised A -> normalised B
  if (kind == Prewarp::Rotation && e.ok()) hn = e.motion.rotation_matrix().transpose();
  if (kind == Prewarp::Homography && c.size() >= 8) {
    std::vector<size_t> idx(c.size());
    std::iota(idx.begin(), idx.end(), size_t{0});
    cv::setRNGSeed(1);
    const cv::Mat hm = cv::findHomography(to_cv(c.a, idx), to_cv(c.b, idx), cv::RANSAC, 1.0 / (0.5 * (k.fx + k.fy)));
    if (hm.rows == 3 && hm.cols == 3) cv::cv2eigen(hm, hn);
  }
  if (!hn.allFinite()) hn.setIdentity();
  return km * hn * km.inverse();
}

TwoViewFlows two_view_flows(const ImageF& a, const ImageF& b, const Intrinsics& k, const TwoViewParams& p,
                            const FlowFunction& flow, FlowField forward, FlowField backward) {
  TwoViewFlows out{std::move(forward), std::move(backward)};
  if (p.prewarp == Prewarp::None) return out;
  for (int pass = 0; pass < p.prewarp_passes; ++pass) {
    const Correspondences c = flow_correspondences(out.forward, k, p, &out.backward);
    const TwoViewEstimate e = estimate_two_view(c, 0.5 * (k.fx + k.fy), p);
    const Eigen::Matrix3d h = prewarp_homography(p.prewarp, e, c, k), hinv = h.inverse();
    out.forward = compose_prewarp(flow(a, warp_homography(b, h, a, k)), h, b.width(), b.height(), k);
    out.backward = compose_prewarp(flow(b, warp_homography(a, hinv, b, k)), hinv, a.width(), a.height(), k);
    out.homography = h;
    out.flow_runs += 2;
  }
  return out;
}

OrbTwoView orb_two_view(const ImageU8& a, const ImageU8& b, const Intrinsics& k, int n_features,
                        double threshold_px) {
  OrbTwoView out;
  const cv::Mat ma(a.height(), a.width(), CV_8U, const_cast<uint8_t*>(a.data()));
  const cv::Mat mb(b.height(), b.width(), CV_8U, const_cast<uint8_t*>(b.data()));
  auto orb = cv::ORB::create(n_features);
  std::vector<cv::KeyPoint> ka, kb;
  cv::Mat da, db;
  orb->detectAndCompute(ma, cv::noArray(), ka, da);
  orb->detectAndCompute(mb, cv::noArray(), kb, db);
  if (da.empty() || db.empty()) return out;
  cv::BFMatcher matcher(cv::NORM_HAMMING, true);
  std::vector<cv::DMatch> matches;
  matcher.match(da, db, matches);
  out.matches = int(matches.size());
  std::vector<Eigen::Vector2d> xa, xb;
  for (const auto& m : matches) {
    xa.emplace_back(ka[size_t(m.queryIdx)].pt.x, ka[size_t(m.queryIdx)].pt.y);
    xb.emplace_back(kb[size_t(m.trainIdx)].pt.x, kb[size_t(m.trainIdx)].pt.y);
  }
  const auto na = undistort_points(xa, k), nb = undistort_points(xb, k);
  std::vector<cv::Point2d> pa, pb;
  for (size_t i = 0; i < na.size(); ++i)
    if (na[i].allFinite() && nb[i].allFinite()) pa.emplace_back(na[i].x(), na[i].y()), pb.emplace_back(nb[i].x(), nb[i].y());
  cv::setRNGSeed(1);
  const auto s = five_point(pa, pb, threshold_px / (0.5 * (k.fx + k.fy)), 0.999, false, &out.inliers);
  if (!s) return out;
  out.motion.rotation = rotation_vector(s->r);
  out.motion.translation = s->t;
  out.ok = true;
  return out;
}

}  // namespace mrnav::ego
