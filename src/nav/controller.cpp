#include "mrnav/nav/controller.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

namespace mrnav::nav {

ControllerParams controller_params(const pipeline::DaemonConfig& config) {
  ControllerParams p{config.controller};
  p.min_confidence = config.matcher.min_confidence;
  return p;
}

// ---------------------------------------------------------------------------------------------------
// GoalTracker

void GoalTracker::observe(const robot::RobotState& s) {
  if (s.sips == 0 || s.sips == last_sips_) return;
  last_sips_ = s.sips;
  if (count_ > 0) {
    const Sample& last = history_[(count_ - 1) % kHistory];
    if (s.t_ns < last.t_ns) return;  // never backwards
    travelled_ += std::hypot(s.odometry.x - last.pose.x, s.odometry.y - last.pose.y);
  }
  history_[count_ % kHistory] = {s.t_ns, s.odometry};
  ++count_;
}

std::optional<Pose2> GoalTracker::latest_odometry() const {
  if (count_ == 0) return std::nullopt;
  return history_[(count_ - 1) % kHistory].pose;
}

std::optional<Pose2> GoalTracker::odometry_at(int64_t t) const {
  if (count_ == 0) return std::nullopt;
  const size_t n = std::min(count_, kHistory);
  auto at = [&](size_t k) -> const Sample& { return history_[(count_ - n + k) % kHistory]; };
  if (t >= at(n - 1).t_ns) return at(n - 1).pose;
  if (t <= at(0).t_ns) return at(0).pose;
  // Binary search for the last sample at or before t.
  size_t lo = 0, hi = n - 1;
  while (hi - lo > 1) {
    const size_t mid = (lo + hi) / 2;
    (at(mid).t_ns <= t ? lo : hi) = mid;
  }
  const Sample& a = at(lo);
  const Sample& b = at(hi);
  const double f = b.t_ns > a.t_ns ? double(t - a.t_ns) / double(b.t_ns - a.t_ns) : 0.0;
  return Pose2{a.pose.x + f * (b.pose.x - a.pose.x), a.pose.y + f * (b.pose.y - a.pose.y),
               wrap_angle(a.pose.theta + f * wrap_angle(b.pose.theta - a.pose.theta))};
}

std::optional<Pose2> GoalTracker::goal_in_robot_at(int64_t t_ns) const {
  if (!has_goal_) return std::nullopt;
  const auto odom = odometry_at(t_ns);
  if (!odom) return std::nullopt;
  return odom->inverse() * goal_odom_;
}

GoalTracker::Update GoalTracker::measure(const Pose2& goal_in_robot, int64_t t_ns, double gain, double gate_m,
                                         double gate_rad, int votes_needed) {
  const auto odom = odometry_at(t_ns);
  if (!odom) return Update::NoOdometry;
  const Pose2 m = *odom * goal_in_robot;
  auto close = [&](const Pose2& a, const Pose2& b) {
    return std::hypot(a.x - b.x, a.y - b.y) <= gate_m && std::abs(wrap_angle(a.theta - b.theta)) <= gate_rad;
  };
  auto accept = [&](const Pose2& p) {
    goal_odom_ = p;
    has_goal_ = true;
    last_fix_ns_ = t_ns;
    travelled_at_fix_ = travelled_;
    votes_ = 0;
  };
  if (has_goal_ && close(m, goal_odom_)) {
    accept(Pose2{goal_odom_.x + gain * (m.x - goal_odom_.x), goal_odom_.y + gain * (m.y - goal_odom_.y),
                 wrap_angle(goal_odom_.theta + gain * wrap_angle(m.theta - goal_odom_.theta))});
    return Update::Fused;
  }
  // No estimate, or a match against it: a vote. The same view again is no new evidence (a static robot
  // sees the same false match every frame), so a vote counts only from a robot pose that differs from
  // the last vote's.
  const Update none = has_goal_ ? Update::Rejected : Update::Candidate;
  if (votes_ > 0) {
    const Vote& last = vote_ring_[(votes_ - 1) % kVotes];
    if (std::hypot(odom->x - last.robot.x, odom->y - last.robot.y) < kNewViewM &&
        std::abs(wrap_angle(odom->theta - last.robot.theta)) < kNewViewRad)
      return none;
  }
  vote_ring_[votes_ % kVotes] = {m, *odom};
  ++votes_;
  // Among the recent votes (three times the number needed), the one most others agree with.
  const size_t window = std::min<size_t>({votes_, kVotes, size_t(3 * std::max(1, votes_needed))});
  int best = 0;
  size_t best_i = 0;
  for (size_t i = 0; i < window; ++i) {
    const Vote& a = vote_ring_[(votes_ - 1 - i) % kVotes];
    int n = 0;
    for (size_t j = 0; j < window; ++j) n += close(a.goal, vote_ring_[(votes_ - 1 - j) % kVotes].goal);
    if (n > best) best = n, best_i = i;
  }
  if (best < votes_needed) return none;
  // The estimate: the mean of the agreeing votes.
  const Pose2 centre = vote_ring_[(votes_ - 1 - best_i) % kVotes].goal;
  double sx = 0, sy = 0, sc = 0, ss = 0;
  for (size_t j = 0; j < window; ++j) {
    const Pose2& g = vote_ring_[(votes_ - 1 - j) % kVotes].goal;
    if (!close(centre, g)) continue;
    sx += g.x, sy += g.y, sc += std::cos(g.theta), ss += std::sin(g.theta);
  }
  const bool initial = !has_goal_;
  accept(Pose2{sx / best, sy / best, std::atan2(ss, sc)});
  return initial ? Update::Initialised : Update::Replaced;
}

void GoalTracker::reset() {
  has_goal_ = false;
  votes_ = 0;
}

// ---------------------------------------------------------------------------------------------------
// GoToPoseController

const char* to_string(Outcome o) {
  switch (o) {
    case Outcome::Running: return "running";
    case Outcome::Reached: return "reached";
    case Outcome::NoProgress: return "no progress";
    case Outcome::TimedOut: return "timed out";
    case Outcome::Blocked: return "blocked";
  }
  return "?";
}

GoToPoseController::GoToPoseController(const ControllerParams& params, std::shared_ptr<GoalTracker> tracker,
                                       double goal_residual)
    : params_(params), tracker_(std::move(tracker)), goal_residual_(goal_residual) {
  status_.reason.reserve(128);
}

void GoToPoseController::finish(Outcome o, std::string reason) {
  status_.outcome = o;
  status_.reason = std::move(reason);
  if (o == Outcome::Reached) spdlog::info("controller: goal reached: {}", status_.reason);
  else spdlog::warn("controller: goal not reached: {}; standing still", status_.reason);
}

void GoToPoseController::command_for(const Pose2& g, double speed_factor, double& v, double& w) {
  const ControllerParams& p = params_;
  const double rho = std::hypot(g.x, g.y);
  const double dpsi = g.theta;
  auto min_turn = [&](double omega) {
    // Below the robot's smallest turn the command would round to nothing while the error stays.
    if (omega != 0.0 && std::abs(omega) < p.min_turn_rate_radps) return std::copysign(p.min_turn_rate_radps, omega);
    return omega;
  };
  // Arrival with hysteresis: inside arrive_m only the heading is left, until the estimate moves beyond
  // twice that (the bearing of a goal a few centimetres away is noise, not a direction to turn to).
  aligning_ = aligning_ ? rho <= 2.0 * p.arrive_m : rho <= p.arrive_m;
  if (aligning_) {
    v = 0.0;
    w = std::abs(dpsi) > 0.25 * p.stop_heading_rad ? min_turn(p.k_alpha * dpsi) : 0.0;
  } else {
    // Close to the goal the robot may back up to it rather than turn around (bidirectional law).
    double alpha = std::atan2(g.y, g.x);
    double direction = 1.0;
    if (rho < kBackUpM && std::abs(alpha) > 0.5 * kPi) {
      direction = -1.0;
      alpha = wrap_angle(alpha + kPi);
    }
    // Approach line: from more than half approach_m behind the goal, pure pursuit of the goal's axis
    // (the point approach_m ahead of the robot's foot on it, curvature 2 y / d^2 to it), so that the
    // last metres run along the goal's heading, as the goal's own view was recorded; closer, the polar law.
    const Pose2 r = g.inverse();  // the robot in the goal's frame
    const bool on_line = p.approach_m > 0.0 && direction > 0.0 && r.x < -0.5 * p.approach_m;
    Eigen::Vector2d aim;  // the pursuit point, robot frame (on the line only)
    if (on_line) {
      aim = (g * Pose2{r.x + p.approach_m, 0.0, 0.0}).translation();
      alpha = std::atan2(aim.y(), aim.x());
    }
    if (rho >= kBackUpM && std::abs(alpha) > p.turn_in_place_rad) {
      v = 0.0;
      w = min_turn(p.k_alpha * alpha);
    } else if (on_line) {
      v = std::max(p.k_rho * rho, p.min_speed_mps) * std::cos(alpha);
      w = v * 2.0 * aim.y() / std::max(aim.squaredNorm(), 1e-6);
    } else {
      const double beta = wrap_angle(dpsi - alpha);
      v = direction * std::max(p.k_rho * rho, p.min_speed_mps) * std::cos(alpha);
      w = p.k_alpha * alpha - p.k_beta * beta;
    }
  }
  v *= speed_factor;
  // Scale both to the limits so that the curvature of the path is kept.
  const double s = std::max({1.0, std::abs(v) / std::max(p.max_speed_mps * speed_factor, 1e-9),
                             std::abs(w) / std::max(p.max_turn_rate_radps, 1e-9)});
  v /= s, w /= s;
}

pipeline::MotorCommand GoToPoseController::update(const pipeline::MatchResult& match, const robot::RobotState& robot,
                                                int64_t now_ns) {
  tracker_->observe(robot);
  const double clear = clear_ahead_now(match, now_ns);
  pipeline::MotorCommand c = drive(match, now_ns);
  status_.clear_ahead_m = clear;
  if (status_.outcome != Outcome::Running || params_.obstacle_stop_m <= 0.0) return c;
  if (c.v_mps > 0.0 && clear < params_.obstacle_stop_m) {
    // Hold the forward motion back (turning stays allowed); give up once it has been held long enough.
    c.v_mps = 0.0;
    ++status_.blocked_frames;
    const bool turn = !status_.has_goal && params_.obstacle_turn_radps > 0.0;
    if (blocked_since_ns_ == 0) {
      blocked_since_ns_ = now_ns;
      avoid_dir_ = turn ? (clear_side_ < 0 ? -1.0 : 1.0) : 0.0;
      spdlog::warn("controller: obstacle {:.2f} m ahead: forward motion stopped{}", clear,
                   avoid_dir_ > 0 ? ", searching on to the left" : avoid_dir_ < 0 ? ", searching on to the right" : "");
    }
    const bool avoiding = turn && avoid_dir_ != 0.0;  // the search turns away: no giving up (search_s still ends it)
    if (avoiding) c.w_radps = avoid_dir_ * params_.obstacle_turn_radps;
    if (!avoiding && ns_to_s(now_ns - blocked_since_ns_) >= params_.obstacle_wait_s) {
      finish(Outcome::Blocked, fmt::format("blocked by an obstacle {:.2f} m ahead for {:.0f} s", clear,
                                           params_.obstacle_wait_s));
      c = pipeline::MotorCommand{};
      c.issued_ns = now_ns;
    }
  } else {
    blocked_since_ns_ = 0;
  }
  return c;
}

std::optional<Eigen::Vector2d> GoToPoseController::weak_goal(int64_t now_ns) const {
  const auto odom = tracker_->latest_odometry();
  if (!odom) return std::nullopt;
  std::array<double, kWeakMatches> xs{}, ys{};
  size_t n = 0;
  for (size_t i = 0; i < std::min(weak_count_, kWeakMatches); ++i) {
    if (ns_to_s(now_ns - weak_[i].t_ns) > kWeakMatchS) continue;
    xs[n] = weak_[i].goal.x(), ys[n] = weak_[i].goal.y();
    ++n;
  }
  if (n < 3) return std::nullopt;
  std::nth_element(xs.begin(), xs.begin() + n / 2, xs.begin() + n);
  std::nth_element(ys.begin(), ys.begin() + n / 2, ys.begin() + n);
  return (odom->inverse() * Pose2{xs[n / 2], ys[n / 2], 0.0}).translation();
}

double GoToPoseController::clear_ahead_now(const pipeline::MatchResult& match, int64_t now_ns) {
  if (match.clear_ahead_m >= 0.0) {
    clear_m_ = match.clear_ahead_m;
    clear_side_ = match.freer_side;
    clear_pose_ = tracker_->odometry_at(match.stamp.t_ns > 0 ? match.stamp.t_ns : now_ns);
  }
  const auto odom = tracker_->latest_odometry();
  if (!clear_pose_ || !odom) return std::numeric_limits<double>::infinity();
  const Pose2 d = clear_pose_->inverse() * *odom;  // the motion since that grid, in its robot frame
  if (std::abs(d.theta) > kObstacleTurnRad) return std::numeric_limits<double>::infinity();
  return clear_m_ - d.x;
}

pipeline::MotorCommand GoToPoseController::drive(const pipeline::MatchResult& match, int64_t now_ns) {
  pipeline::MotorCommand c;
  c.issued_ns = now_ns;
  if (status_.outcome != Outcome::Running) {
    c.goal_reached = status_.outcome == Outcome::Reached;
    return c;
  }
  if (start_ns_ == 0) {
    start_ns_ = now_ns;
    best_rho_ns_ = now_ns;
  }
  ++status_.frames;

  const bool confident = match.valid && match.confidence >= params_.min_confidence;
  status_.last_confidence = match.valid ? match.confidence : 0.0;
  status_.last_residual = match.valid ? match.residual : 0.0;
  bool fixed = false;
  if (!confident && !tracker_->has_goal() && params_.search_steer_confidence > 0.0 && match.valid &&
      match.confidence >= params_.search_steer_confidence) {
    const int64_t t = match.stamp.t_ns > 0 ? match.stamp.t_ns : now_ns;
    if (const auto o = tracker_->odometry_at(t))
      weak_[weak_count_++ % kWeakMatches] = {(*o * match.goal_in_robot).translation(), t};
  }
  if (confident) {
    ++status_.confident_frames;
    const int64_t t = match.stamp.t_ns > 0 ? match.stamp.t_ns : now_ns;
    // Verification: a near match of a view measured where it was taken, close to the estimate before it.
    bool confirms = false;
    if (params_.verify_back_m > 0.0 && tracker_->has_goal() && !match.carried &&
        match.goal_in_robot.translation().norm() <= params_.verify_back_m) {
      if (const auto o = tracker_->odometry_at(t))
        confirms = ((*o * match.goal_in_robot).translation() - tracker_->goal_in_odometry().translation()).norm() <=
                   kVerifyAgreeM;
    }
    const auto u = tracker_->measure(match.goal_in_robot, t, params_.fusion_gain, params_.gate_m, params_.gate_rad,
                                     params_.gate_frames);
    if (u == GoalTracker::Update::Fused && confirms && !verified_) {
      verified_ = true;
      spdlog::info("controller: goal estimate confirmed by a match {:.2f} m from it",
                   match.goal_in_robot.translation().norm());
    }
    if (u == GoalTracker::Update::Initialised || u == GoalTracker::Update::Replaced) verified_ = false;
    if (u == GoalTracker::Update::Rejected) ++status_.rejected_matches;
    if (u == GoalTracker::Update::Initialised)
      spdlog::info("controller: goal acquired at ({:.2f}, {:.2f} m, {:.1f} deg) from the robot, confidence {:.2f}",
                   match.goal_in_robot.x, match.goal_in_robot.y, rad2deg(match.goal_in_robot.theta), match.confidence);
    if (u == GoalTracker::Update::Replaced) spdlog::info("controller: goal estimate replaced by consistent new matches");
    fixed = u == GoalTracker::Update::Initialised || u == GoalTracker::Update::Fused ||
            u == GoalTracker::Update::Replaced;
  }

  const double elapsed_s = ns_to_s(now_ns - start_ns_);
  if (elapsed_s > params_.timeout_s) {
    finish(Outcome::TimedOut, fmt::format("timed out after {:.0f} s", params_.timeout_s));
    return c;
  }

  const auto g = tracker_->goal_in_robot_at(now_ns);
  status_.has_goal = g.has_value();
  if (!g) {
    // Nothing to drive to yet: look for the goal.
    if (ns_to_s(now_ns - best_rho_ns_) > params_.search_s) {
      finish(Outcome::NoProgress, fmt::format("no confident match of the goal in {:.0f} s", params_.search_s));
      return c;
    }
    // Look around: turn back and forth within search_range of the heading where the search began, so
    // that the matcher sees the scene from several poses (each a vote).
    if (const auto odom = tracker_->latest_odometry()) {
      if (!searching_) {
        searching_ = true;
        search_origin_ = odom->theta;
        search_dir_ = 1.0;
        steered_ns_ = now_ns;
      }
      const double off = wrap_angle(odom->theta - search_origin_);
      if (off > params_.search_range_rad) search_dir_ = -1.0;
      else if (off < -params_.search_range_rad) search_dir_ = 1.0;
      const bool look_around = ns_to_s(now_ns - steered_ns_) >= params_.search_turn_after_s;
      c.w_radps = look_around ? search_dir_ * params_.search_turn_radps : 0.0;
      c.v_mps = params_.search_speed_mps;
      if (const auto p = weak_goal(now_ns); p && p->x() > 0.5) {
        // Towards where the weak matches put the goal, at most search_steer.
        c.w_radps = std::clamp(params_.k_alpha * std::atan2(p->y(), p->x()), -params_.search_steer_radps,
                               params_.search_steer_radps);
        steered_ns_ = now_ns;
      }
    }
    return c;
  }
  status_.goal_in_robot = *g;
  const double rho = std::hypot(g->x, g->y);
  status_.rho = rho;
  // Progress: the distance shrinks by progress_m, or, while turning to the heading at the goal, the
  // heading error by a degree.
  if (rho < best_rho_ - params_.progress_m) {
    best_rho_ = rho;
    best_rho_ns_ = now_ns;
  } else if (aligning_ && std::abs(g->theta) < best_heading_ - deg2rad(1.0)) {
    best_heading_ = std::abs(g->theta);
    best_rho_ns_ = now_ns;
  } else if (ns_to_s(now_ns - best_rho_ns_) > params_.no_progress_s) {
    finish(Outcome::NoProgress, fmt::format("no progress for {:.0f} s ({:.2f} m from the goal estimate)",
                                            params_.no_progress_s, rho));
    return c;
  }

  // Backing up to approach again (verify_back_m): straight back along the goal's axis, keeping the
  // goal's heading (so that the view stays the goal's and the motion measures depth), until
  // verify_back_m behind it; on odometry where no match comes. No stop rule meanwhile.
  auto back_up = [&] {
    best_rho_ = std::numeric_limits<double>::infinity();  // progress counts from the end of the back-up
    best_rho_ns_ = now_ns;
    c.v_mps = -kVerifySpeedMps;
    c.w_radps = std::clamp(params_.k_alpha * g->theta, -params_.max_turn_rate_radps, params_.max_turn_rate_radps);
    return c;
  };
  if (backing_) {
    if (g->inverse().x > -params_.verify_back_m) return back_up();
    backing_ = false;
    within_run_ = residual_run_ = 0;
  }

  // Stop rules, counted on frames that had a confident match (or, with bridge_stop_m, were bridged by
  // a short stretch of odometry since the last one).
  const bool within = rho <= params_.stop_position_m && std::abs(g->theta) <= params_.stop_heading_rad;
  const bool bridged = params_.bridge_stop_m > 0.0 && !confident && tracker_->last_fix_ns() > 0 &&
                       tracker_->travelled_since_fix() <= params_.bridge_stop_m;
  const bool counts = (confident && fixed) || bridged;
  within_run_ = counts && within ? within_run_ + 1 : (confident || bridged ? 0 : within_run_);
  const bool residual_ok = params_.residual_stop > 0.0 && std::isfinite(goal_residual_) && match.valid &&
                           match.residual <= params_.residual_stop * goal_residual_;
  residual_run_ = residual_ok ? residual_run_ + 1 : 0;
  if (within_run_ >= params_.stop_frames && params_.verify_back_m > 0.0 && !verified_ && verify_tries_ < kVerifyTries) {
    // At the estimate, but no near view confirmed it: back up and come again.
    ++verify_tries_;
    backing_ = true;
    within_run_ = residual_run_ = 0;
    spdlog::info("controller: at the goal estimate, but no near match confirmed it: backing up {:g} m to approach "
                 "again (try {} of {})", params_.verify_back_m, verify_tries_, kVerifyTries);
    return back_up();
  }
  if (within_run_ >= params_.stop_frames) {
    finish(Outcome::Reached, fmt::format("estimate within {:.3f} m and {:.1f} deg on {} frames", rho,
                                         rad2deg(std::abs(g->theta)), within_run_));
    c.goal_reached = true;
    return c;
  }
  if (residual_run_ >= params_.stop_frames) {
    finish(Outcome::Reached, fmt::format("residual {:.4f} at most {:g} x the goal's {:.4f} on {} frames", match.residual,
                                         params_.residual_stop, goal_residual_, residual_run_));
    c.goal_reached = true;
    return c;
  }

  // Confidence gate: on odometry alone, slow down, then stop and wait for a match.
  double factor = 1.0;
  const double since_fix_s = ns_to_s(now_ns - tracker_->last_fix_ns());
  if (!fixed) ++status_.weak_frames;
  if (since_fix_s > 2.0 * params_.bridge_s) factor = 0.0;
  else if (since_fix_s > params_.bridge_s || tracker_->travelled_since_fix() > params_.bridge_m)
    factor = params_.weak_speed_factor;
  // The optic-flow pathway (bridge_stop_m > 0) sees nothing standing: it goes on at the weak speed on
  // a short stretch of odometry since the last match (which also turns it to the goal's heading).
  if (factor == 0.0 && bridged) factor = params_.weak_speed_factor;
  if (factor == 0.0) return c;
  command_for(*g, factor, c.v_mps, c.w_radps);
  return c;
}

}  // namespace mrnav::nav
