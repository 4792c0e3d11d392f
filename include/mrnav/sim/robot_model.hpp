#pragma once
// The simulated robot's body: differential-drive kinematics with acceleration limits, wheel odometry
// with optional noise and slip, and collisions of the robot's rectangular footprint with the room's
// walls and the boxes (a collision stops the robot and stalls both wheels). All in SI units and
// simulated time; nothing here reads a clock. Single-threaded: the owner serialises calls.
#include <cstdint>
#include <string>
#include <vector>

#include "mrnav/core/geometry.hpp"
#include "mrnav/robot/sonar.hpp"
#include "mrnav/sim/scenario.hpp"

namespace mrnav::sim {

// The Pioneer 3-DX footprint (ARIA p3dx.p: RobotLengthFront 210 mm, RobotLengthRear 301 mm,
// RobotWidth 425 mm; robot::kP3dx), in the robot frame (x forward, y left).
struct Footprint {
  double front = robot::kP3dx.front, rear = robot::kP3dx.rear, half_width = robot::kP3dx.half_width;
};

// The floor-plan obstacles: the room's walls and every box or panel lower than the robot's top.
class CollisionWorld {
 public:
  CollisionWorld(const Scenario& scenario, Footprint footprint = {});
  // The name of what the robot would touch at `pose` ("wall", a box name), or empty when free.
  std::string collision(const Pose2& pose) const;
  // Distance from `origin` along the unit vector `dir` (floor plane, world frame) to the first wall or
  // box it meets, at most max_m (0 from inside a box).
  double ray(const Eigen::Vector2d& origin, const Eigen::Vector2d& dir, double max_m) const;
  const Footprint& footprint() const { return footprint_; }

 private:
  struct Rect {
    Eigen::Vector2d centre;
    double half_x, half_y, yaw;
    std::string name;
  };
  RoomSpec room_;
  Footprint footprint_;
  std::vector<Rect> boxes_;
};

// Encoder odometry: integrates wheel distances along exact arcs.
class WheelOdometry {
 public:
  explicit WheelOdometry(double track) : track_(track) {}
  void reset(const Pose2& p = {}) { pose_ = p; }
  void add(double d_left, double d_right);
  const Pose2& pose() const { return pose_; }
  double track() const { return track_; }

 private:
  double track_;
  Pose2 pose_;
};

// Moves a pose along a constant-curvature arc of length ds turning by dtheta (in its own frame).
Pose2 advance_arc(const Pose2& p, double ds, double dtheta);

struct DriveLimits {
  double max_vel, max_rvel;          // m/s, rad/s (session maxima, settable by SETV / SETRV)
  double trans_accel, trans_decel;   // m/s^2
  double rot_accel, rot_decel;       // rad/s^2
};

// Drive state and one integration step. Targets are the velocities the motor controller is asked for;
// accelerations are limited, then the body moves unless that would collide.
class DiffDrive {
 public:
  // track: wheel separation (m): 2 / DiffConvFactor for the subclass (357 mm on a P3-DX).
  DiffDrive(const Scenario& scenario, double track, const CollisionWorld* world);

  // Advances dt seconds towards (v_target, w_target). noise_left / noise_right: relative encoder
  // errors for this step (drawn by the caller per SIP period). With motors off the wheels stop at once.
  void step(double dt, double v_target, double w_target, bool motors, double noise_left, double noise_right);
  void emergency_stop() { v_ = w_ = 0.0; }

  const Pose2& true_pose() const { return true_pose_; }
  const Pose2& odometry() const { return odometry_.pose(); }
  void reset_odometry() { odometry_.reset(); }
  void set_true_pose(const Pose2& p) { true_pose_ = p; }
  double v() const { return v_; }  // commanded (encoder) velocities after the acceleration limits
  double w() const { return w_; }
  double left_speed() const { return v_ - 0.5 * w_ * track_; }
  double right_speed() const { return v_ + 0.5 * w_ * track_; }
  bool stalled() const { return stalled_; }
  const std::string& touching() const { return touching_; }
  uint64_t collisions() const { return collisions_; }  // separate contacts (rising edges)
  double distance() const { return distance_; }        // encoder distance travelled (signed), m
  double track() const { return track_; }
  DriveLimits limits;

 private:
  double track_;
  double slip_;
  const CollisionWorld* world_;
  Pose2 true_pose_;
  WheelOdometry odometry_;
  double v_ = 0.0, w_ = 0.0;
  bool stalled_ = false;
  std::string touching_;
  uint64_t collisions_ = 0;
  double distance_ = 0.0;
};

// Velocity after dt from v0 towards target with separate acceleration (speeding up) and deceleration
// (slowing down, including through zero); `distance` gets the exact integral over the step.
double ramp(double v0, double target, double accel, double decel, double dt, double& distance);

}  // namespace mrnav::sim
