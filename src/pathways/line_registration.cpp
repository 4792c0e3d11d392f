#include "mrnav/pathways/line_registration.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

#include "mrnav/pathways/line_pathway.hpp"

namespace mrnav::pathways {

using nav::EndDepths;

namespace {

constexpr float kNoDepth = std::numeric_limits<float>::quiet_NaN();
constexpr double kNearZ = 0.1;      // m: goal points nearer the current camera than this are clipped away
constexpr double kFloorSnapM = 0.05;  // depth-lifted ends this close to the floor are put on it exactly
constexpr int kBins = 12;           // search: direction bins of the distance transforms (30 degrees)
constexpr int kDtShift = 1;         // search: distance transforms at half resolution
constexpr double kSampleStepPx = 4.0;
constexpr int kMaxSamples = 24;

float depth_at(const ImageF& d, double x, double y) {
  const long u = std::lround(x), v = std::lround(y);
  if (u < 0 || v < 0 || u >= d.width() || v >= d.height()) return kNoDepth;
  const float z = d(int(u), int(v));
  return std::isfinite(z) && z > 0.0f ? z : kNoDepth;
}

// Liang-Barsky: clips p -> q to [0, xmax] x [0, ymax]; false when nothing is left.
bool clip_to_image(Eigen::Vector2d& p, Eigen::Vector2d& q, double xmax, double ymax) {
  const Eigen::Vector2d d = q - p;
  double t0 = 0.0, t1 = 1.0;
  const double pk[4] = {-d.x(), d.x(), -d.y(), d.y()};
  const double qk[4] = {p.x(), xmax - p.x(), p.y(), ymax - p.y()};
  for (int i = 0; i < 4; ++i) {
    if (pk[i] == 0.0) {
      if (qk[i] < 0.0) return false;
      continue;
    }
    const double t = qk[i] / pk[i];
    if (pk[i] < 0.0) t0 = std::max(t0, t);
    else t1 = std::min(t1, t);
    if (t0 > t1) return false;
  }
  const Eigen::Vector2d a = p + t0 * d, b = p + t1 * d;
  p = a, q = b;
  return true;
}

double log_von_mises_norm(double kappa) {
  // log(2 pi I0(kappa) e^-kappa), asymptotic beyond where the exact value loses nothing to it.
  if (kappa > 50.0) return std::log(2.0 * kPi) - 0.5 * std::log(2.0 * kPi * kappa) + std::log1p(1.0 / (8.0 * kappa));
  return std::log(2.0 * kPi * std::cyl_bessel_i(0.0, kappa)) - kappa;
}

int direction_bin(double dir) {
  const double f = (dir + kPi) / (2.0 * kPi) * kBins;
  return std::clamp(int(std::lround(f)) % kBins, 0, kBins - 1);
}
double bin_centre(int b) { return -kPi + 2.0 * kPi * b / kBins; }

}  // namespace

std::vector<EndDepths> line_end_depths(std::span<const match::Line> lines, const ImageF& depth, int width,
                                       int height) {
  std::vector<EndDepths> out(lines.size(), EndDepths{kNoDepth, kNoDepth});
  if (depth.empty()) return out;
  const double sx = width > 0 ? double(depth.width()) / width : 1.0, sy = height > 0 ? double(depth.height()) / height : 1.0;
  // Depth at a point of the lines' image: the nearest depth pixel (centres scaled as Intrinsics::scaled).
  auto depth_of = [&](double x, double y) { return depth_at(depth, (x + 0.5) * sx - 0.5, (y + 0.5) * sy - 0.5); };
  constexpr double kAt[5] = {0.15, 0.325, 0.5, 0.675, 0.85};
  for (size_t i = 0; i < lines.size(); ++i) {
    const match::Line& l = lines[i];
    const Eigen::Vector2d a(l.x1, l.y1), b(l.x2, l.y2);
    const double len = (b - a).norm();
    if (len < 1e-6) continue;
    const Eigen::Vector2d u = (b - a) / len, n(-u.y(), u.x());
    double ts[5], inv[5];
    int m = 0;
    for (double t : kAt) {
      const Eigen::Vector2d x = a + t * (b - a);
      // The nearer side: the smallest depth read 2 and 3 pixels to either side.
      float z = kNoDepth;
      for (double off : {2.0, 3.0, -2.0, -3.0}) {
        const float zi = depth_of(x.x() + off * n.x(), x.y() + off * n.y());
        if (std::isfinite(zi) && !(zi >= z)) z = zi;
      }
      if (!std::isfinite(z)) continue;
      ts[m] = t, inv[m] = 1.0 / z;
      ++m;
    }
    if (m < 3) continue;
    // 1/z = alpha + beta t by least squares.
    double st = 0, si = 0, stt = 0, sti = 0;
    for (int j = 0; j < m; ++j) st += ts[j], si += inv[j], stt += ts[j] * ts[j], sti += ts[j] * inv[j];
    const double det = m * stt - st * st;
    if (det < 1e-9) continue;
    const double beta = (m * sti - st * si) / det, alpha = (si - beta * st) / m;
    bool ok = alpha > 0.0 && alpha + beta > 0.0;
    for (int j = 0; j < m && ok; ++j) {
      const double fit = alpha + beta * ts[j];
      ok = fit > 0.0 && std::abs(1.0 / fit - 1.0 / inv[j]) <= 0.1 / inv[j];
    }
    if (ok) out[i] = {float(1.0 / alpha), float(1.0 / (alpha + beta))};
  }
  return out;
}

std::vector<Line3> lift_goal_lines(std::span<const match::Line> lines, std::span<const EndDepths> depths,
                                   const Intrinsics& k, const CameraMount& mount, const LineRegParams& p) {
  std::vector<Line3> out;
  const Eigen::Isometry3d rc = mount.robot_from_camera();
  for (size_t i = 0; i < lines.size(); ++i) {
    const match::Line& l = lines[i];
    const auto fa = floor_point(l.x1, l.y1, k, mount, p.floor_range_m);
    const auto fb = floor_point(l.x2, l.y2, k, mount, p.floor_range_m);
    Line3 q;
    q.line = int(i);
    bool have = false;
    if (i < depths.size() && std::isfinite(depths[i][0]) && std::isfinite(depths[i][1])) {
      q.a = rc * (k.ray(l.x1, l.y1) * double(depths[i][0]));
      q.b = rc * (k.ray(l.x2, l.y2) * double(depths[i][1]));
      have = true;
      // A line on the floor is known better from the floor plane than from the sensor's depth.
      if (fa && fb && std::abs(q.a.z()) < kFloorSnapM && std::abs(q.b.z()) < kFloorSnapM) {
        q.a = Eigen::Vector3d(fa->x(), fa->y(), 0.0);
        q.b = Eigen::Vector3d(fb->x(), fb->y(), 0.0);
      }
    } else if (fa && fb) {
      q.a = Eigen::Vector3d(fa->x(), fa->y(), 0.0);
      q.b = Eigen::Vector3d(fb->x(), fb->y(), 0.0);
      have = true;
    }
    if (have && (q.b - q.a).norm() > 1e-3) out.push_back(q);
  }
  return out;
}

// ---------------------------------------------------------------------------------------------------

struct LineRegistrar::Work {
  // A goal line projected at the current pose estimate.
  struct Target {
    int goal = -1;             // index into goal_
    Eigen::Vector2d vp, vq;    // visible part (in front of the camera, inside the image)
    Eigen::Vector2d u;         // unit direction p -> q
    double length = 0.0;       // visible length
    double dir = 0.0;          // direction of u
    // The image line n . x = c at the pose and at the three perturbed poses of the Jacobian.
    Eigen::Vector2d n[4];
    double c[4] = {0, 0, 0, 0};
    double covered = 0.0;      // matched measurement length along it
  };
  struct Measurement {
    Eigen::Vector2d a, b;
    double length = 0.0, dir = 0.0;
    double kappa = 0.0, log_vm_norm = 0.0;
    double weight = 1.0;  // n_r in the M-step
  };
  struct Assoc {
    int r = 0, t = 0;
    double w = 0.0;
  };
  struct Candidate {
    double score = 0.0;
    Pose2 pose;
  };
  struct Projection {
    Eigen::Matrix3d a;
    Eigen::Vector3d b;
  };

  std::vector<Target> targets;
  std::vector<Measurement> meas;
  std::vector<Assoc> assoc;
  std::vector<Candidate> candidates, seeds;
  std::vector<LineRegFit> fits;
  std::vector<int> search_lines;  // the longest goal lines (indices into goal_)
  // Search: one distance transform per direction bin at reduced resolution.
  int dt_w = 0, dt_h = 0;
  cv::Mat mask, dist;
  std::vector<cv::Mat> dt;
  Eigen::Matrix3d rcr;  // camera from robot
  Eigen::Vector3d tcr;
};

LineRegistrar::LineRegistrar(std::vector<Line3> goal, const Intrinsics& k, const CameraMount& mount,
                             const LineRegParams& p)
    : goal_(std::move(goal)), k_(k), mount_(mount), p_(p), impl_(std::make_unique<Work>()) {
  const Eigen::Isometry3d cr = mount.robot_from_camera().inverse();
  impl_->rcr = cr.linear();
  impl_->tcr = cr.translation();
  std::vector<std::pair<double, int>> by_length;
  for (size_t i = 0; i < goal_.size(); ++i) by_length.emplace_back(-(goal_[i].b - goal_[i].a).norm(), int(i));
  std::sort(by_length.begin(), by_length.end());
  for (size_t i = 0; i < by_length.size() && int(i) < p_.search_targets; ++i) impl_->search_lines.push_back(by_length[i].second);
  impl_->targets.reserve(goal_.size());
  impl_->dt.resize(kBins);
}

LineRegistrar::~LineRegistrar() = default;
LineRegistrar::LineRegistrar(LineRegistrar&&) noexcept = default;
LineRegistrar& LineRegistrar::operator=(LineRegistrar&&) noexcept = default;

namespace {

struct Geometry {
  const Intrinsics& k;
  const Eigen::Matrix3d& rcr;
  const Eigen::Vector3d& tcr;

  // p_camera = a p_goal + b for the goal at pose g in the robot frame.
  void projection(const Pose2& g, Eigen::Matrix3d& a, Eigen::Vector3d& b) const {
    const double c = std::cos(g.theta), s = std::sin(g.theta);
    Eigen::Matrix3d rz;
    rz << c, -s, 0, s, c, 0, 0, 0, 1;
    a = rcr * rz;
    b = rcr * Eigen::Vector3d(g.x, g.y, 0.0) + tcr;
  }
  // The near-clipped image of a goal line; false when it lies behind the camera.
  bool project(const Eigen::Matrix3d& a, const Eigen::Vector3d& b, const Line3& l, Eigen::Vector2d& p,
               Eigen::Vector2d& q) const {
    Eigen::Vector3d pa = a * l.a + b, pb = a * l.b + b;
    if (pa.z() < kNearZ && pb.z() < kNearZ) return false;
    if (pa.z() < kNearZ) pa = pb + (pa - pb) * ((pb.z() - kNearZ) / (pb.z() - pa.z()));
    else if (pb.z() < kNearZ) pb = pa + (pb - pa) * ((pa.z() - kNearZ) / (pa.z() - pb.z()));
    p = k.project(pa), q = k.project(pb);
    return true;
  }
  // The image line n . x = c of a goal line; false when degenerate or behind.
  bool line(const Eigen::Matrix3d& a, const Eigen::Vector3d& b, const Line3& l, Eigen::Vector2d& n, double& c) const {
    Eigen::Vector2d p, q;
    if (!project(a, b, l, p, q)) return false;
    const Eigen::Vector2d d = q - p;
    const double len = d.norm();
    if (!(len > 1e-9)) return false;
    n = Eigen::Vector2d(-d.y(), d.x()) / len;
    c = n.dot(p);
    return true;
  }
};

}  // namespace

std::optional<LineRegFit> LineRegistrar::register_from(std::span<const match::Line> current, const Pose2& start) {
  Work& w = *impl_;
  const Geometry geo{k_, w.rcr, w.tcr};
  const double xmax = k_.width - 1.0, ymax = k_.height - 1.0;

  w.meas.clear();
  for (const match::Line& l : current) {
    Work::Measurement m;
    m.a = Eigen::Vector2d(l.x1, l.y1), m.b = Eigen::Vector2d(l.x2, l.y2);
    m.length = (m.b - m.a).norm();
    if (m.length < 1e-6) continue;
    m.dir = std::atan2(m.b.y() - m.a.y(), m.b.x() - m.a.x());
    const double sa = std::hypot(deg2rad(p_.angle_sigma_deg), 1.5 / m.length);
    m.kappa = 1.0 / (sa * sa);
    m.log_vm_norm = log_von_mises_norm(m.kappa);
    m.weight = std::clamp(m.length / 10.0, 1.0, 10.0);
    w.meas.push_back(m);
  }
  if (w.meas.size() < 3) return std::nullopt;

  // Targets: the goal lines visible from pose g, with their image lines at g and at the Jacobian's
  // perturbed poses.
  constexpr double kH[3] = {1e-4, 1e-4, 1e-5};
  auto build_targets = [&](const Pose2& g) {
    w.targets.clear();
    Eigen::Matrix3d a[4];
    Eigen::Vector3d b[4];
    geo.projection(g, a[0], b[0]);
    geo.projection(Pose2{g.x + kH[0], g.y, g.theta}, a[1], b[1]);
    geo.projection(Pose2{g.x, g.y + kH[1], g.theta}, a[2], b[2]);
    geo.projection(Pose2{g.x, g.y, g.theta + kH[2]}, a[3], b[3]);
    for (size_t i = 0; i < goal_.size(); ++i) {
      Eigen::Vector2d p, q;
      if (!geo.project(a[0], b[0], goal_[i], p, q) || !clip_to_image(p, q, xmax, ymax)) continue;
      const double len = (q - p).norm();
      if (len < p_.min_length_px) continue;
      Work::Target t;
      t.goal = int(i);
      t.vp = p, t.vq = q;
      t.u = (q - p) / len;
      t.length = len;
      t.dir = std::atan2(t.u.y(), t.u.x());
      bool ok = true;
      for (int j = 0; j < 4 && ok; ++j) ok = geo.line(a[j], b[j], goal_[i], t.n[j], t.c[j]);
      if (ok) w.targets.push_back(t);
    }
  };

  const double log_p0 = -std::log(double(k_.width) * k_.height * 2.0 * kPi);
  // E-step at noise sigma: association weights; returns the score (log-likelihood ratio to clutter).
  auto e_step = [&](double sigma) {
    w.assoc.clear();
    if (w.targets.empty()) return 0.0;
    const double pi0 = p_.clutter, pim = (1.0 - pi0) / double(w.targets.size());
    const double sigma_e = 2.0 * sigma + 2.0;
    const double gate = 25.0 * sigma * sigma;
    const double log_norm = -std::log(std::sqrt(2.0 * kPi) * sigma);
    double score = 0.0;
    for (size_t r = 0; r < w.meas.size(); ++r) {
      const Work::Measurement& m = w.meas[r];
      const size_t first = w.assoc.size();
      double sum = 0.0;
      for (size_t ti = 0; ti < w.targets.size(); ++ti) {
        const Work::Target& t = w.targets[ti];
        const double cd = std::cos(m.dir - t.dir);
        if (cd < 0.5) continue;
        const double d1 = t.n[0].dot(m.a) - t.c[0], d2 = t.n[0].dot(m.b) - t.c[0];
        const double dd = (d1 * d1 + d1 * d2 + d2 * d2) / 3.0;
        if (dd > gate) continue;
        const double t1 = t.u.dot(m.a - t.vp), t2 = t.u.dot(m.b - t.vp);
        const double e = std::max(0.0, -std::min(t1, t2)) + std::max(0.0, std::max(t1, t2) - t.length);
        const double log_p = -std::log(t.length + 2.0 * sigma_e) + log_norm - 0.5 * dd / (sigma * sigma) +
                             m.kappa * (cd - 1.0) - m.log_vm_norm - 0.5 * (e / sigma_e) * (e / sigma_e);
        const double ratio = pim * std::exp(log_p - log_p0) / pi0;
        if (ratio < 1e-6) continue;
        w.assoc.push_back({int(r), int(ti), ratio});
        sum += ratio;
      }
      for (size_t j = first; j < w.assoc.size(); ++j) w.assoc[j].w /= 1.0 + sum;
      score += std::log1p(sum);
    }
    return score;
  };

  // M-step objective (the weighted squared distances at pose g's lines, plus the prior) and one damped
  // Gauss-Newton step. The associations index targets built at the current pose.
  const Eigen::Vector3d prior_inv_var(1.0 / (p_.prior_m * p_.prior_m), 1.0 / (p_.prior_m * p_.prior_m),
                                      1.0 / (deg2rad(p_.prior_deg) * deg2rad(p_.prior_deg)));
  auto prior_delta = [&](const Pose2& g) {
    return Eigen::Vector3d(g.x - start.x, g.y - start.y, wrap_angle(g.theta - start.theta));
  };
  auto objective = [&](const Pose2& g, double sigma) {
    Eigen::Matrix3d a;
    Eigen::Vector3d b;
    geo.projection(g, a, b);
    double cost = 0.0;
    int last_t = -1;
    Eigen::Vector2d n;
    double c = 0.0;
    bool ok = false;
    for (const Work::Assoc& as : w.assoc) {
      if (as.t != last_t) {
        ok = geo.line(a, b, goal_[size_t(w.targets[size_t(as.t)].goal)], n, c);
        last_t = as.t;
      }
      if (!ok) return std::numeric_limits<double>::infinity();
      const Work::Measurement& m = w.meas[size_t(as.r)];
      const double d1 = n.dot(m.a) - c, d2 = n.dot(m.b) - c;
      cost += as.w * m.weight * (d1 * d1 + d1 * d2 + d2 * d2) / 3.0 / (2.0 * sigma * sigma);
    }
    const Eigen::Vector3d d = prior_delta(g);
    return cost + 0.5 * d.dot(prior_inv_var.cwiseProduct(d));
  };
  auto m_step = [&](Pose2& g, double sigma) {
    Eigen::Matrix3d h = prior_inv_var.asDiagonal();
    const Eigen::Vector3d d0 = prior_delta(g);
    Eigen::Vector3d grad = prior_inv_var.cwiseProduct(d0);
    const double s2 = 1.0 / (sigma * sigma);
    for (const Work::Assoc& as : w.assoc) {
      const Work::Target& t = w.targets[size_t(as.t)];
      const Work::Measurement& m = w.meas[size_t(as.r)];
      // D^2 = ((d1 + d2) / 2)^2 + (d1 - d2)^2 / 12: two residuals.
      Eigen::Vector2d r[4];
      for (int j = 0; j < 4; ++j) {
        const double d1 = t.n[j].dot(m.a) - t.c[j], d2 = t.n[j].dot(m.b) - t.c[j];
        r[j] = Eigen::Vector2d(0.5 * (d1 + d2), (d1 - d2) / std::sqrt(12.0));
      }
      Eigen::Matrix<double, 2, 3> jac;
      for (int j = 0; j < 3; ++j) jac.col(j) = (r[j + 1] - r[0]) / kH[j];
      const double wt = as.w * m.weight * s2;
      h += wt * jac.transpose() * jac;
      grad += wt * jac.transpose() * r[0];
    }
    Eigen::Vector3d step = -h.ldlt().solve(grad);
    if (!step.allFinite()) return;
    // At most 0.5 m and 5 degrees per step (EM is local).
    const double scale = std::max({1.0, step.head<2>().norm() / 0.5, std::abs(step.z()) / deg2rad(5.0)});
    step /= scale;
    const double before = objective(g, sigma);
    for (int tries = 0; tries < 4; ++tries, step *= 0.5) {
      const Pose2 next{g.x + step.x(), g.y + step.y(), wrap_angle(g.theta + step.z())};
      if (objective(next, sigma) <= before) {
        g = next;
        return;
      }
    }
  };

  Pose2 g = start;
  const int n_anneal = std::max(1, (2 * p_.iterations) / 3);
  const double anneal = std::pow(p_.sigma_min_px / p_.sigma0_px, 1.0 / n_anneal);
  int it = 0;
  for (; it < p_.iterations; ++it) {
    const double sigma = std::max(p_.sigma_min_px, p_.sigma0_px * std::pow(anneal, it));
    build_targets(g);
    if (w.targets.size() < 3) return std::nullopt;
    e_step(sigma);
    if (w.assoc.empty()) return std::nullopt;
    const Pose2 before = g;
    m_step(g, sigma);
    if (sigma <= p_.sigma_min_px && std::hypot(g.x - before.x, g.y - before.y) < 1e-4 &&
        std::abs(wrap_angle(g.theta - before.theta)) < 1e-5)
      break;
  }

  // The fit's statistics at the final pose and the smallest noise.
  build_targets(g);
  if (w.targets.size() < 3) return std::nullopt;
  LineRegFit f;
  f.goal_in_robot = g;
  f.iterations = it;
  f.score = e_step(p_.sigma_min_px);
  f.visible = int(w.targets.size());
  double sq = 0.0, total = 0.0;
  int pairs = 0;
  for (Work::Target& t : w.targets) t.covered = 0.0;
  for (const Work::Assoc& as : w.assoc) {
    if (as.w < 0.5) continue;
    Work::Target& t = w.targets[size_t(as.t)];
    const Work::Measurement& m = w.meas[size_t(as.r)];
    const double d1 = t.n[0].dot(m.a) - t.c[0], d2 = t.n[0].dot(m.b) - t.c[0];
    sq += (d1 * d1 + d1 * d2 + d2 * d2) / 3.0;
    ++pairs;
    const double t1 = std::clamp(t.u.dot(m.a - t.vp), 0.0, t.length), t2 = std::clamp(t.u.dot(m.b - t.vp), 0.0, t.length);
    t.covered += std::abs(t2 - t1);
  }
  double covered = 0.0;
  for (const Work::Target& t : w.targets) {
    total += t.length;
    covered += std::min(t.length, t.covered);
    f.matched += t.covered > 0.0;
  }
  if (f.matched < 3) return std::nullopt;
  f.rms_px = pairs ? std::sqrt(sq / pairs) : 0.0;
  f.coverage = total > 0.0 ? covered / total : 0.0;
  f.confidence = f.coverage;
  return f;
}

void LineRegistrar::prepare_chamfer(std::span<const match::Line> current) {
  Work& w = *impl_;
  w.dt_w = (k_.width + (1 << kDtShift) - 1) >> kDtShift;
  w.dt_h = (k_.height + (1 << kDtShift) - 1) >> kDtShift;
  const double s = 1.0 / (1 << kDtShift);
  for (int bin = 0; bin < kBins; ++bin) {
    w.mask.create(w.dt_h, w.dt_w, CV_8UC1);
    w.mask.setTo(255);
    const double centre = bin_centre(bin);
    for (const match::Line& l : current) {
      // A line counts for every bin whose centre lies within one bin width of its direction.
      if (std::cos(l.direction() - centre) < std::cos(2.0 * kPi / kBins)) continue;
      cv::line(w.mask, cv::Point(int(std::lround(l.x1 * s)), int(std::lround(l.y1 * s))),
               cv::Point(int(std::lround(l.x2 * s)), int(std::lround(l.y2 * s))), cv::Scalar(0), 1, cv::LINE_8);
    }
    cv::distanceTransform(w.mask, w.dt[size_t(bin)], cv::DIST_L2, cv::DIST_MASK_3, CV_32F);
  }
}

double LineRegistrar::chamfer_score(const Pose2& g, double tau_px) const {
  const Work& w = *impl_;
  const Geometry geo{k_, w.rcr, w.tcr};
  Eigen::Matrix3d a;
  Eigen::Vector3d b;
  geo.projection(g, a, b);
  const double xmax = k_.width - 1.0, ymax = k_.height - 1.0;
  const double s = 1.0 / (1 << kDtShift), to_px = double(1 << kDtShift);
  const double tau = tau_px > 0.0 ? tau_px : p_.chamfer_px;
  double score = 0.0;
  for (int i : w.search_lines) {
    Eigen::Vector2d p, q;
    if (!geo.project(a, b, goal_[size_t(i)], p, q) || !clip_to_image(p, q, xmax, ymax)) continue;
    const double len = (q - p).norm();
    if (len < p_.min_length_px) continue;
    const cv::Mat& dt = w.dt[size_t(direction_bin(std::atan2(q.y() - p.y(), q.x() - p.x())))];
    const int n = std::clamp(int(len / kSampleStepPx), 2, kMaxSamples);
    double sum = 0.0;
    for (int j = 0; j < n; ++j) {
      const Eigen::Vector2d x = p + (q - p) * ((j + 0.5) / n);
      const int u = std::min(int(x.x() * s + 0.5), w.dt_w - 1), v = std::min(int(x.y() * s + 0.5), w.dt_h - 1);
      const double d = to_px * dt.at<float>(v, u);
      sum += std::max(0.0, 1.0 - d / tau) - p_.chamfer_miss;
    }
    score += sum * len / n;
  }
  return score;
}

std::optional<LineRegFit> LineRegistrar::search(std::span<const match::Line> current) {
  Work& w = *impl_;
  if (current.size() < 3 || w.search_lines.empty()) return std::nullopt;
  prepare_chamfer(current);
  auto apart = [&](const Pose2& a, const Pose2& b) {
    return std::hypot(a.x - b.x, a.y - b.y) > p_.rival_m || std::abs(wrap_angle(a.theta - b.theta)) > deg2rad(p_.rival_deg);
  };
  // The best n candidates that lie apart from each other, into `out`.
  auto distinct_best = [&](std::vector<Work::Candidate>& from, size_t n, std::vector<Work::Candidate>& out) {
    std::sort(from.begin(), from.end(), [](const Work::Candidate& a, const Work::Candidate& b) { return a.score > b.score; });
    out.clear();
    for (const Work::Candidate& c : from) {
      if (out.size() >= n) break;
      bool far = true;
      for (const Work::Candidate& o : out) far = far && apart(c.pose, o.pose);
      if (far) out.push_back(c);
    }
  };
  // Coarse: twice the steps with twice the chamfer distance (the wider basin covers the cells between).
  const double dx = 2.0 * p_.search_x_step, dy = 2.0 * p_.search_y_step, dth = 2.0 * p_.search_theta_step_deg;
  w.candidates.clear();
  for (double x = p_.search_x_min; x <= p_.search_x_max + 1e-9; x += dx)
    for (double y = -p_.search_y; y <= p_.search_y + 1e-9; y += dy)
      for (double th = -p_.search_theta_deg; th <= p_.search_theta_deg + 1e-9; th += dth) {
        const Pose2 g{x, y, deg2rad(th)};
        const double sc = chamfer_score(g, 2.0 * p_.chamfer_px);
        if (sc > 0.0) w.candidates.push_back({sc, g});
      }
  distinct_best(w.candidates, size_t(2 * p_.seeds), w.seeds);
  // Fine: the fine grid's cells around each coarse maximum.
  w.candidates.clear();
  for (const Work::Candidate& c : w.seeds)
    for (int ix = -1; ix <= 1; ++ix)
      for (int iy = -1; iy <= 1; ++iy)
        for (int it = -1; it <= 1; ++it) {
          const Pose2 g{c.pose.x + ix * p_.search_x_step, c.pose.y + iy * p_.search_y_step,
                        c.pose.theta + deg2rad(it * p_.search_theta_step_deg)};
          const double sc = chamfer_score(g);
          if (sc > 0.0) w.candidates.push_back({sc, g});
        }
  distinct_best(w.candidates, size_t(p_.seeds), w.seeds);
  w.fits.clear();
  for (const Work::Candidate& c : w.seeds)
    if (auto f = register_from(current, c.pose)) w.fits.push_back(*f);
  if (w.fits.empty()) return std::nullopt;
  const auto best = std::max_element(w.fits.begin(), w.fits.end(),
                                     [](const LineRegFit& a, const LineRegFit& b) { return a.score < b.score; });
  double rival = 0.0;
  for (const LineRegFit& f : w.fits)
    if (apart(f.goal_in_robot, best->goal_in_robot)) rival = std::max(rival, f.score);
  LineRegFit out = *best;
  out.confidence = out.score > 0.0 ? std::clamp(1.0 - rival / out.score, 0.0, 1.0) : 0.0;
  return out;
}

}  // namespace mrnav::pathways
