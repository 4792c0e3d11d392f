#include "mrnav/sim/robot_model.hpp"

#include <algorithm>
#include <cmath>
#include <tuple>

namespace mrnav::sim {

Pose2 advance_arc(const Pose2& p, double ds, double dtheta) {
  const double half = 0.5 * dtheta;
  const double chord = std::abs(half) < 1e-9 ? ds : ds * std::sin(half) / half;
  return {p.x + chord * std::cos(p.theta + half), p.y + chord * std::sin(p.theta + half), wrap_angle(p.theta + dtheta)};
}

void WheelOdometry::add(double d_left, double d_right) {
  pose_ = advance_arc(pose_, 0.5 * (d_left + d_right), (d_right - d_left) / track_);
}

double ramp(double v0, double target, double accel, double decel, double dt, double& distance) {
  distance = 0.0;
  double v = v0, t = dt;
  for (int phase = 0; phase < 3 && t > 0.0 && v != target; ++phase) {
    const bool slowing = (v > 0.0 && target < v) || (v < 0.0 && target > v);
    // Slowing through zero: decelerate to zero first, then accelerate the other way.
    const double goal = (slowing && ((v > 0.0 && target < 0.0) || (v < 0.0 && target > 0.0))) ? 0.0 : target;
    const double a = slowing ? decel : accel;
    const double need = std::abs(goal - v) / a;
    if (need >= t) {
      const double v1 = v + std::copysign(a * t, goal - v);
      distance += 0.5 * (v + v1) * t;
      return v1;
    }
    distance += 0.5 * (v + goal) * need;
    v = goal;
    t -= need;
  }
  distance += v * t;
  return v;
}

CollisionWorld::CollisionWorld(const Scenario& s, Footprint footprint) : room_(s.room), footprint_(footprint) {
  const double top = s.camera.mount.height + 0.05;  // the robot with its camera mast
  for (const BoxSpec& b : s.boxes) {
    if (b.z >= top) continue;  // passes underneath
    boxes_.push_back({Eigen::Vector2d(b.centre[0], b.centre[1]), 0.5 * b.size[0], 0.5 * b.size[1], b.yaw,
                      b.name.empty() ? (b.panel ? "a panel" : "a box") : b.name});
  }
}

namespace {
// Separating-axis test of two rotated rectangles.
bool overlap(const Eigen::Vector2d& ca, double ax, double ay, double yaw_a, const Eigen::Vector2d& cb, double bx,
             double by, double yaw_b) {
  const Eigen::Vector2d ua(std::cos(yaw_a), std::sin(yaw_a)), va(-ua.y(), ua.x());
  const Eigen::Vector2d ub(std::cos(yaw_b), std::sin(yaw_b)), vb(-ub.y(), ub.x());
  const Eigen::Vector2d d = cb - ca;
  for (const Eigen::Vector2d& axis : {ua, va, ub, vb}) {
    const double ra = ax * std::abs(ua.dot(axis)) + ay * std::abs(va.dot(axis));
    const double rb = bx * std::abs(ub.dot(axis)) + by * std::abs(vb.dot(axis));
    if (std::abs(d.dot(axis)) >= ra + rb) return false;
  }
  return true;
}
}  // namespace

std::string CollisionWorld::collision(const Pose2& p) const {
  const Footprint& f = footprint_;
  for (double fx : {f.front, -f.rear})
    for (double fy : {f.half_width, -f.half_width}) {
      const Eigen::Vector2d c = p * Eigen::Vector2d(fx, fy);
      if (c.x() <= room_.x_min || c.x() >= room_.x_max || c.y() <= room_.y_min || c.y() >= room_.y_max) return "a wall";
    }
  const Eigen::Vector2d centre = p * Eigen::Vector2d(0.5 * (f.front - f.rear), 0.0);
  const double hx = 0.5 * (f.front + f.rear);
  for (const Rect& b : boxes_)
    if (overlap(centre, hx, f.half_width, p.theta, b.centre, b.half_x, b.half_y, b.yaw)) return b.name;
  return {};
}

double CollisionWorld::ray(const Eigen::Vector2d& o, const Eigen::Vector2d& dir, double max_m) const {
  double t = max_m;
  // The room from inside: where the ray leaves it.
  if (dir.x() > 0) t = std::min(t, (room_.x_max - o.x()) / dir.x());
  if (dir.x() < 0) t = std::min(t, (room_.x_min - o.x()) / dir.x());
  if (dir.y() > 0) t = std::min(t, (room_.y_max - o.y()) / dir.y());
  if (dir.y() < 0) t = std::min(t, (room_.y_min - o.y()) / dir.y());
  for (const Rect& b : boxes_) {
    // Slabs in the box's frame.
    const double c = std::cos(b.yaw), s = std::sin(b.yaw);
    const Eigen::Vector2d d0 = o - b.centre;
    const double px = c * d0.x() + s * d0.y(), py = -s * d0.x() + c * d0.y();
    const double dx = c * dir.x() + s * dir.y(), dy = -s * dir.x() + c * dir.y();
    double lo = -1e300, hi = 1e300;
    bool miss = false;
    for (const auto& [p, d, h] : {std::tuple{px, dx, b.half_x}, std::tuple{py, dy, b.half_y}}) {
      if (std::abs(d) < 1e-12) {
        if (std::abs(p) > h) miss = true;
        continue;
      }
      const double a = (-h - p) / d, z = (h - p) / d;
      lo = std::max(lo, std::min(a, z));
      hi = std::min(hi, std::max(a, z));
    }
    if (!miss && lo <= hi && hi >= 0.0) t = std::min(t, std::max(lo, 0.0));
  }
  return std::max(t, 0.0);
}

DiffDrive::DiffDrive(const Scenario& s, double track, const CollisionWorld* world)
    : limits{s.robot.max_vel, s.robot.max_rvel, s.robot.trans_accel, s.robot.trans_decel, s.robot.rot_accel,
             s.robot.rot_decel},
      track_(track),
      slip_(s.robot.slip),
      world_(world),
      true_pose_(s.robot.start),
      odometry_(track) {}

void DiffDrive::step(double dt, double v_target, double w_target, bool motors, double noise_left, double noise_right) {
  if (!motors) {
    v_ = w_ = 0.0;
    stalled_ = false;
    touching_.clear();
    return;
  }
  double ds = 0.0, dth = 0.0;
  const double v1 = ramp(v_, std::clamp(v_target, -limits.max_vel, limits.max_vel), limits.trans_accel,
                         limits.trans_decel, dt, ds);
  const double w1 = ramp(w_, std::clamp(w_target, -limits.max_rvel, limits.max_rvel), limits.rot_accel,
                         limits.rot_decel, dt, dth);
  if (ds == 0.0 && dth == 0.0) {
    v_ = v1, w_ = w1;
    stalled_ = false;
    touching_.clear();
    return;
  }
  const Pose2 next = advance_arc(true_pose_, (1.0 - slip_) * ds, (1.0 - slip_) * dth);
  if (world_) {
    std::string hit = world_->collision(next);
    if (!hit.empty()) {
      // Move up to the contact (bisection on the fraction of this step), then stall: the wheels stop,
      // no further motion and no encoder counts while the robot keeps pushing.
      double lo = 0.0, hi = 1.0;
      for (int i = 0; i < 30; ++i) {
        const double mid = 0.5 * (lo + hi);
        (world_->collision(advance_arc(true_pose_, mid * (1.0 - slip_) * ds, mid * (1.0 - slip_) * dth)).empty() ? lo : hi) = mid;
      }
      if (lo > 0.0) {
        true_pose_ = advance_arc(true_pose_, lo * (1.0 - slip_) * ds, lo * (1.0 - slip_) * dth);
        const double dl = lo * (ds - 0.5 * dth * track_), dr = lo * (ds + 0.5 * dth * track_);
        odometry_.add(dl * (1.0 + noise_left), dr * (1.0 + noise_right));
        distance_ += lo * ds;
      }
      if (!stalled_) ++collisions_;
      stalled_ = true;
      touching_ = std::move(hit);
      v_ = w_ = 0.0;
      return;
    }
  }
  stalled_ = false;
  touching_.clear();
  true_pose_ = next;
  v_ = v1, w_ = w1;
  distance_ += ds;
  const double dl = ds - 0.5 * dth * track_, dr = ds + 0.5 * dth * track_;
  odometry_.add(dl * (1.0 + noise_left), dr * (1.0 + noise_right));
}

}  // namespace mrnav::sim
