#include "mrnav/robot/arcos_client.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

namespace mrnav::robot {

using arcos::Cmd;
using arcos::Packet;

namespace {
constexpr int64_t kMs = 1'000'000;
bool is_sip(uint8_t type) { return type == arcos::kSipStopped || type == arcos::kSipMoving; }
}  // namespace

const char* to_string(ConnectState s) {
  switch (s) {
    case ConnectState::Idle: return "idle";
    case ConnectState::Syncing: return "syncing";
    case ConnectState::Draining: return "draining";
    case ConnectState::Opening: return "opening";
    case ConnectState::Connected: return "connected";
    case ConnectState::Failed: return "failed";
  }
  return "?";
}

ArcosClient::ArcosClient(std::unique_ptr<ByteStream> stream, ArcosClientOptions options)
    : stream_(std::move(stream)), options_(std::move(options)) {
  // A SIP's reading count is one byte: with room for 255 the motor thread never allocates here.
  sip_.sonars.reserve(255);
  params_ = arcos::params_for_subclass(options_.fallback_subclass).value_or(*arcos::params_for_subclass("p3dx-sh"));
}

ArcosClient::Counters ArcosClient::counters() const {
  Counters c = counters_;
  c.reader = reader_.counters();
  return c;
}

// ---------------------------------------------------------------------------------------------------
// Handshake

void ArcosClient::send_sync(uint8_t n, int64_t now_ns) {
  awaiting_ = n;
  deadline_ns_ = now_ns + int64_t{options_.sync_timeout_ms} * kMs;
  send(arcos::command(n), now_ns);
}

void ArcosClient::restart_sync(int64_t now_ns) {
  stream_->flush_input();
  reader_.discard_partial();
  connect_state_ = ConnectState::Syncing;
  send_sync(arcos::kSync0, now_ns);
}

void ArcosClient::start_connect(int64_t now_ns) {
  attempts_ = 0;
  baud_index_ = 0;
  failure_.clear();
  odometry_.reset();
  state_ = RobotState{};
  if (stream_->is_serial() && !options_.bauds.empty()) stream_->set_baud(options_.bauds[0]);
  // A robot still open from a session that died (SIGKILL, a crash) may have halted on its watchdog and
  // resumes its old setpoint on any traffic: the first bytes it gets from us are a stop. A closed robot
  // ignores them (its wait state answers only sync packets).
  send(arcos::command_int(Cmd::Vel, 0), now_ns);
  send(arcos::command_int(Cmd::RVel, 0), now_ns);
  restart_sync(now_ns);
}

void ArcosClient::fail(std::string why) {
  connect_state_ = ConnectState::Failed;
  failure_ = std::move(why);
}

ConnectState ArcosClient::step_connect(int64_t now_ns) {
  if (connect_state_ == ConnectState::Connected || connect_state_ == ConnectState::Failed ||
      connect_state_ == ConnectState::Idle)
    return connect_state_;
  if (!poll(now_ns)) {
    fail(fmt::format("{} during the handshake: {}", stream_->name(), link_error_));
    return connect_state_;
  }
  if (connect_state_ == ConnectState::Connected || connect_state_ == ConnectState::Failed) return connect_state_;
  if (now_ns < deadline_ns_) return connect_state_;

  switch (connect_state_) {
    case ConnectState::Syncing:
      ++counters_.sync_timeouts;
      if (++attempts_ >= options_.sync_attempts) {
        fail(fmt::format("no reply to SYNC{} from the robot on {} after {} attempts of {} ms: is it powered, "
                         "on this port, at this baud?",
                         awaiting_, stream_->name(), attempts_, options_.sync_timeout_ms));
        break;
      }
      if (stream_->is_serial() && options_.bauds.size() > 1) {
        baud_index_ = (baud_index_ + 1) % options_.bauds.size();
        stream_->set_baud(options_.bauds[baud_index_]);
        spdlog::debug("robot: no reply to SYNC{}, trying {} baud", awaiting_, options_.bauds[baud_index_]);
      } else {
        spdlog::debug("robot: no reply to SYNC{} within {} ms, resyncing", awaiting_, options_.sync_timeout_ms);
      }
      restart_sync(now_ns);
      break;
    case ConnectState::Draining:
      if (++attempts_ >= options_.sync_attempts) {
        fail(fmt::format("the robot on {} kept sending SIPs after CLOSE", stream_->name()));
        break;
      }
      restart_sync(now_ns);
      break;
    case ConnectState::Opening:
      fail(fmt::format("the robot on {} synced but sent no SIP within {} ms of OPEN", stream_->name(),
                       options_.first_sip_timeout_ms));
      break;
    default: break;
  }
  return connect_state_;
}

Expected<> ArcosClient::connect(const Clock& clock) {
  start_connect(clock.now_ns());
  for (;;) {
    const int64_t now = clock.now_ns();
    const ConnectState s = step_connect(now);
    if (s == ConnectState::Connected) return {};
    if (s == ConnectState::Failed) return mrnav::fail(failure_);
    const int64_t wait_ms = std::clamp<int64_t>((deadline_ns_ - now) / kMs + 1, 1, 50);
    stream_->wait_readable(static_cast<int>(wait_ms));
  }
}

void ArcosClient::after_sync2(const Packet& p, int64_t now_ns) {
  auto info = arcos::parse_sync2(p);
  if (!info) {
    ++counters_.sync_restarts;
    ++attempts_;
    restart_sync(now_ns);
    return;
  }
  info_ = *info;
  const std::string& wanted = options_.subclass.empty() ? info_.subclass : options_.subclass;
  if (auto params = arcos::params_for_subclass(wanted)) {
    params_ = *params;
  } else {
    spdlog::warn("robot: no conversion factors for subclass '{}', using {}'s", wanted, params_.subclass);
  }
  spdlog::info("robot synced on {}: name '{}', class '{}', subclass '{}' (factors of {})", stream_->name(), info_.name,
               info_.robot_class, info_.subclass, params_.subclass);
  send(arcos::command(Cmd::Open), now_ns);
  if (options_.enable_motors) send(arcos::command_int(Cmd::Enable, 1), now_ns);
  send(arcos::command_int(Cmd::Sonar, options_.sonar ? 1 : 0), now_ns);
  if (options_.max_vel_mm_s > 0) send(arcos::command_int(Cmd::SetV, options_.max_vel_mm_s), now_ns);
  if (options_.max_rvel_deg_s > 0) send(arcos::command_int(Cmd::SetRv, options_.max_rvel_deg_s), now_ns);
  if (options_.accel_mm_s2 > 0) send(arcos::command_int(Cmd::SetA, options_.accel_mm_s2), now_ns);
  if (options_.decel_mm_s2 > 0) send(arcos::command_int(Cmd::SetA, -options_.decel_mm_s2), now_ns);
  if (options_.rot_accel_deg_s2 > 0) send(arcos::command_int(Cmd::SetRa, options_.rot_accel_deg_s2), now_ns);
  // Whatever setpoint an earlier session left is cleared before anything else moves the robot.
  send_velocity(0.0, 0.0, now_ns);
  connect_state_ = ConnectState::Opening;
  deadline_ns_ = now_ns + int64_t{options_.first_sip_timeout_ms} * kMs;
}

// ---------------------------------------------------------------------------------------------------
// Input

bool ArcosClient::poll(int64_t now_ns) {
  if (!link_ok()) return false;
  uint8_t buf[512];
  for (;;) {
    const IoResult r = stream_->read(buf, 0);
    if (r.status == IoStatus::Timeout) break;
    if (!r.ok()) {
      link_failed(r, "reading");
      return false;
    }
    ingest(std::span<const uint8_t>(buf, r.bytes), now_ns);
    if (r.bytes < sizeof buf) break;
  }
  return true;
}

void ArcosClient::ingest(std::span<const uint8_t> bytes, int64_t now_ns) {
  if (bytes.empty()) return;
  counters_.bytes_received += bytes.size();
  // ARIA drops a frame whose bytes stop for more than 100 ms: a lost byte would otherwise make the reader
  // wait for a count that swallows the next good packet.
  if (reader_.has_partial() && now_ns - last_byte_ns_ > options_.mid_packet_gap_ns) reader_.discard_partial();
  last_byte_ns_ = now_ns;
  reader_.feed(bytes);
  while (auto p = reader_.next()) {
    last_rx_ns_ = now_ns;
    handle(*p, now_ns);
  }
}

void ArcosClient::handle(const Packet& p, int64_t now_ns) {
  const uint8_t type = p.type();
  if ((type == arcos::kResetPacket || type == arcos::kMaintenancePacket) &&
      (connect_state_ == ConnectState::Opening || connect_state_ == ConnectState::Connected)) {
    // ARIA drops the connection on these too: the controller restarted and forgot the session.
    if (link_error_.empty())
      link_error_ = fmt::format("the robot's microcontroller reset (packet 0x{:02X}{})", type,
                                type == arcos::kMaintenancePacket ? ", maintenance mode" : "");
    return;
  }
  switch (connect_state_) {
    case ConnectState::Syncing:
      if (is_sip(type)) {
        // Still open from an earlier session: close it, let the SIPs stop, then sync afresh.
        ++counters_.still_open_recoveries;
        spdlog::info("robot on {} is still open from an earlier session: stop, CLOSE, drain, resync", stream_->name());
        send(arcos::command_int(Cmd::Vel, 0), now_ns);
        send(arcos::command_int(Cmd::RVel, 0), now_ns);
        send(arcos::command(Cmd::Close), now_ns);
        connect_state_ = ConnectState::Draining;
        deadline_ns_ = now_ns + int64_t{options_.drain_ms} * kMs;
        return;
      }
      if (type != awaiting_) {
        ++counters_.sync_restarts;
        if (++attempts_ >= options_.sync_attempts) {
          fail(fmt::format("robot on {}: the handshake kept failing (last reply type 0x{:02X} while waiting "
                           "for SYNC{})",
                           stream_->name(), type, awaiting_));
          return;
        }
        restart_sync(now_ns);
        return;
      }
      if (type == arcos::kSync0) send_sync(arcos::kSync1, now_ns);
      else if (type == arcos::kSync1) send_sync(arcos::kSync2, now_ns);
      else after_sync2(p, now_ns);
      return;
    case ConnectState::Draining:
      return;  // everything until the drain ends is from the old session
    case ConnectState::Opening:
      if (is_sip(type)) {
        handle_sip(p, now_ns);
        if (state_.sips > 0) connect_state_ = ConnectState::Connected;
      } else {
        ++counters_.other_packets;
      }
      return;
    case ConnectState::Connected:
      if (is_sip(type)) handle_sip(p, now_ns);
      else ++counters_.other_packets;
      return;
    case ConnectState::Idle:
    case ConnectState::Failed:
      ++counters_.other_packets;
      return;
  }
}

void ArcosClient::handle_sip(const Packet& p, int64_t now_ns) {
  auto parsed = arcos::parse_sip(p, sip_);
  if (!parsed) {
    ++counters_.bad_sips;
    return;
  }
  odometry_.update(sip_, params_);
  RobotState& s = state_;
  s.t_ns = now_ns;
  ++s.sips;
  s.odometry = Pose2{odometry_.x(), odometry_.y(), odometry_.theta()};
  const double l = sip_.left_vel * params_.vel_conv, r = sip_.right_vel * params_.vel_conv;  // mm/s
  s.v_mps = 0.5 * (l + r) * 1e-3;
  s.left_mps = l * 1e-3, s.right_mps = r * 1e-3;
  s.w_radps = sip_.rot_vel ? deg2rad(*sip_.rot_vel * 0.1) : 0.5 * (r - l) * params_.diff_conv;
  s.battery_v = (sip_.battery_x10 ? *sip_.battery_x10 : sip_.battery) * 0.1;
  s.moving = sip_.moving;
  s.motors_enabled = sip_.motors_enabled();
  s.left_stall = sip_.left_stall();
  s.right_stall = sip_.right_stall();
  s.front_bumpers = sip_.front_bumpers();
  s.rear_bumpers = sip_.rear_bumpers();
  s.flags = sip_.flags;
  for (const auto& echo : sip_.sonars)
    if (echo.number < kMaxSonars) s.sonar[echo.number] = {double(echo.range) * params_.range_conv * 1e-3, now_ns};
}

// ---------------------------------------------------------------------------------------------------
// Output

void ArcosClient::link_failed(const IoResult& r, const char* doing) {
  io_failed_ = true;
  if (!link_error_.empty()) return;
  link_error_ = fmt::format("serial link {} while {}", describe(r), doing);
}

bool ArcosClient::send(const Packet& p, int64_t now_ns) {
  if (io_failed_) return false;
  const IoResult r = stream_->write(p.bytes(), options_.write_timeout_ms);
  counters_.bytes_sent += r.bytes;
  if (r.ok()) {
    ++counters_.commands_sent;
    last_tx_ns_ = now_ns;
    return true;
  }
  ++counters_.write_failures;
  write_fault_ = true;
  if (r.status == IoStatus::Closed || r.status == IoStatus::Error) link_failed(r, "writing");
  return false;
}

std::pair<int, int> ArcosClient::velocity_units(double v_mps, double w_radps) const {
  if (!std::isfinite(v_mps) || !std::isfinite(w_radps)) v_mps = w_radps = 0.0;
  if (options_.drive == DriveMode::VelRvel)
    return {static_cast<int>(std::lround(std::clamp(v_mps * 1000.0, -32767.0, 32767.0))),
            static_cast<int>(std::lround(std::clamp(rad2deg(w_radps), -32767.0, 32767.0)))};
  // (R - L) / 2 * DiffConvFactor = w  =>  R, L = v +- w / DiffConvFactor (mm/s).
  const double v = v_mps * 1000.0, d = w_radps / params_.diff_conv;
  const double div = params_.vel2_divisor;
  return {static_cast<int>(std::clamp(std::lround((v - d) / div), -128L, 127L)),
          static_cast<int>(std::clamp(std::lround((v + d) / div), -128L, 127L))};
}

bool ArcosClient::send_velocity(double v_mps, double w_radps, int64_t now_ns) {
  const auto [a, b] = velocity_units(v_mps, w_radps);
  bool ok;
  if (options_.drive == DriveMode::VelRvel) {
    ok = send(arcos::command_int(Cmd::Vel, a), now_ns);
    ok = send(arcos::command_int(Cmd::RVel, b), now_ns) && ok;
  } else {
    ok = send(arcos::vel2(a, b), now_ns);
  }
  if (ok) sent_ = Sent{true, a, b, now_ns};
  return ok;
}

bool ArcosClient::pulse(int64_t now_ns) { return send(arcos::command(Cmd::Pulse), now_ns); }

bool ArcosClient::shutdown(int64_t now_ns) {
  bool ok = send_velocity(0.0, 0.0, now_ns);
  ok = send(arcos::command(Cmd::Stop), now_ns) && ok;
  ok = send(arcos::command(Cmd::Close), now_ns) && ok;
  connect_state_ = ConnectState::Idle;
  return ok;
}

}  // namespace mrnav::robot
