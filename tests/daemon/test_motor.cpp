// The motor loop, stepped on simulated time against a scripted robot (deterministic), and the motor
// thread on a real clock against the fake ARCOS server over a pty (the 250 ms stop requirement).
#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <algorithm>
#include <cmath>
#include <thread>

#include <gtest/gtest.h>
#include <spdlog/sinks/ringbuffer_sink.h>
#include <spdlog/spdlog.h>

#include "fake_pioneer.hpp"
#include "mrnav/core/geometry.hpp"
#include "mrnav/core/log.hpp"
#include "mrnav/pipeline/motor.hpp"
#include "mrnav/pipeline/stage_profile.hpp"
#include "scripted_robot.hpp"

using namespace mrnav;
using namespace mrnav::pipeline;
using robot::arcos::Command;

namespace {

constexpr int64_t kMs = 1'000'000;

// The driver's end of the link with faults on demand: the next write goes out half and times out, every
// write times out (EAGAIN for ever), or every write fails with EIO. A timed-out write costs the driver's
// write timeout on the simulated clock, as it would on a real one.
class FaultyStream final : public robot::ByteStream {
 public:
  enum class Mode { None, HalfOnce, AgainForever, Eio };
  explicit FaultyStream(std::unique_ptr<robot::ByteStream> inner) : inner_(std::move(inner)) {}
  Mode mode = Mode::None;
  int64_t* clock = nullptr;  // the simulated clock a timed-out write advances
  robot::IoResult read(std::span<uint8_t> out, int timeout_ms) override { return inner_->read(out, timeout_ms); }
  robot::IoResult write(std::span<const uint8_t> bytes, int timeout_ms) override {
    switch (mode) {
      case Mode::None: return inner_->write(bytes, timeout_ms);
      case Mode::HalfOnce: {
        mode = Mode::None;
        const auto r = inner_->write(bytes.first(bytes.size() / 2), timeout_ms);
        *clock += int64_t{timeout_ms} * kMs;
        return {robot::IoStatus::Timeout, r.bytes, 0};
      }
      case Mode::AgainForever: *clock += int64_t{timeout_ms} * kMs; return {robot::IoStatus::Timeout, 0, 0};
      case Mode::Eio: return {robot::IoStatus::Error, 0, EIO};
    }
    return {};
  }
  bool wait_readable(int timeout_ms) override { return inner_->wait_readable(timeout_ms); }
  int poll_fd() const override { return inner_->poll_fd(); }
  bool set_baud(int) override { return false; }
  bool is_serial() const override { return false; }
  void flush_input() override { inner_->flush_input(); }
  const std::string& name() const override { return inner_->name(); }

 private:
  std::unique_ptr<robot::ByteStream> inner_;
};

test::ScriptedConnection faulty_connection(FaultyStream*& faulty) {
  auto pair = robot::make_stream_pair();
  auto wrapped = std::make_unique<FaultyStream>(std::move(pair.a));
  faulty = wrapped.get();
  return test::connect_scripted(std::move(wrapped), std::move(pair.b));
}

struct Rig {
  FaultyStream* faulty = nullptr;
  test::ScriptedConnection c;
  Latest<MotorCommand> commands;
  Latest<robot::RobotState> odometry;
  MotorOptions options;
  std::unique_ptr<MotorLoop> loop;
  std::vector<std::pair<int64_t, Command>> sent;  // (time, command) as the robot received them
  int64_t last_sip = 0;
  uint8_t stall_lo = 0, stall_hi = 0;
  std::vector<robot::arcos::SonarReading> sonars;  // carried by every SIP

  // The robot's wheels follow VEL and RVEL (mm/s, deg/s) unless it ignores VEL 0: at once, or with
  // ramp_mm_s2 > 0 at that rate, a step per SIP.
  int wheel_v = 0, wheel_w = 0, target_v = 0, target_w = 0;
  bool ignores_stop = false;
  int ramp_mm_s2 = 0, turn_ramp_deg_s2 = 0;

  explicit Rig(MotorOptions o = {}, bool with_faults = false)
      : c(with_faults ? faulty_connection(faulty) : test::connect_scripted()), options(o) {
    if (faulty) faulty->clock = &c.now;
    loop = std::make_unique<MotorLoop>(*c.pioneer, commands, odometry, options);
  }
  void take_commands() {
    for (const auto& cmd : c.robot.commands()) {
      sent.emplace_back(now(), cmd);
      if (cmd.number == 11 && !(ignores_stop && cmd.value == 0)) target_v = cmd.value;
      if (ramp_mm_s2 == 0) wheel_v = target_v;
      if (cmd.number == 21 && !(ignores_stop && cmd.value == 0)) target_w = cmd.value;
      if (turn_ramp_deg_s2 == 0) wheel_w = target_w;
    }
  }
  int64_t& now() { return c.now; }
  // Runs the loop as the motor thread would: at each returned deadline (at most 100 ms apart), or every
  // `tick` when the test wants input handled more often, until `until`.
  // The robot sends a SIP every 100 ms of simulated time, as ARCOS does.
  void run_until(int64_t until, int64_t tick = 100 * kMs) {
    while (now() < until) {
      if (now() - last_sip >= 100 * kMs) {
        sip();
        last_sip = now();
      }
      const auto s = loop->step(now());
      ASSERT_TRUE(s.link_ok) << loop->link_failure();
      take_commands();
      now() = std::min({std::max(s.next_ns, now() + 1), now() + tick, until});
    }
    loop->step(now());
    take_commands();
  }
  // Steps like run_until, and returns when the loop reports the link lost (its time) or at `until` (-1).
  int64_t run_until_lost(int64_t until, int64_t tick = 100 * kMs) {
    while (now() < until) {
      if (now() - last_sip >= 100 * kMs) {
        sip();
        last_sip = now();
      }
      const auto s = loop->step(now());
      take_commands();
      if (!s.link_ok) return now();
      now() = std::min({std::max(s.next_ns, now() + 1), now() + tick, until});
    }
    return -1;
  }
  // Every VEL sent in [from, to) with this value.
  std::vector<int64_t> vels(int value, int64_t from, int64_t to) const {
    std::vector<int64_t> out;
    for (const auto& [t, cmd] : sent)
      if (t >= from && t < to && cmd.number == 11 && cmd.value == value) out.push_back(t);
    return out;
  }
  void post(double v, double w, uint64_t frame = 1) {
    MotorCommand m;
    m.v_mps = v, m.w_radps = w;
    m.issued_ns = now();
    m.source = {frame, now() - 30 * kMs};
    commands.write(m);
  }
  void sip() {
    if (ramp_mm_s2 > 0) wheel_v += std::clamp(target_v - wheel_v, -ramp_mm_s2 / 10, ramp_mm_s2 / 10);
    if (turn_ramp_deg_s2 > 0) wheel_w += std::clamp(target_w - wheel_w, -turn_ramp_deg_s2 / 10, turn_ramp_deg_s2 / 10);
    auto s = test::sample_sip();
    const double half = deg2rad(wheel_w) / 0.0056;  // (R - L) / 2 * DiffConvFactor = w (p3dx-sh)
    s.left_vel = static_cast<int16_t>(std::lround(wheel_v - half));
    s.right_vel = static_cast<int16_t>(std::lround(wheel_v + half));
    s.stall_bumpers_lo = stall_lo, s.stall_bumpers_hi = stall_hi;
    s.sonars = sonars;
    c.robot.send(robot::arcos::build_sip(s));
  }
  void sip(uint8_t lo, uint8_t hi) {
    stall_lo = lo, stall_hi = hi;
    sip();
  }
  // The first VEL sent at or after `after` with this value, or -1.
  int64_t first_vel(int value, int64_t after = 0) const { return first(11, value, after); }
  int64_t first(int number, int value, int64_t after) const {
    for (const auto& [t, cmd] : sent)
      if (t >= after && cmd.number == number && cmd.value == value) return t;
    return -1;
  }
  // The last VEL sent, or -99999.
  int last_vel() const {
    for (auto it = sent.rbegin(); it != sent.rend(); ++it)
      if (it->second.number == 11) return it->second.value;
    return -99999;
  }
  // With nothing in sight (every transducer at 5000 mm), a command of 0.3 m/s goes out as it is.
  void drive_in_the_clear() {
    sonar_echo();
    sip();
    post(0.3, 0.0);
    run_until(now() + 30 * kMs, kMs);
    EXPECT_GE(first_vel(300), 0);
  }
  // Every transducer of both rings without an echo (5000 mm), then `n` at `mm`.
  void sonar_echo(int n = -1, uint16_t mm = 5000) {
    sonars.clear();
    for (uint8_t i = 0; i < 16; ++i) sonars.push_back({i, i == n ? mm : uint16_t(5000)});
  }
};

// The sonar guard's options in these tests: stop 0.4 m from the body (decel 0.5 m/s^2, max age 1 s).
MotorOptions guarded() {
  MotorOptions o;
  o.sonar_stop_m = 0.4;
  return o;
}

TEST(MotorLoop, PulsesKeepTheWatchdogFedWhileNoCommandComes) {
  Rig rig;
  const int64_t start = rig.now();
  rig.run_until(start + 3000 * kMs);
  // Gaps between any two packets the robot received stay under the 500 ms rule.
  int64_t last = start;
  int pulses = 0;
  for (const auto& [t, cmd] : rig.sent) {
    EXPECT_LE(t - last, 500 * kMs) << "silence before command " << int(cmd.number);
    last = t;
    pulses += cmd.number == 0;
  }
  EXPECT_LE(rig.now() - last, 500 * kMs);
  EXPECT_GE(pulses, 5);
  EXPECT_EQ(rig.loop->stop_reason(), StopReason::NoCommand);
}

TEST(MotorLoop, CommandsAreClampedAndSent) {
  MotorOptions o;
  o.max_v_mps = 0.4;
  o.max_w_radps = 0.5;
  Rig rig(o);
  rig.post(0.25, 0.2);
  const int64_t posted = rig.now();
  rig.run_until(rig.now() + 30 * kMs, kMs);
  ASSERT_GE(rig.sent.size(), 2u);
  // The handshake's own VEL 0 went out just before: the change waits out the 20 ms minimum interval.
  EXPECT_LE(rig.sent[0].first - posted, 20 * kMs);
  EXPECT_EQ(rig.sent[0].second.number, 11);
  EXPECT_EQ(rig.sent[0].second.value, 250);
  EXPECT_EQ(rig.sent[1].second.number, 21);
  EXPECT_EQ(rig.sent[1].second.value, 11);  // 0.2 rad/s
  rig.post(3.0, -9.0);
  rig.run_until(rig.now() + 30 * kMs, kMs);
  EXPECT_GE(rig.first_vel(400), 0) << "clamped to max_v";
  bool rvel_clamped = false;
  for (const auto& [t, cmd] : rig.sent) rvel_clamped |= cmd.number == 21 && cmd.value == -29;  // -0.5 rad/s
  EXPECT_TRUE(rvel_clamped);
  // Non-finite commands become a stop, never garbage on the wire.
  rig.post(std::nan(""), 0.1);
  rig.run_until(rig.now() + 30 * kMs, kMs);
  EXPECT_EQ(rig.loop->commanded_v(), 0.0);
}

TEST(MotorLoop, StaleCommandStopsTheRobotWithin250ms) {
  Rig rig;
  // The pipeline sends 0.3 m/s every 50 ms for a while, then stops mid-run.
  int64_t last_command = 0;
  for (int i = 0; i < 20; ++i) {
    rig.post(0.3, 0.0, uint64_t(i + 1));
    last_command = rig.now();
    rig.run_until(rig.now() + 50 * kMs, 10 * kMs);
  }
  ASSERT_GE(rig.first_vel(300), 0);
  rig.run_until(rig.now() + 1000 * kMs);  // nothing more arrives; the loop sleeps until its deadlines
  const int64_t stop = rig.first_vel(0, last_command);
  ASSERT_GE(stop, 0) << "no stop sent";
  EXPECT_LE(stop - last_command, 250 * kMs) << "stop after " << ns_to_ms(stop - last_command) << " ms";
  EXPECT_GE(stop - last_command, 200 * kMs) << "stopped before the timeout";
  EXPECT_EQ(rig.loop->stop_reason(), StopReason::Stale);
  // And commands resume the robot.
  rig.post(0.2, 0.0, 99);
  const int64_t resumed = rig.now();
  rig.run_until(rig.now() + 20 * kMs, kMs);
  EXPECT_GE(rig.first_vel(200, resumed), 0);
}

// Staleness is measured against the frame too: a fresh command from a frame captured 1.5 s ago (the
// pipeline fell behind; limit 1 s) stops the robot, and so does a stamp in the future, which would never
// go stale by its own clock.
TEST(MotorLoop, OldFramesAndFutureStampsAreStale) {
  Rig rig;
  rig.run_until(2000 * kMs);  // (stamps before the clock's start are not stamps)
  rig.post(0.3, 0.0);
  rig.run_until(rig.now() + 50 * kMs, 10 * kMs);
  ASSERT_EQ(rig.wheel_v, 300);
  MotorCommand m;
  m.v_mps = 0.3;
  m.issued_ns = rig.now();
  m.source = {2, rig.now() - 1500 * kMs};
  rig.commands.write(m);
  rig.run_until(rig.now() + 20 * kMs, 10 * kMs);
  EXPECT_EQ(rig.loop->stop_reason(), StopReason::Stale);
  EXPECT_EQ(rig.wheel_v, 0);

  rig.post(0.3, 0.0, 3);
  rig.run_until(rig.now() + 50 * kMs, 10 * kMs);
  ASSERT_EQ(rig.wheel_v, 300);
  m.issued_ns = rig.now() + 5000 * kMs;  // issued "in 5 s"
  m.source = {4, rig.now() - 30 * kMs};
  rig.commands.write(m);
  rig.run_until(rig.now() + 20 * kMs, 10 * kMs);
  EXPECT_EQ(rig.loop->stop_reason(), StopReason::Stale);
  EXPECT_EQ(rig.wheel_v, 0);
  m.issued_ns = rig.now();
  m.source = {5, rig.now() + 2000 * kMs};  // a frame "from the future"
  rig.commands.write(m);
  rig.run_until(rig.now() + 20 * kMs, 10 * kMs);
  EXPECT_EQ(rig.loop->stop_reason(), StopReason::Stale);
  EXPECT_EQ(rig.wheel_v, 0);
}

TEST(MotorLoop, PipelineFaultStopsAtOnce) {
  Rig rig;
  rig.post(0.3, 0.0);
  rig.run_until(rig.now() + 20 * kMs, kMs);
  rig.post(0.3, 0.0, 2);
  rig.loop->report_fault();
  const int64_t t = rig.now();
  rig.run_until(rig.now() + 5 * kMs, kMs);
  EXPECT_EQ(rig.first_vel(0, t), t) << "stop in the same step";
  EXPECT_EQ(rig.loop->stop_reason(), StopReason::PipelineFault);
  // Two reporters: clearing one fault leaves the other's stop in place.
  rig.loop->report_fault(MotorLoop::kFaultStalled);
  rig.loop->clear_fault();
  rig.post(0.3, 0.0, 3);
  rig.run_until(rig.now() + 30 * kMs, kMs);
  EXPECT_EQ(rig.loop->stop_reason(), StopReason::PipelineFault);
  rig.loop->clear_fault(MotorLoop::kFaultStalled);
  rig.post(0.3, 0.0, 4);
  rig.run_until(rig.now() + 30 * kMs, kMs);
  EXPECT_GE(rig.first_vel(300, t + kMs), 0);
}

TEST(MotorLoop, StallStopsAndBumpersOnlyWhenTheRobotHasThem) {
  Rig rig;
  rig.post(0.3, 0.0);
  rig.run_until(rig.now() + 30 * kMs, kMs);
  // Every bumper bit set (as the real test vector has) on a robot configured without bumpers: drive on.
  rig.sip(0xFE, 0xFE);
  rig.post(0.3, 0.0, 2);
  rig.run_until(rig.now() + 10 * kMs, kMs);
  EXPECT_EQ(rig.loop->stop_reason(), StopReason::None);
  // A wheel stall: stop.
  rig.sip(0x01, 0x00);
  rig.post(0.3, 0.0, 3);
  const int64_t t = rig.now();
  rig.run_until(rig.now() + 10 * kMs, kMs);
  EXPECT_EQ(rig.loop->stop_reason(), StopReason::Stall);
  EXPECT_GE(rig.first_vel(0, t), 0);

  MotorOptions o;
  o.has_bumpers = true;
  Rig bump(o);
  bump.post(0.3, 0.0);
  bump.sip(0x00, 0x02);  // front bumper segment 1
  bump.run_until(bump.now() + 10 * kMs, kMs);
  EXPECT_EQ(bump.loop->stop_reason(), StopReason::Bumper);
}

// The sonar guard (sonar_stop_m 0.4 m, decel 0.5 m/s^2): an echo from sonar 3 (166, 27 mm, 10 degrees)
// at 450 mm is 0.372 m ahead of the front edge (the nearest point of its beam in the corridor): forward
// motion is held, turning and backing away are not; farther echoes cap the speed so that the robot
// could still stop at 0.4 m after the sonar's delay.
TEST(MotorLoop, SonarGuardHoldsTranslationTowardsAnEchoAndLetsItTurn) {
  Rig rig(guarded());
  rig.drive_in_the_clear();
  EXPECT_EQ(rig.loop->sonar_hold(), SonarHold::None);
  rig.post(0.005, 0.0, 20);  // a creep with nothing in sight is not held either
  rig.run_until(rig.now() + 30 * kMs, kMs);
  EXPECT_EQ(rig.loop->sonar_hold(), SonarHold::None);
  EXPECT_EQ(rig.last_vel(), 5);

  rig.sonar_echo(3, 450);
  rig.sip();
  int64_t t = rig.now();
  rig.post(0.3, deg2rad(10.0), 2);  // a gentle arc (1.7 m radius) still meets it
  rig.run_until(rig.now() + 30 * kMs, kMs);
  EXPECT_GE(rig.first_vel(0, t), 0);
  EXPECT_GE(rig.first(21, 10, t), 0) << "RVEL 10 deg/s: the turn goes on";
  EXPECT_EQ(rig.loop->sonar_hold(), SonarHold::Blocked);
  EXPECT_EQ(rig.loop->sonar_holds(), 1u);
  EXPECT_EQ(rig.loop->stop_reason(), StopReason::None);
  EXPECT_EQ(rig.loop->commanded_v(), 0.0);
  t = rig.now();
  rig.post(0.0, deg2rad(30.0), 3);
  rig.run_until(rig.now() + 30 * kMs, kMs);
  EXPECT_GE(rig.first(21, 30, t), 0) << "turning in place is never held";

  t = rig.now();
  rig.post(-0.2, 0.0, 4);
  rig.run_until(rig.now() + 30 * kMs, kMs);
  EXPECT_GE(rig.first_vel(-200, t), 0) << "backing away from it";

  // At 800 mm the beam's edge passes beside the corridor; its nearest sample inside (2.5 degrees apart)
  // is at 15 degrees: 0.729 m ahead, 0.329 m before the stop line, and v T + v^2 / 2a = 0.329 m.
  rig.sonar_echo(3, 800);
  rig.sip();
  t = rig.now();
  rig.post(0.5, 0.0, 5);
  rig.run_until(rig.now() + 30 * kMs, kMs);
  const double d = 0.166 + 0.8 * std::cos(deg2rad(15.0)) - 0.210 - 0.4, a = 0.5, dt = MotorLoop::kSonarDelayS;
  const double cap = -a * dt + std::sqrt(a * a * dt * dt + 2 * a * d);
  EXPECT_NEAR(cap * dt + cap * cap / (2 * a), d, 1e-9);
  EXPECT_NEAR(rig.last_vel(), cap * 1000, 1.0);
  EXPECT_LT(rig.last_vel(), 500);
  EXPECT_EQ(rig.loop->sonar_hold(), SonarHold::Slowed);
  EXPECT_EQ(rig.loop->sonar_holds(), 1u);
}

TEST(MotorLoop, SonarGuardHoldsWhenTheEchoesStopComing) {
  Rig rig(guarded());
  rig.drive_in_the_clear();
  // SIPs without sonar readings from now on (the rings switched off, or a broken transducer).
  rig.sonars.clear();
  const int64_t silent = rig.now();
  for (int i = 0; i < 12; ++i) {
    rig.post(0.3, 0.0, uint64_t(2 + i));
    rig.run_until(rig.now() + 100 * kMs, 10 * kMs);
  }
  const int64_t held = rig.first_vel(0, silent);
  ASSERT_GE(held, 0);
  EXPECT_GE(held - silent, 900 * kMs);  // the last echoes were 1 s old by then (max age 1 s)
  EXPECT_LE(held - silent, 1100 * kMs);
  EXPECT_EQ(rig.loop->sonar_hold(), SonarHold::NoEcho);
  // Without the guard a robot with no sonar drives as before.
  Rig plain;
  plain.sonar_echo(3, 100);  // even an echo 0.1 m ahead
  plain.sip();
  plain.post(0.3, 0.0);
  plain.run_until(plain.now() + 30 * kMs, kMs);
  EXPECT_GE(plain.first_vel(300), 0);
  EXPECT_EQ(plain.loop->sonar_hold(), SonarHold::None);
}

// A robot whose SIPs carry no sonar readings is named in the log at start-up (the guard holds it); one
// whose rings report is not.
TEST(MotorLoop, RobotWithoutSonarsIsNamedAtStartUp) {
  for (const bool with_sonars : {false, true}) {
    auto sink = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(64);
    auto previous = spdlog::default_logger();
    spdlog::set_default_logger(std::make_shared<spdlog::logger>("capture", sink));
    Rig rig(guarded());
    if (with_sonars) rig.sonar_echo();
    rig.run_until(rig.now() + 1200 * kMs, 10 * kMs);
    const std::vector<std::string> lines = sink->last_formatted();
    spdlog::set_default_logger(previous);
    const auto named = std::count_if(lines.begin(), lines.end(), [](const std::string& l) {
      return l.find("reports no sonars") != std::string::npos && l.find("'p3dx-sh'") != std::string::npos;
    });
    EXPECT_EQ(named, with_sonars ? 0 : 1) << "with sonars: " << with_sonars;
  }
}

TEST(MotorLoop, OdometryIsHandedBack) {
  Rig rig;
  rig.sip();
  rig.run_until(rig.now() + 5 * kMs, kMs);
  robot::RobotState s;
  EXPECT_GT(rig.odometry.read(s), 0u);
  EXPECT_EQ(s.sips, 2u);
  EXPECT_NEAR(s.odometry.theta, M_PI / 2, 1e-3);
}

TEST(MotorLoop, SilentRobotAndClosedLinkAreLinkFailures) {
  Rig rig;
  rig.post(0.1, 0.0);
  rig.now() += 2500 * kMs;  // no SIP for longer than the 2 s link timeout
  auto s = rig.loop->step(rig.now());
  EXPECT_FALSE(s.link_ok);
  EXPECT_NE(rig.loop->link_failure().find("sent nothing"), std::string::npos) << rig.loop->link_failure();

  Rig closed;
  closed.c.robot.link.reset();
  s = closed.loop->step(closed.now() + kMs);
  EXPECT_FALSE(s.link_ok);
  EXPECT_NE(closed.loop->link_failure().find("closed"), std::string::npos) << closed.loop->link_failure();
}

TEST(MotorLoop, ShutdownStopsThenStopAndClose) {
  Rig rig;
  rig.post(0.3, 0.2);
  rig.run_until(rig.now() + 10 * kMs, kMs);
  rig.c.robot.commands();
  ASSERT_TRUE(rig.loop->shutdown(rig.now()));
  std::vector<std::pair<int, int>> seen;
  for (const auto& x : rig.c.robot.commands()) seen.emplace_back(x.number, x.value);
  EXPECT_EQ(seen, (std::vector<std::pair<int, int>>{{11, 0}, {21, 0}, {29, 0}, {2, 0}}));
}

// A VEL 0 lost on the wire (the robot ignores it and keeps reporting 300 mm/s): the stop goes out again
// with the next SIP (within 200 ms) and with every SIP after it, until the wheels report zero; then only
// the usual refresh. SIPs come every 100 ms.
TEST(MotorLoop, StopIsSentAgainEverySipUntilTheWheelsReportZero) {
  Rig rig;
  rig.post(0.3, 0.0);
  rig.run_until(rig.now() + 100 * kMs, 10 * kMs);
  ASSERT_EQ(rig.wheel_v, 300);
  rig.ignores_stop = true;
  rig.post(0.0, 0.0, 2);
  const int64_t t0 = rig.now();
  rig.run_until(t0 + 550 * kMs, 10 * kMs);
  const auto stops = rig.vels(0, t0, t0 + 550 * kMs);
  ASSERT_GE(stops.size(), 2u);
  EXPECT_LE(stops[0] - t0, kMs) << "the first stop at once";
  EXPECT_LE(stops[1] - stops[0], 200 * kMs) << "another stop within 200 ms";
  EXPECT_GE(stops.size(), 6u) << "one per SIP (5 SIPs after the first stop)";
  for (size_t i = 1; i < stops.size(); ++i) EXPECT_LE(stops[i] - stops[i - 1], 110 * kMs) << "stop " << i;
  EXPECT_GE(rig.loop->stop_resends(), 5u);
  EXPECT_GE(rig.loop->stop_warnings(), 1u) << "wheels that do not slow down are warned about";
  // The robot takes the next one: the wheels report zero, and the re-sending ends.
  rig.ignores_stop = false;
  rig.run_until(rig.now() + 150 * kMs, 10 * kMs);
  ASSERT_EQ(rig.wheel_v, 0);
  const uint64_t resends = rig.loop->stop_resends();
  const int64_t t1 = rig.now();
  rig.run_until(t1 + 900 * kMs, 10 * kMs);
  EXPECT_EQ(rig.loop->stop_resends(), resends);
  EXPECT_LE(rig.vels(0, t1, t1 + 900 * kMs).size(), 1u) << "at most the refresh (every 1 s)";
}

// Wheels that brake after a stop are no fault: the stop still goes out with every SIP that reports them
// turning, but the log says so at debug, not as a warning (the demo's every stop warned before).
TEST(MotorLoop, WheelsBrakingAfterAStopAreNotWarnedAbout) {
  auto sink = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(64);
  auto previous = spdlog::default_logger();
  spdlog::set_default_logger(std::make_shared<spdlog::logger>("capture", sink));
  spdlog::set_level(spdlog::level::warn);
  MotorOptions o;  // the shipped profile: 0.5 m/s^2, 100 deg/s^2
  o.stop_decel_mps2 = 0.5, o.stop_turn_decel_radps2 = deg2rad(100.0);
  Rig rig(o);
  rig.ramp_mm_s2 = 500, rig.turn_ramp_deg_s2 = 100;  // the robot brakes as fast as configured
  for (int i = 0; i < 8; ++i) {  // a fresh command every 100 ms while the wheels speed up
    rig.post(0.3, 0.0);
    rig.run_until(rig.now() + 100 * kMs, 10 * kMs);
  }
  ASSERT_EQ(rig.wheel_v, 300);
  rig.post(0.0, 0.0, 2);
  rig.run_until(rig.now() + 1500 * kMs, 10 * kMs);
  // A stop from a turn in place brakes at the turning rate (100 deg/s^2: 0.6 s from 57 deg/s, longer
  // than the wheels' 0.5 m/s^2 alone would take from their 178 mm/s).
  for (int i = 0; i < 8; ++i) {
    rig.post(0.0, 1.0, 3);
    rig.run_until(rig.now() + 100 * kMs, 10 * kMs);
  }
  ASSERT_EQ(rig.wheel_w, 57);
  rig.post(0.0, 0.0, 4);
  rig.run_until(rig.now() + 1500 * kMs, 10 * kMs);
  EXPECT_EQ(rig.wheel_w, 0);
  const std::vector<std::string> lines = sink->last_formatted();
  spdlog::set_default_logger(previous);
  spdlog::set_level(spdlog::level::info);
  EXPECT_EQ(rig.wheel_v, 0);
  EXPECT_GE(rig.loop->stop_resends(), 4u) << "the stop goes out again while the wheels still turn";
  EXPECT_EQ(rig.loop->stop_warnings(), 0u);
  for (const auto& line : lines) EXPECT_EQ(line.find("after the stop"), std::string::npos) << line;
}

// A robot that never follows the stop is a fault: from 300 mm/s at the assumed 0.3 m/s^2 it should stop
// within 1 s, plus 1 s of slack; then E_STOP and the link is declared lost (the daemon exits 1).
TEST(MotorLoop, StopNotFollowedByTheWheelsIsAFault) {
  Rig rig;
  rig.post(0.3, 0.0);
  rig.run_until(rig.now() + 100 * kMs, 10 * kMs);
  rig.ignores_stop = true;
  rig.post(0.0, 0.0, 2);
  const int64_t t0 = rig.now();
  const int64_t lost = rig.run_until_lost(t0 + 5000 * kMs, 10 * kMs);
  ASSERT_GE(lost, 0) << "the unfollowed stop was never a fault";
  EXPECT_GE(lost - t0, 2000 * kMs);
  EXPECT_LE(lost - t0, 2110 * kMs);
  EXPECT_NE(rig.loop->link_failure().find("did not follow the stop"), std::string::npos) << rig.loop->link_failure();
  EXPECT_GE(rig.first(55, 0, t0), 0) << "E_STOP sent";
  ASSERT_TRUE(rig.loop->shutdown(rig.now()));
  std::vector<int> numbers;
  for (const auto& x : rig.c.robot.commands()) numbers.push_back(x.number);
  EXPECT_EQ(numbers, (std::vector<int>{11, 21, 29, 2}));
}

// Write faults. Half a packet, then a timeout: the robot holds a partial VEL 0 that swallows nothing
// (its reader resyncs), and a whole stop reaches it within 100 ms (the 50 ms timeout, a 10 ms retry).
TEST(MotorLoop, HalfWrittenStopIsFollowedByAWholeOneWithin100ms) {
  Rig rig({}, true);
  rig.post(0.3, 0.0);
  rig.run_until(rig.now() + 100 * kMs, 10 * kMs);
  ASSERT_EQ(rig.wheel_v, 300);
  rig.faulty->mode = FaultyStream::Mode::HalfOnce;
  rig.post(0.0, 0.0, 2);
  const int64_t t0 = rig.now();
  rig.run_until(t0 + 200 * kMs);  // stepped at the loop's own deadlines
  const int64_t stop = rig.first_vel(0, t0);
  ASSERT_GE(stop, 0) << "no whole VEL 0 reached the robot";
  EXPECT_LE(stop - t0, 100 * kMs) << "VEL 0 after " << ns_to_ms(stop - t0) << " ms";
  EXPECT_GE(rig.first(21, 0, t0), 0);
  EXPECT_EQ(rig.wheel_v, 0);
  // And driving resumes once a stop went out.
  rig.post(0.2, 0.0, 3);
  rig.run_until(rig.now() + 50 * kMs, 10 * kMs);
  EXPECT_EQ(rig.wheel_v, 200);
}

// A half-written drive command is a stop too (the robot may have got neither the old nor the new).
TEST(MotorLoop, HalfWrittenDriveCommandStopsTheRobot) {
  Rig rig({}, true);
  rig.post(0.3, 0.0);
  rig.run_until(rig.now() + 100 * kMs, 10 * kMs);
  rig.faulty->mode = FaultyStream::Mode::HalfOnce;
  const int64_t t0 = rig.now();
  for (int i = 0; i < 5; ++i) {  // commands keep coming every 20 ms
    rig.post(0.25, 0.0, uint64_t(3 + i));
    rig.run_until(rig.now() + 20 * kMs, 10 * kMs);
  }
  const int64_t stop = rig.first_vel(0, t0);
  ASSERT_GE(stop, 0);
  EXPECT_LE(stop - t0, 100 * kMs);
  EXPECT_EQ(rig.wheel_v, 250) << "commands resume after the stop";
}

// EAGAIN for ever while the SIPs keep coming: nothing goes out, so the link is declared lost within
// link_timeout (2 s) of the last whole packet.
TEST(MotorLoop, WritesThatNeverGoOutAreALostLink) {
  Rig rig({}, true);
  rig.post(0.3, 0.0);
  rig.run_until(rig.now() + 100 * kMs, 10 * kMs);
  const int64_t last_ok = rig.c.pioneer->last_tx_ns();
  rig.faulty->mode = FaultyStream::Mode::AgainForever;
  for (int i = 0; i < 40 && !rig.c.pioneer->counters().write_failures; ++i) {
    rig.post(0.0, 0.0, uint64_t(2 + i));
    rig.run_until_lost(rig.now() + 20 * kMs, 10 * kMs);
  }
  const int64_t lost = rig.run_until_lost(rig.now() + 5000 * kMs, 10 * kMs);
  ASSERT_GE(lost, 0) << "writes failing for ever never ended the link";
  EXPECT_LE(lost - last_ok, 2000 * kMs + 120 * kMs) << ns_to_ms(lost - last_ok) << " ms";
  EXPECT_NE(rig.loop->link_failure().find("no command has gone out"), std::string::npos) << rig.loop->link_failure();
}

// EIO on a write: the link is lost at once.
TEST(MotorLoop, EioOnAWriteIsALostLinkAtOnce) {
  Rig rig({}, true);
  rig.post(0.3, 0.0);
  rig.run_until(rig.now() + 100 * kMs, 10 * kMs);
  rig.faulty->mode = FaultyStream::Mode::Eio;
  rig.post(0.0, 0.0, 2);
  const int64_t t0 = rig.now();
  EXPECT_EQ(rig.run_until_lost(t0 + 1000 * kMs, 10 * kMs), t0);
  EXPECT_NE(rig.loop->link_failure().find("writing"), std::string::npos) << rig.loop->link_failure();
  EXPECT_FALSE(rig.loop->shutdown(rig.now()));
}

// The microcontroller resets (a 0xFF packet; 0xFE into maintenance mode): the link ends in the same
// step, naming the reset, and the stop sequence still goes out.
TEST(MotorLoop, ResetPacketEndsTheLinkAtOnce) {
  for (const uint8_t type : {robot::arcos::kResetPacket, robot::arcos::kMaintenancePacket}) {
    Rig rig;
    rig.post(0.3, 0.0);
    rig.run_until(rig.now() + 100 * kMs, 10 * kMs);
    const uint8_t body[] = {type};
    rig.c.robot.send(robot::arcos::Packet::from_body(body));
    const auto s = rig.loop->step(rig.now() + kMs);
    EXPECT_FALSE(s.link_ok);
    EXPECT_NE(rig.loop->link_failure().find("microcontroller reset"), std::string::npos) << rig.loop->link_failure();
    ASSERT_TRUE(rig.loop->shutdown(rig.now() + kMs));
    std::vector<std::pair<int, int>> seen;
    for (const auto& x : rig.c.robot.commands()) seen.emplace_back(x.number, x.value);
    EXPECT_EQ(seen, (std::vector<std::pair<int, int>>{{11, 0}, {21, 0}, {29, 0}, {2, 0}}));
  }
}

// The same requirement on a real clock: the motor thread against the fake ARCOS server over a pty, a
// pipeline thread posting 0.3 m/s every 50 ms, stopped mid-run. The robot must receive VEL 0 within
// 250 ms of the last command.
TEST(MotorThread, PipelineStoppedMidRunStopsTheRobotWithin250ms) {
  test::FakePioneer fake(robot::open_pty(), {});
  robot::ArcosClient pioneer(robot::open_serial(fake.slave_path(), 9600), robot::ArcosClientOptions{});
  MonotonicClock clock;
  ASSERT_TRUE(pioneer.connect(clock));
  Latest<MotorCommand> commands;
  Latest<robot::RobotState> odometry;
  Waker waker;
  MotorLoop loop(pioneer, commands, odometry, MotorOptions{});
  MotorThread thread(loop, pioneer, clock, waker, 0);
  thread.start(nullptr);
  int64_t last = 0;
  for (int i = 0; i < 20; ++i) {
    MotorCommand m;
    m.v_mps = 0.3;
    m.issued_ns = last = clock.now_ns();
    commands.write(m);
    waker.notify();
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  const auto stop = fake.first(11, 0, last);
  ASSERT_TRUE(stop) << "the robot never received VEL 0";
  std::printf("VEL 0 reached the robot %.1f ms after the last command (timeout 200 ms)\n", ns_to_ms(*stop - last));
  EXPECT_LE(*stop - last, 250 * kMs) << "VEL 0 arrived " << ns_to_ms(*stop - last) << " ms after the last command";
  EXPECT_EQ(fake.v_mm_s(), 0.0);
  thread.stop();
  thread.join();
  EXPECT_TRUE(thread.clean_shutdown());
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_EQ(fake.closes(), 1);
  EXPECT_TRUE(fake.parse_errors().empty());
}

// Nothing on the motor thread waits for another thread: with stderr a full pipe that nobody reads (every
// direct log line would block for ever) and a thread hammering the statistics (holding StageProfile's mutex
// while it sorts), the stale-command stop still reaches the robot within 250 ms.
TEST(MotorThread, BlockedStderrAndBusyStatisticsDoNotDelayTheStop) {
  test::FakePioneer fake(robot::open_pty(), {});
  robot::ArcosClient pioneer(robot::open_serial(fake.slave_path(), 9600), robot::ArcosClientOptions{});
  MonotonicClock clock;
  ASSERT_TRUE(pioneer.connect(clock));  // (it logs: before stderr is blocked)

  // mrnavd's logger (stderr), restored at the end.
  const auto previous_logger = spdlog::default_logger();
  log::init("info");
  ::signal(SIGPIPE, SIG_IGN);
  int pipe_fds[2];
  ASSERT_EQ(::pipe2(pipe_fds, O_CLOEXEC), 0);
  ::fcntl(pipe_fds[1], F_SETFL, O_NONBLOCK);
  const std::vector<char> chunk(4096, 'x');
  while (::write(pipe_fds[1], chunk.data(), chunk.size()) > 0) {
  }
  ::fcntl(pipe_fds[1], F_SETFL, 0);  // full, and a write now blocks
  const int saved_stderr = ::dup(2);
  ::dup2(pipe_fds[1], 2);

  StageProfile profile;
  std::atomic<bool> done{false};
  std::thread hammer([&] {
    while (!done.load()) {
      for (int i = 0; i < 2000; ++i) profile.record("hammer", double(i % 97));
      profile.snapshot();
    }
  });
  Latest<MotorCommand> commands;
  Latest<robot::RobotState> odometry;
  Waker waker;
  LogQueue log_queue;  // nobody drains it here: it fills and drops, the motor thread never waits
  MotorLoop loop(pioneer, commands, odometry, MotorOptions{}, &profile);
  loop.set_log_queue(&log_queue);
  MotorThread thread(loop, pioneer, clock, waker, 0);
  thread.start(nullptr);
  int64_t last = 0;
  for (int i = 0; i < 20; ++i) {
    MotorCommand m;
    m.v_mps = 0.3;
    m.issued_ns = last = clock.now_ns();
    m.source = {uint64_t(i + 1), last - 30 * kMs};
    commands.write(m);
    waker.notify();
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  const auto drove = fake.first(11, 300, 0);
  const auto stop = fake.first(11, 0, last);
  const uint64_t queued = log_queue.queued();
  // stderr back; closing the pipe lets any writer that did block return (EPIPE), then the threads end.
  ::dup2(saved_stderr, 2);
  ::close(saved_stderr);
  ::close(pipe_fds[0]);
  ::close(pipe_fds[1]);
  thread.stop();
  thread.join();
  done = true;
  hammer.join();
  spdlog::set_default_logger(previous_logger);
  ASSERT_TRUE(drove) << "the robot never drove";
  ASSERT_TRUE(stop) << "the robot never received VEL 0";
  EXPECT_LE(*stop - last, 250 * kMs) << "VEL 0 arrived " << ns_to_ms(*stop - last) << " ms after the last command";
  EXPECT_GT(queued, 0u) << "the motor thread's lines wait in the queue";
  EXPECT_TRUE(thread.clean_shutdown());
  EXPECT_GT(profile.snapshot().latency_count, 0u);
}

}  // namespace
