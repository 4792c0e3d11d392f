#include "mrnav/sim/arcos_server.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include "mrnav/core/error.hpp"
#include "mrnav/robot/sonar.hpp"
#include "mrnav/sim/random.hpp"

namespace mrnav::sim {
namespace arcos = robot::arcos;
namespace {

constexpr int64_t kMaxSubstepNs = 5'000'000;  // kinematics integrate in steps of at most 5 ms

arcos::RobotParams params_of(const Scenario& s) {
  auto p = arcos::params_for_subclass(s.robot.subclass);
  if (!p) throw InputError(fmt::format("{}: robot.subclass '{}' is not a known Pioneer", s.source.string(), s.robot.subclass));
  return *p;
}

int16_t clamp16(double v) { return static_cast<int16_t>(std::clamp(std::lround(v), -32768l, 32767l)); }

}  // namespace

ArcosServer::ArcosServer(const Scenario& scenario, size_t capture_limit)
    : scenario_(scenario),
      params_(params_of(scenario)),
      info_{scenario.robot.name, "Pioneer", params_.subclass},
      world_(scenario),
      drive_(scenario, 2.0 / params_.diff_conv * 1e-3, &world_),
      capture_limit_(capture_limit),
      watchdog_ns_(static_cast<int64_t>(std::llround(scenario.robot.watchdog * 1e9))),
      sip_period_ns_(static_cast<int64_t>(std::llround(scenario.robot.sip_period * 1e9))) {
  const std::string hit = world_.collision(scenario.robot.start);
  if (!hit.empty())
    throw InputError(fmt::format("{}: robot.start ({:g}, {:g}) puts the robot into {}", scenario.source.string(),
                                 scenario.robot.start.x, scenario.robot.start.y, hit));
  sip_.sonars.reserve(8);
}

void ArcosServer::receive(std::span<const uint8_t> bytes) {
  counters_.bytes_received += bytes.size();
  const size_t keep = std::min(bytes.size(), capture_limit_ - std::min(capture_limit_, capture_.size()));
  capture_.insert(capture_.end(), bytes.begin(), bytes.begin() + ptrdiff_t(keep));
  counters_.capture_dropped += bytes.size() - keep;
  // Feed in pieces no larger than a packet so that the reader's fixed buffer never drops good bytes.
  while (!bytes.empty()) {
    const size_t n = std::min(bytes.size(), arcos::kMaxPacket);
    reader_.feed(bytes.first(n));
    bytes = bytes.subspan(n);
    while (auto p = reader_.next()) handle(*p);
  }
  const auto& rc = reader_.counters();
  counters_.packets = rc.packets;
  counters_.bad_checksum = rc.bad_checksum;
  counters_.bad_count = rc.bad_count;
  counters_.garbage_bytes = rc.garbage_bytes;
}

void ArcosServer::send(const arcos::Packet& p) {
  out_.insert(out_.end(), p.bytes().begin(), p.bytes().end());
  counters_.bytes_sent += p.size();
}

void ArcosServer::take_output(std::vector<uint8_t>& into) {
  into.insert(into.end(), out_.begin(), out_.end());
  out_.clear();
}

void ArcosServer::reset_motion() {
  trans_mode_ = TransMode::Velocity;
  rot_mode_ = RotMode::Velocity;
  v_set_ = w_set_ = left_set_ = right_set_ = 0.0;
}

void ArcosServer::handle(const arcos::Packet& p) {
  last_rx_ = now_;  // any valid frame is traffic for the watchdog
  if (halted_) {
    halted_ = false;
    spdlog::info("sim pioneer: traffic again at t = {:.3f} s, resuming the setpoint", now_ * 1e-9);
  }
  auto c = arcos::parse_command(p);
  if (!c) {
    ++counters_.bad_arguments;
    spdlog::debug("sim pioneer: rejected: {}", c.error());
    return;
  }
  if (open_) handle_open(*c);
  else handle_closed(*c, p);
}

void ArcosServer::handle_closed(const arcos::Command& c, const arcos::Packet& p) {
  const bool bare = c.arg == arcos::Command::Arg::None;
  if (c.number == arcos::kSync0 && bare) {
    send(p);  // echoed verbatim
    sync_ = 1;
  } else if (c.number == arcos::kSync1 && bare && sync_ == 1) {
    send(p);
    sync_ = 2;
  } else if (c.number == arcos::kSync2 && bare && sync_ == 2) {
    send(arcos::build_sync2(info_));
    sync_ = 3;
  } else if (c.number == static_cast<uint8_t>(arcos::Cmd::Open) && sync_ == 3) {
    open_ = true;
    motors_ = false;  // motors come up disabled
    reset_motion();
    next_sip_ = now_ + sip_period_ns_;
    spdlog::info("sim pioneer: OPEN at t = {:.3f} s, SIPs every {:.0f} ms", now_ * 1e-9, sip_period_ns_ * 1e-6);
  } else {
    ++counters_.ignored;
    if (c.number <= arcos::kSync2) sync_ = 0;  // out of order: the client must start again at SYNC0
    return;
  }
  ++counters_.commands;
}

void ArcosServer::handle_open(const arcos::Command& c) {
  using arcos::Cmd;
  const double mm = 1e-3;
  const int v = c.value;
  DriveLimits& lim = drive_.limits;
  const RobotSpec& top = scenario_.robot;
  switch (static_cast<Cmd>(c.number)) {
    case Cmd::Pulse: break;
    case Cmd::Open: ++counters_.ignored; return;  // already open
    case Cmd::Close:
      open_ = false;
      motors_ = false;
      sonar_ = false;
      sync_ = 0;
      reset_motion();
      spdlog::info("sim pioneer: CLOSE at t = {:.3f} s", now_ * 1e-9);
      break;
    case Cmd::Enable: motors_ = v != 0; break;
    case Cmd::SetA:
      if (v > 0) lim.trans_accel = v * mm;
      else if (v < 0) lim.trans_decel = -v * mm;
      break;
    case Cmd::SetV: lim.max_vel = std::clamp(v * mm, 0.0, top.max_vel); break;
    case Cmd::SetO: drive_.reset_odometry(); break;
    case Cmd::Move:
      trans_mode_ = TransMode::Move;
      move_target_ = v * mm;
      move_start_ = drive_.distance();
      break;
    case Cmd::Rotate:
    case Cmd::RVel:
      if (trans_mode_ == TransMode::Wheels) trans_mode_ = TransMode::Velocity, v_set_ = 0.5 * (left_set_ + right_set_);
      rot_mode_ = RotMode::Velocity;
      w_set_ = deg2rad(v);
      break;
    case Cmd::SetRv: lim.max_rvel = std::clamp(deg2rad(v), 0.0, top.max_rvel); break;
    case Cmd::Vel:
      if (trans_mode_ == TransMode::Wheels) rot_mode_ = RotMode::Velocity, w_set_ = (right_set_ - left_set_) / drive_.track();
      trans_mode_ = TransMode::Velocity;
      v_set_ = v * mm;
      break;
    case Cmd::Head:
      rot_mode_ = RotMode::Heading;
      heading_target_ = wrap_angle(deg2rad(v));
      break;
    case Cmd::DHead:
      rot_mode_ = RotMode::Heading;
      heading_target_ = wrap_angle(drive_.odometry().theta + deg2rad(v));
      break;
    case Cmd::SetRa:
      if (v > 0) lim.rot_accel = deg2rad(v);
      else if (v < 0) lim.rot_decel = deg2rad(-v);
      break;
    case Cmd::Sonar: sonar_ = v != 0; break;
    case Cmd::BumpStall:
    case Cmd::HostBaud: break;  // nothing to simulate (a pty has no baud rate)
    case Cmd::Stop: reset_motion(); break;
    case Cmd::Vel2: {
      int l = 0, r = 0;
      arcos::unpack_vel2(v, l, r);
      trans_mode_ = TransMode::Wheels;
      left_set_ = l * params_.vel2_divisor * mm;
      right_set_ = r * params_.vel2_divisor * mm;
      break;
    }
    case Cmd::EStop:
      reset_motion();
      drive_.emergency_stop();
      break;
    case Cmd::Reset:
      open_ = motors_ = sonar_ = false;
      sync_ = 0;
      reset_motion();
      drive_.reset_odometry();
      spdlog::info("sim pioneer: RESET at t = {:.3f} s", now_ * 1e-9);
      break;
    default: ++counters_.ignored; return;
  }
  ++counters_.commands;
}

void ArcosServer::targets(double& v, double& w) {
  v = w = 0.0;
  if (!open_ || !motors_ || halted_) return;
  const DriveLimits& lim = drive_.limits;
  switch (trans_mode_) {
    case TransMode::Velocity: v = v_set_; break;
    case TransMode::Wheels:
      v = 0.5 * (left_set_ + right_set_);
      w = (right_set_ - left_set_) / drive_.track();
      return;
    case TransMode::Move: {
      const double left = move_target_ - (drive_.distance() - move_start_);
      if (std::abs(left) < 0.5e-3) {
        trans_mode_ = TransMode::Velocity;
        v_set_ = 0.0;
      } else {
        // Braking curve at 80 % of the deceleration, so that the limited ramp can follow it.
        v = std::copysign(std::min(lim.max_vel, std::sqrt(1.6 * lim.trans_decel * std::abs(left))), left);
      }
      break;
    }
  }
  switch (rot_mode_) {
    case RotMode::Velocity: w = w_set_; break;
    case RotMode::Heading: {
      const double err = wrap_angle(heading_target_ - drive_.odometry().theta);
      if (std::abs(err) < deg2rad(0.1)) {
        rot_mode_ = RotMode::Velocity;
        w_set_ = 0.0;
      } else {
        w = std::copysign(std::min(lim.max_rvel, std::sqrt(1.6 * lim.rot_decel * std::abs(err))), err);
      }
      break;
    }
  }
}

void ArcosServer::step(int64_t now_ns) {
  while (now_ < now_ns) {
    int64_t next = std::min(now_ns, now_ + kMaxSubstepNs);
    if (open_) next = std::min(next, next_sip_);
    if (open_ && !halted_ && now_ - last_rx_ >= watchdog_ns_) {
      halted_ = true;
      ++counters_.watchdog_halts;
      spdlog::warn("sim pioneer: watchdog: no client packet for {:.1f} s, robot halted", scenario_.robot.watchdog);
    }
    double v = 0.0, w = 0.0;
    targets(v, w);
    // One noise draw per wheel and SIP period of simulated time (so it does not depend on step sizes).
    const uint64_t tick = static_cast<uint64_t>(now_ / sip_period_ns_);
    const double sigma = scenario_.robot.odometry_noise;
    const double nl = sigma > 0 ? sigma * rnd::normal(rnd::hash({scenario_.seed, 0x0D0ull, tick, 0})) : 0.0;
    const double nr = sigma > 0 ? sigma * rnd::normal(rnd::hash({scenario_.seed, 0x0D0ull, tick, 1})) : 0.0;
    const uint64_t before = drive_.collisions();
    drive_.step(double(next - now_) * 1e-9, v, w, open_ && motors_, nl, nr);
    if (drive_.collisions() != before) {
      counters_.collisions = drive_.collisions();
      spdlog::warn("sim pioneer: collision with {} at ({:.2f}, {:.2f}), t = {:.3f} s: wheels stalled",
                   drive_.touching(), drive_.true_pose().x, drive_.true_pose().y, next * 1e-9);
    }
    stalled_since_sip_ = stalled_since_sip_ || drive_.stalled();
    now_ = next;
    if (open_ && now_ >= next_sip_) {
      send_sip();
      next_sip_ += sip_period_ns_;
    }
  }
}

void ArcosServer::send_sip() {
  const Pose2& odo = drive_.odometry();
  const double vel_mm = 1e3 / params_.vel_conv;
  arcos::Sip& s = sip_;
  s.moving = drive_.v() != 0.0 || drive_.w() != 0.0;
  s.xpos = static_cast<uint16_t>(std::llround(odo.x * 1e3 / params_.dist_conv) & 0x7FFF);
  s.ypos = static_cast<uint16_t>(std::llround(odo.y * 1e3 / params_.dist_conv) & 0x7FFF);
  s.thpos = clamp16(odo.theta / params_.angle_conv);
  s.left_vel = clamp16(drive_.left_speed() * vel_mm);
  s.right_vel = clamp16(drive_.right_speed() * vel_mm);
  const auto battery = static_cast<uint8_t>(std::clamp(std::lround(scenario_.robot.battery * 10.0), 0l, 255l));
  s.battery = battery;
  const bool stall = stalled_since_sip_ || drive_.stalled();
  s.stall_bumpers_lo = stall ? 1 : 0;  // left wheel stall
  s.stall_bumpers_hi = stall ? 1 : 0;  // right wheel stall
  s.control = rot_mode_ == RotMode::Heading ? clamp16(heading_target_ / params_.angle_conv) : 0;
  s.flags = motors_ ? 1 : 0;
  s.compass = 0;
  s.sonars.clear();
  if (sonar_) {
    const robot::Chassis& body = robot::kP3dx;  // the body CollisionWorld moves
    const Pose2& pose = drive_.true_pose();
    constexpr int kPerSip = 3;
    for (int ring = 0; ring < 2; ++ring)
      for (int k = 0; k < kPerSip; ++k) {
        const int n = sonar_next_[ring];
        sonar_next_[ring] = ring * 8 + (n - ring * 8 + 1) % 8;
        const robot::SonarUnit& u = body.sonars[size_t(n)];
        const Eigen::Vector2d at = pose * Eigen::Vector2d(u.x, u.y);
        double range = robot::kSonarMaxRangeM;
        for (int r = -2; r <= 2; ++r) {
          const double a = pose.theta + u.heading + robot::kSonarHalfBeamRad * r / 2.0;
          range = std::min(range, world_.ray(at, Eigen::Vector2d(std::cos(a), std::sin(a)), robot::kSonarMaxRangeM));
        }
        const double units = std::round(range * 1e3 / params_.range_conv);
        s.sonars.push_back({static_cast<uint8_t>(n), static_cast<uint16_t>(std::clamp(units, 0.0, 65535.0))});
      }
  }
  s.grip_state = 0, s.anport = 0, s.analog = 0, s.digin = 0xFF, s.digout = 0;
  s.battery_x10 = static_cast<uint16_t>(battery);
  s.charge_state = 0;
  s.rot_vel = clamp16(rad2deg(drive_.w()) * 10.0);
  send(arcos::build_sip(s));
  ++counters_.sips_sent;
  stalled_since_sip_ = false;
}

}  // namespace mrnav::sim
