#include "mrnav/nav/line_pathway.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>
#include <spdlog/spdlog.h>

#include "mrnav/match/flf.hpp"
#include "mrnav/match/pmht.hpp"
#include "mrnav/match/sme.hpp"
#include "mrnav/nav/pathways.hpp"
#include "mrnav/nav/pictures.hpp"

namespace mrnav::nav {

std::optional<Eigen::Vector2d> floor_point(double u, double v, const Intrinsics& k, const CameraMount& mount,
                                           double max_range_m) {
  const Eigen::Vector3d d = robot_from_camera_rotation(mount.tilt) * k.ray(u, v);
  if (d.z() > -1e-6) return std::nullopt;  // at or above the horizon
  const double lambda = mount.height / -d.z();
  const Eigen::Vector2d p(mount.forward + lambda * d.x(), lambda * d.y());
  if (p.norm() > max_range_m) return std::nullopt;
  return p;
}

std::vector<FloorSegment> floor_segments(std::span<const match::Line> lines, const Intrinsics& k,
                                         const CameraMount& mount, double max_range_m) {
  std::vector<FloorSegment> out;
  for (size_t i = 0; i < lines.size(); ++i) {
    const auto a = floor_point(lines[i].x1, lines[i].y1, k, mount, max_range_m);
    const auto b = floor_point(lines[i].x2, lines[i].y2, k, mount, max_range_m);
    if (a && b && (*b - *a).norm() > 1e-3) out.push_back({*a, *b, int(i)});
  }
  return out;
}

std::optional<FloorFit> fit_floor(std::span<const FloorSegment> goal, std::span<const FloorSegment> current,
                                  std::span<const std::pair<int, int>> pairs, const Pose2& start) {
  // Pairs of (goal segment, current segment) indices into the two spans. Minimise over T = T_GC the
  // squared distances of the current segment's ends, mapped by T, to the goal segment's line, with
  // Huber weights, then drop pairs far from the fit and solve again.
  struct Pair {
    Eigen::Vector2d n;  // goal line normal
    double d;           // goal line offset: n . x = d
    Eigen::Vector2d a, b;  // current segment ends
    double dir;         // goal line direction (mod pi), for the direction check
    bool in = true;
  };
  std::vector<Pair> ps;
  for (auto [gi, ci] : pairs) {
    const FloorSegment& g = goal[size_t(gi)];
    const FloorSegment& c = current[size_t(ci)];
    const Eigen::Vector2d u = (g.b - g.a).normalized();
    const Eigen::Vector2d n(-u.y(), u.x());
    ps.push_back({n, n.dot(g.a), c.a, c.b, std::fmod(std::atan2(u.y(), u.x()) + kPi, kPi)});
  }
  Pose2 t = start;
  constexpr double kHuber = 0.05;  // m
  auto residuals = [&](const Pair& p, const Pose2& pose, double& ra, double& rb) {
    ra = p.n.dot(pose * p.a) - p.d;
    rb = p.n.dot(pose * p.b) - p.d;
  };
  for (int round = 0; round < 3; ++round) {
    for (int it = 0; it < 10; ++it) {
      Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
      Eigen::Vector3d g = Eigen::Vector3d::Zero();
      const double c = std::cos(t.theta), s = std::sin(t.theta);
      for (const Pair& p : ps) {
        if (!p.in) continue;
        for (const Eigen::Vector2d* q : {&p.a, &p.b}) {
          const Eigen::Vector2d x = t * *q;
          const double r = p.n.dot(x) - p.d;
          const Eigen::Vector2d dx_dth(-s * q->x() - c * q->y(), c * q->x() - s * q->y());
          const Eigen::Vector3d j(p.n.x(), p.n.y(), p.n.dot(dx_dth));
          const double w = std::abs(r) <= kHuber ? 1.0 : kHuber / std::abs(r);
          h += w * j * j.transpose(), g += w * j * r;
        }
      }
      if (h.determinant() < 1e-9) return std::nullopt;
      const Eigen::Vector3d step = -h.ldlt().solve(g);
      t = Pose2{t.x + step.x(), t.y + step.y(), wrap_angle(t.theta + step.z())};
      if (step.head<2>().norm() < 1e-5 && std::abs(step.z()) < 1e-6) break;
    }
    // Keep the pairs whose ends lie within max(5 cm, 3 x the median) of their goal line.
    std::vector<double> rms;
    for (const Pair& p : ps) {
      double ra, rb;
      residuals(p, t, ra, rb);
      rms.push_back(std::sqrt(0.5 * (ra * ra + rb * rb)));
    }
    std::vector<double> sorted = rms;
    std::nth_element(sorted.begin(), sorted.begin() + ptrdiff_t(sorted.size() / 2), sorted.end());
    const double limit = std::max(0.05, 3.0 * sorted[sorted.size() / 2]);
    for (size_t i = 0; i < ps.size(); ++i) ps[i].in = rms[i] <= limit;
  }
  FloorFit f;
  f.current_in_goal = t;
  double dmin = kPi, dmax = 0, sum = 0;
  for (const Pair& p : ps) {
    if (!p.in) continue;
    ++f.inliers;
    double ra, rb;
    residuals(p, t, ra, rb);
    sum += 0.5 * (ra * ra + rb * rb);
    dmin = std::min(dmin, p.dir), dmax = std::max(dmax, p.dir);
  }
  f.pairs = int(ps.size());
  if (f.inliers < 3) return std::nullopt;
  // Two directions at least (else the translation along the lines is free): the spread of directions
  // mod pi, measured both ways round.
  const double spread = std::min(dmax - dmin, kPi - (dmax - dmin));
  f.direction_spread = spread;
  f.rms_m = std::sqrt(sum / f.inliers);
  return f;
}

namespace {

void keep_longest(match::LineSet& lines, int n) {
  std::stable_sort(lines.begin(), lines.end(), [](const match::Line& a, const match::Line& b) { return a.length > b.length; });
  if (int(lines.size()) > n) lines.resize(size_t(n));
}

class LineMatcher final : public daemon::Matcher, public Pictured {
 public:
  LineMatcher(const daemon::DaemonConfig& c, const GoalLines& goal, const std::optional<Intrinsics>& goal_camera,
              std::shared_ptr<GoalTracker> tracker)
      : config_(c), flf_(flf_params(c)), goal_(goal.lines.lines), tracker_(std::move(tracker)) {
    keep_longest(goal_, c.matcher.line_max_lines);
    sme_.assume_small_rotation = true;  // a ground robot's camera does not roll
    // The goal's lines on the floor need the camera they were seen with: the recorded one, else the
    // configured camera at the line file's image size.
    if (goal_camera) goal_k_ = *goal_camera;
    else if (goal.lines.width > 0 && goal.lines.height > 0) goal_k_ = c.camera.intrinsics.scaled(goal.lines.width, goal.lines.height);
    if (goal_k_) goal_floor_ = floor_segments(goal_, *goal_k_, c.camera.mount, c.matcher.line_floor_range_m);
  }
  const char* name() const override { return "lines (FLF, SME/PMHT, floor fit)"; }

  // The last frame's lines, the goal's, and the correspondences the matcher found between them.
  void add_pictures(PictureInputs& in) const override {
    in.lines = &current_;
    in.goal_lines = &goal_;
    in.correspondences = pairs_seen_;
  }

  daemon::MatchResult match(const daemon::GpuOutput& f, const robot::RobotState& robot) override {
    tracker_->observe(robot);
    current_.clear();
    pairs_seen_.clear();
    const auto& lp = f.line_pixels;
    if (lp.label.empty()) return {};
    const int64_t t_lines = parts().begin();
    grouper_.run(match::FlfPixelView{lp.width, lp.height, lp.label, lp.grad}, flf_, current_);
    keep_longest(current_, config_.matcher.line_max_lines);
    parts().end("lines", t_lines);
    if (current_.size() < 4) return {};
    const Intrinsics& k = f.intrinsics;
    const CameraMount& mount = config_.camera.mount;
    const double depth = config_.matcher.line_scene_depth_m;
    const auto prediction = tracker_->goal_in_robot_at(f.stamp.t_ns);
    match::LineMatch m = prediction
                             ? match::match_pmht(goal_, current_, match::image_similarity_from_pose(*prediction, k, mount, depth))
                             : match::match_lines(goal_, current_, sme_);
    for (const auto& c : m.correspondences)
      if (c.weight >= 0.5) pairs_seen_.push_back(c);  // as the floor fit counts them
    const auto& s = m.goal_to_current;
    if (std::abs(rad2deg(s.theta)) > config_.matcher.line_max_rotation_deg || !(s.scale > 0.05 && s.scale < 5.0))
      return {};
    daemon::MatchResult r;
    r.valid = true;
    r.confidence = m.confidence;
    r.correspondences = int(m.correspondences.size());
    r.residual = m.residual_px;

    // The ground plane where the lines allow: matched lines on the floor in both views.
    if (goal_k_ && !goal_floor_.empty()) {
      current_floor_ = floor_segments(current_, k, mount, config_.matcher.line_floor_range_m);
      pairs_.clear();
      for (const auto& c : m.correspondences) {
        if (c.weight < 0.5) continue;
        const auto gi = std::find_if(goal_floor_.begin(), goal_floor_.end(), [&](const FloorSegment& x) { return x.line == c.goal; });
        const auto ci = std::find_if(current_floor_.begin(), current_floor_.end(), [&](const FloorSegment& x) { return x.line == c.current; });
        if (gi != goal_floor_.end() && ci != current_floor_.end())
          pairs_.emplace_back(int(gi - goal_floor_.begin()), int(ci - current_floor_.begin()));
      }
      const Pose2 start = prediction ? prediction->inverse() : Pose2{};
      if (pairs_.size() >= 3) {
        if (const auto fit = fit_floor(goal_floor_, current_floor_, pairs_, start);
            fit && fit->direction_spread >= deg2rad(20.0) && fit->rms_m <= 0.05) {
          r.goal_in_robot = fit->current_in_goal.inverse();
          r.confidence = std::max(r.confidence, double(fit->inliers) / double(fit->pairs));
          last_floor_fit_ = true;
          return r;
        }
      }
    }
    last_floor_fit_ = false;

    // The similarity alone: P = the goal's principal ray at the scene depth, seen by the current camera.
    const Eigen::Vector2d p_img = s(Eigen::Vector2d(k.cx, k.cy));
    const double z = depth / s.scale;
    const double x_cam = (p_img.x() - k.cx) / k.fx * z;
    const Eigen::Vector2d p_robot(mount.forward + z, -x_cam);
    // The goal's heading is not in a similarity: the tracked one, else the line of sight to P.
    const double heading = prediction ? prediction->theta : std::atan2(p_robot.y(), p_robot.x() - mount.forward);
    const Eigen::Vector2d dir(std::cos(heading), std::sin(heading));
    const Eigen::Vector2d goal_pos = p_robot - (depth + mount.forward) * dir;
    r.goal_in_robot = Pose2{goal_pos.x(), goal_pos.y(), heading};
    return r;
  }

 private:
  const daemon::DaemonConfig config_;
  match::FlfParams flf_;
  match::SmeParams sme_;
  match::LineSet goal_;
  std::optional<Intrinsics> goal_k_;
  std::vector<FloorSegment> goal_floor_;
  std::shared_ptr<GoalTracker> tracker_;
  match::FlfGrouper grouper_;
  match::LineSet current_;
  std::vector<FloorSegment> current_floor_;
  std::vector<std::pair<int, int>> pairs_;
  std::vector<match::LineCorrespondence> pairs_seen_;  // the last match's, for the pictures
  bool last_floor_fit_ = false;
};

}  // namespace

std::unique_ptr<daemon::Matcher> make_line_matcher(const daemon::DaemonConfig& config, const GoalLines& goal,
                                                   const std::optional<Intrinsics>& goal_camera,
                                                   std::shared_ptr<GoalTracker> tracker) {
  return std::make_unique<LineMatcher>(config, goal, goal_camera, std::move(tracker));
}

match::LineSet detect_goal_lines(const daemon::DaemonConfig& config, const daemon::GpuOutput& frame) {
  match::FlfGrouper grouper;
  match::LineSet lines;
  const auto& lp = frame.line_pixels;
  grouper.run(match::FlfPixelView{lp.width, lp.height, lp.label, lp.grad}, flf_params(config), lines);
  keep_longest(lines, config.matcher.line_max_lines);
  return lines;
}

}  // namespace mrnav::nav
