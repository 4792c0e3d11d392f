#pragma once
// From the recovered offset to the goal to a differential-drive command (docs/algorithms.md B 6).
//
// GoalTracker keeps the goal's pose in the robot's ODOMETRY frame, so that frames without a confident
// match are bridged by odometry: a confident match measured at a frame's capture time t_c becomes
//   goal_odom = odometry(t_c) * goal_in_robot(t_c)
// (odometry interpolated between SIPs at t_c, so pipeline latency does not smear the estimate), and is
// blended into the estimate (fusion_gain) unless its innovation is beyond the gate. Matches without an
// estimate, or against it, are votes: gate_frames of them that agree with each other in the odometry
// frame, among the last 3 * gate_frames, start (or replace) the estimate. A vote counts only when seen
// from a new robot pose (moved 2 cm or turned 1 degree since the last vote), since the same view gives
// the same false match every frame: acquisition needs views from several poses, which is why the
// controller turns to look around while it has no estimate.
// Between matches, goal_in_robot(now) = odometry(now)^-1 * goal_odom. The pathway's matcher reads the
// same prediction to centre its search.
//
// GoToPoseController (a pipeline::Controller): the polar go-to-pose law of Astolfi / Siegwart and
// Nourbakhsh on the tracked goal,
//   rho = |p|, alpha = atan2(p_y, p_x), beta = dpsi - alpha,
//   v = k_rho rho cos(alpha), omega = k_alpha alpha - k_beta beta   (k_beta > 0 here: the textbook's
//                                                                    negative gain, as a magnitude)
// with the practical wrapper: v at least min_speed while outside the arrival radius, (v, omega) scaled
// together to the limits (the path's curvature is kept), turning in place when |alpha| exceeds
// turn_in_place, backing up to a goal behind the robot within 0.3 m, and inside the arrival radius no
// translation, only the turn to the goal's heading (kept until the estimate is twice that far away).
// Confidence gate: a match below min_confidence is not used; after bridge_m of travel or bridge_s
// without a confident match the robot slows to weak_speed_factor, after twice bridge_s it stops and
// waits for a match (re-acquire); with no goal estimate at all it looks around: turns in place at
// search_turn, back and forth within search_range of the heading it started from (0: it waits).
// Stop rule: reached when the estimate is within stop_position and stop_heading on stop_frames
// consecutive frames that had a confident match (with bridge_stop_m > 0 also frames bridged by at most
// that much odometry since the last accepted match, which may also turn the robot in place at the goal
// after the confidence gate has stopped it), or (residual_stop > 0) when the matcher's residual
// was at most residual_stop times the goal's own re-capture residual on stop_frames consecutive frames.
// Verification (verify_back_m > 0, the flow-grid pathway): the first rule holds only once a near match
// of measured depth has confirmed the estimate; until then, arriving, the robot backs up along the goal's
// axis and approaches again (at most kVerifyTries times).
// Obstacle stop (grid pathways): no forward motion while the current grid's free path straight ahead
// (MatchResult::clear_ahead_m, less the odometry driven since) is shorter than obstacle_stop_m; turning
// stays allowed, and while searching the robot turns in place towards the grid's freer side
// (obstacle_turn) until the reading is void; blocked for obstacle_wait_s ends the run (Outcome::Blocked).
// Failure limits: the distance to the goal has not improved by progress_m within no_progress_s, or
// timeout_s has passed since the first frame. Once reached or failed the command is zero forever.
//
// Contract: both classes are used from the matcher thread only (or a simulation runner's single thread),
// once per frame; nothing allocates after construction and nothing throws on the frame path.
#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>

#include "mrnav/core/geometry.hpp"
#include "mrnav/pipeline/config.hpp"
#include "mrnav/pipeline/cpu_stage.hpp"
#include "mrnav/robot/arcos_client.hpp"

namespace mrnav::nav {

// The [controller] section (pipeline::DaemonConfig::Controller: every parameter and its default is
// declared there once) and the confidence gate of [matcher].
struct ControllerParams : pipeline::DaemonConfig::Controller {
  double min_confidence = 0.1;  // matcher.min_confidence (test_controller: DefaultsAreTheConfigurationsDefaults)
  bool operator==(const ControllerParams&) const = default;
};

// The [controller] section and matcher.min_confidence of the daemon's configuration (of a pathway's:
// pass config.for_pathway(name)).
ControllerParams controller_params(const pipeline::DaemonConfig& config);

class GoalTracker {
 public:
  // New odometry (ignored unless it is a newer SIP than the last one seen).
  void observe(const robot::RobotState& state);
  // Odometry pose at t_ns, linear between the SIPs around it (held at the ends); nullopt before any SIP.
  std::optional<Pose2> odometry_at(int64_t t_ns) const;
  std::optional<Pose2> latest_odometry() const;

  bool has_goal() const { return has_goal_; }
  const Pose2& goal_in_odometry() const { return goal_odom_; }
  // The goal's predicted pose in the robot frame at t_ns (capture time of a frame, or now).
  std::optional<Pose2> goal_in_robot_at(int64_t t_ns) const;

  enum class Update { Candidate, Initialised, Fused, Rejected, Replaced, NoOdometry };
  // A confident measurement of goal_in_robot at t_ns: fused when within the gate of the estimate,
  // else a vote (counted only from a new view); votes_needed agreeing votes among the last
  // 3 * votes_needed start or replace the estimate.
  Update measure(const Pose2& goal_in_robot, int64_t t_ns, double gain, double gate_m, double gate_rad,
                 int votes_needed);
  // Odometry path length since the last accepted measurement (metres) and its time.
  double travelled_since_fix() const { return travelled_ - travelled_at_fix_; }
  int64_t last_fix_ns() const { return last_fix_ns_; }
  void reset();

 private:
  struct Sample {
    int64_t t_ns = 0;
    Pose2 pose;
  };
  static constexpr size_t kHistory = 512;  // 51 s of SIPs at 10 per second
  std::array<Sample, kHistory> history_{};
  size_t count_ = 0;  // samples written (history_[(count_ - 1) % kHistory] is the newest)
  uint64_t last_sips_ = 0;
  double travelled_ = 0.0;

  bool has_goal_ = false;
  Pose2 goal_odom_;
  int64_t last_fix_ns_ = 0;
  double travelled_at_fix_ = 0.0;

  // Votes for a new estimate: each a measured goal (odometry frame) and the robot pose it was seen from.
  struct Vote {
    Pose2 goal;
    Pose2 robot;
  };
  static constexpr size_t kVotes = 64;
  static constexpr double kNewViewM = 0.02;                  // a vote needs a new view: moved this far
  static constexpr double kNewViewRad = 1.0 * kPi / 180.0;  // or turned this much since the last vote
  std::array<Vote, kVotes> vote_ring_{};
  size_t votes_ = 0;
};

// Why the controller stopped, for logs and the simulation's report.
enum class Outcome { Running, Reached, NoProgress, TimedOut, Blocked };
const char* to_string(Outcome o);

struct ControllerStatus {
  Outcome outcome = Outcome::Running;
  std::string reason;          // "within 0.06 m and 1.2 deg on 3 frames", "no progress for 30 s", ...
  bool has_goal = false;
  Pose2 goal_in_robot;         // the tracked estimate at the last update
  double rho = std::numeric_limits<double>::infinity();
  int frames = 0;              // updates so far
  int confident_frames = 0;    // updates with a confident match
  int rejected_matches = 0;    // confident matches outside the gate
  int weak_frames = 0;         // updates driven on odometry alone
  double last_confidence = 0.0;
  double last_residual = 0.0;
  double clear_ahead_m = std::numeric_limits<double>::infinity();  // the obstacle stop's free path, last update
  int blocked_frames = 0;      // updates whose forward motion the obstacle stop held back
};

class GoToPoseController final : public pipeline::Controller {
 public:
  // goal_residual: the representation's residual at the goal itself (a re-capture of the goal view
  // matched against the goal), NaN when unknown (the residual rule is then off).
  GoToPoseController(const ControllerParams& params, std::shared_ptr<GoalTracker> tracker,
                     double goal_residual = std::numeric_limits<double>::quiet_NaN());
  const char* name() const override { return "go-to-pose"; }
  pipeline::MotorCommand update(const pipeline::MatchResult& match, const robot::RobotState& robot, int64_t now_ns) override;

  const ControllerStatus& status() const { return status_; }
  const ControllerParams& params() const { return params_; }

 private:
  void finish(Outcome o, std::string reason);
  // The command before the obstacle stop.
  pipeline::MotorCommand drive(const pipeline::MatchResult& match, int64_t now_ns);
  // The free path ahead now: the last grid's reading less the odometry driven since (+inf: none).
  double clear_ahead_now(const pipeline::MatchResult& match, int64_t now_ns);
  static constexpr double kObstacleTurnRad = 20.0 * kPi / 180.0;
  // The polar law with its wrapper for a goal at `g` in the robot frame.
  void command_for(const Pose2& g, double speed_factor, double& v, double& w);
  static constexpr double kBackUpM = 0.3;  // closer than this a goal behind is reached backwards
  static constexpr double kVerifyAgreeM = 0.05;    // a near match confirms the estimate this close
  static constexpr double kVerifySpeedMps = 0.1;   // backing up: above keyframe_m / 2 per keyframe_s, so it measures
  static constexpr int kVerifyTries = 2;

  ControllerParams params_;
  std::shared_ptr<GoalTracker> tracker_;
  double goal_residual_;
  ControllerStatus status_;
  int64_t start_ns_ = 0;
  int within_run_ = 0;    // consecutive confident frames within the stop tolerances
  int residual_run_ = 0;  // consecutive frames with the residual at the goal's
  double best_rho_ = std::numeric_limits<double>::infinity();
  int64_t best_rho_ns_ = 0;
  double best_heading_ = std::numeric_limits<double>::infinity();
  bool aligning_ = false;
  bool verified_ = false;  // a near, measured match agreed with the estimate (verify_back_m)
  bool backing_ = false;   // backing up along the goal's axis to approach again
  int verify_tries_ = 0;
  bool searching_ = false;
  double search_origin_ = 0.0;
  double search_dir_ = 1.0;
  int64_t steered_ns_ = 0;  // the last time the weak matches steered the search (or it began)
  // Weak matches while searching (search_steer_confidence): the goal's position in the odometry frame.
  static constexpr size_t kWeakMatches = 7;
  static constexpr double kWeakMatchS = 10.0;
  struct WeakMatch {
    Eigen::Vector2d goal;
    int64_t t_ns = 0;
  };
  std::array<WeakMatch, kWeakMatches> weak_{};
  size_t weak_count_ = 0;
  // The direction the weak matches point to (robot frame, now), if enough recent ones agree.
  std::optional<Eigen::Vector2d> weak_goal(int64_t now_ns) const;
  double clear_m_ = std::numeric_limits<double>::infinity();  // the last grid's free path ahead
  std::optional<Pose2> clear_pose_;                            // odometry where that grid was seen
  int64_t blocked_since_ns_ = 0;                               // 0: not blocked
  int clear_side_ = 0;                                         // the last grid's freer side
  double avoid_dir_ = 0.0;  // the turn while blocked searching: +1 left, -1 right, 0 not turning
};

}  // namespace mrnav::nav
