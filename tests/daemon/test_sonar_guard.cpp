// The motor thread's sonar guard end to end: the Pioneer driver and the motor loop against the
// simulated Pioneer, whose sonar rings ray-cast into the room, over a socket pair on simulated time.
// Driving straight at a crate, the guard stops the robot short of it (and lets it back away); without
// the guard the same drive runs into the crate.
#include <gtest/gtest.h>

#include "mrnav/pipeline/config.hpp"
#include "mrnav/pipeline/motor.hpp"
#include "mrnav/robot/arcos_client.hpp"
#include "mrnav/robot/stream.hpp"
#include "mrnav/sim/arcos_server.hpp"
#include "mrnav/sim/scenario.hpp"

using namespace mrnav;

namespace {

constexpr int64_t kMs = 1'000'000;

struct Drive {
  sim::ArcosServer server;
  std::unique_ptr<robot::ByteStream> robot_end;
  std::unique_ptr<robot::ArcosClient> driver;
  pipeline::Latest<pipeline::MotorCommand> commands;
  pipeline::Latest<robot::RobotState> odometry;
  std::unique_ptr<pipeline::MotorLoop> loop;
  int64_t t = 0;

  Drive(const sim::Scenario& s, double stop_m) : Drive(s, guard_options(stop_m), sonar_on()) {}
  static pipeline::MotorOptions guard_options(double stop_m) {
    pipeline::MotorOptions mo;
    mo.sonar_stop_m = stop_m;
    return mo;
  }
  static robot::ArcosClientOptions sonar_on() {
    robot::ArcosClientOptions po;
    po.sonar = true;
    return po;
  }
  Drive(const sim::Scenario& s, const pipeline::MotorOptions& mo, const robot::ArcosClientOptions& po) : server(s) {
    auto pair = robot::make_stream_pair();
    robot_end = std::move(pair.b);
    driver = std::make_unique<robot::ArcosClient>(std::move(pair.a), po);
    driver->start_connect(t);
    while (driver->connect_state() != robot::ConnectState::Connected) {
      t += kMs;
      pump();
      EXPECT_NE(driver->step_connect(t), robot::ConnectState::Failed) << driver->failure();
      if (t > 5000 * kMs) {
        ADD_FAILURE() << "no connection";
        return;
      }
    }
    loop = std::make_unique<pipeline::MotorLoop>(*driver, commands, odometry, mo);
  }
  // The driver's bytes to the robot, the robot's time to t, its bytes back.
  void pump() {
    std::array<uint8_t, 4096> buf{};
    for (;;) {
      const auto r = robot_end->read(buf, 0);
      if (r.bytes == 0) break;
      server.receive(std::span<const uint8_t>(buf.data(), r.bytes));
    }
    server.step(t);
    std::vector<uint8_t> out;
    server.take_output(out);
    if (!out.empty()) (void)robot_end->write(out, 100);
  }
  // Commands (v, w) every 50 ms, the loop stepped every 10 ms, for `ms` of simulated time.
  void run(double v, int64_t ms) {
    const int64_t end = t + ms * kMs;
    int64_t next_command = t;
    while (t < end) {
      if (t >= next_command) {
        next_command += 50 * kMs;
        pipeline::MotorCommand m;
        m.v_mps = v;
        m.issued_ns = t;
        commands.write(m);
      }
      pump();
      ASSERT_TRUE(loop->step(t).link_ok) << loop->link_failure();
      t += 10 * kMs;
    }
  }
  double gap_to(double face_x) const { return face_x - (server.drive().true_pose().x + 0.210); }
};

sim::Scenario crate_ahead() {
  return sim::parse_scenario("[room]\nx = [-3, 8]\ny = [-3, 3]\n[[box]]\nname = \"crate\"\ncentre = [2.5, 0.0]\n"
                             "size = [0.4, 1.0, 0.5]\n",
                             "crate.toml");
}

TEST(SonarGuard, StopsShortOfACrateAndBacksAway) {
  Drive d(crate_ahead(), 0.4);
  ASSERT_TRUE(d.loop);
  d.run(0.5, 8000);
  const double gap = d.gap_to(2.3);
  RecordProperty("gap_m", std::to_string(gap));
  EXPECT_EQ(d.server.counters().collisions, 0u);
  // Held at the stop line less what the last sonar cycle let through, never past it by much.
  EXPECT_GT(gap, 0.3) << "stopped " << gap << " m from the crate";
  EXPECT_LT(gap, 0.5) << "stopped " << gap << " m from the crate";
  EXPECT_EQ(d.server.drive().v(), 0.0);
  EXPECT_EQ(d.loop->sonar_hold(), pipeline::SonarHold::Blocked);
  EXPECT_EQ(d.loop->stop_reason(), pipeline::StopReason::None);
  const double x = d.server.drive().true_pose().x;
  d.run(-0.2, 1500);
  EXPECT_LT(d.server.drive().true_pose().x, x - 0.1) << "backing away is free";
}

// The shipped defaults (the configuration's built-in values, as mrnavd and every simulated mission get
// them) have the guard on: commanded at twice the top speed straight at the crate, the robot is
// clamped to max_speed_mps and stops short of it.
TEST(SonarGuard, ShippedDefaultsStopShortAtTopSpeed) {
  const pipeline::DaemonConfig c = pipeline::parse_config("", "built-in defaults");
  Drive d(crate_ahead(), pipeline::motor_options(c), pipeline::pioneer_options(c));
  ASSERT_TRUE(d.loop);
  d.run(2.0 * c.robot.max_speed_mps, 8000);
  const double gap = d.gap_to(2.3);
  RecordProperty("gap_m", std::to_string(gap));
  EXPECT_EQ(d.server.counters().collisions, 0u);
  EXPECT_GT(gap, c.robot.sonar_stop_m - 0.1) << "stopped " << gap << " m from the crate";
  EXPECT_EQ(d.server.drive().v(), 0.0);
  EXPECT_EQ(d.loop->sonar_hold(), pipeline::SonarHold::Blocked);
}

TEST(SonarGuard, WithoutItTheSameDriveHitsTheCrate) {
  Drive d(crate_ahead(), 0.0);
  ASSERT_TRUE(d.loop);
  d.run(0.5, 8000);
  EXPECT_GE(d.server.counters().collisions, 1u);  // and again after each stall stop clears
  EXPECT_NEAR(d.gap_to(2.3), 0.0, 0.01);
}

}  // namespace
