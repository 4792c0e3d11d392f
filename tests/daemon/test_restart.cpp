// A session killed while driving (SIGKILL: no stop, no CLOSE), the robot's watchdog halts it, and a new
// session connects. ARCOS resumes the old setpoint on any traffic after a watchdog halt, so the new
// session's first packet must already be the stop. Against the simulated Pioneer on simulated time, over
// socket pairs (one per session), measured on the robot's true pose.
#include <gtest/gtest.h>

#include <cmath>

#include "mrnav/robot/arcos_client.hpp"
#include "mrnav/robot/stream.hpp"
#include "mrnav/sim/arcos_server.hpp"
#include "mrnav/sim/scenario.hpp"

using namespace mrnav;

namespace {

constexpr int64_t kMs = 1'000'000;

struct Session {
  std::unique_ptr<robot::ByteStream> robot_end;
  std::unique_ptr<robot::ArcosClient> driver;
};

Session open_session() {
  auto pair = robot::make_stream_pair();
  return {std::move(pair.b), std::make_unique<robot::ArcosClient>(std::move(pair.a), robot::ArcosClientOptions{})};
}

// The session's bytes to the robot, the robot's time to t, its bytes back. Returns how many bytes the
// robot received.
size_t pump(sim::ArcosServer& server, robot::ByteStream* robot_end, int64_t t) {
  size_t got = 0;
  std::array<uint8_t, 4096> buf{};
  while (robot_end) {
    const auto r = robot_end->read(buf, 0);
    if (r.bytes == 0) break;
    got += r.bytes;
    server.receive(std::span<const uint8_t>(buf.data(), r.bytes));
  }
  server.step(t);
  std::vector<uint8_t> out;
  server.take_output(out);
  if (robot_end && !out.empty()) (void)robot_end->write(out, 100);
  return got;
}

bool connect(sim::ArcosServer& server, Session& s, int64_t& t, double* moved_from = nullptr,
             const Pose2* origin = nullptr, bool* saw_traffic = nullptr) {
  s.driver->start_connect(t);
  for (int i = 0; i < 5000 && s.driver->connect_state() != robot::ConnectState::Connected; ++i) {
    t += kMs;
    const size_t got = pump(server, s.robot_end.get(), t);
    if (saw_traffic && got) *saw_traffic = true;
    if (moved_from && origin) {
      const Pose2 p = server.drive().true_pose();
      *moved_from = std::max(*moved_from, std::hypot(p.x - origin->x, p.y - origin->y));
    }
    if (s.driver->step_connect(t) == robot::ConnectState::Failed) return false;
  }
  return s.driver->connect_state() == robot::ConnectState::Connected;
}

TEST(Restart, NewSessionAfterAKillStopsTheRobotWithItsFirstPacket) {
  sim::ArcosServer server(sim::parse_scenario("[room]\nx = [-10, 10]\ny = [-10, 10]\n", "open.toml"));
  int64_t t = 0;
  Session first = open_session();
  ASSERT_TRUE(connect(server, first, t));
  ASSERT_TRUE(first.driver->send(robot::arcos::command_int(robot::arcos::Cmd::Enable, 1), t));
  // Driving at 0.3 m/s for 2 s, pulses every 100 ms.
  ASSERT_TRUE(first.driver->send_velocity(0.3, 0.0, t));
  for (int i = 0; i < 200; ++i) {
    t += 10 * kMs;
    if (i % 10 == 0) first.driver->pulse(t);
    pump(server, first.robot_end.get(), t);
    first.driver->poll(t);
  }
  ASSERT_NEAR(server.drive().v(), 0.3, 1e-6) << "the robot drives before the kill";
  // SIGKILL: the session vanishes without a stop; the robot's 2 s watchdog halts it.
  first = Session{};
  for (int i = 0; i < 400; ++i) pump(server, nullptr, t += 10 * kMs);
  ASSERT_TRUE(server.halted());
  ASSERT_EQ(server.drive().v(), 0.0);
  ASSERT_TRUE(server.open()) << "still open from the killed session";
  const Pose2 halted_at = server.drive().true_pose();

  Session second = open_session();
  double moved = 0.0;
  bool traffic = false;
  ASSERT_TRUE(connect(server, second, t, &moved, &halted_at, &traffic)) << second.driver->failure();
  ASSERT_TRUE(traffic);
  // And for a while after (the SIPs of the new session, its own stop).
  for (int i = 0; i < 100; ++i) {
    t += 10 * kMs;
    pump(server, second.robot_end.get(), t);
    second.driver->poll(t);
    const Pose2 p = server.drive().true_pose();
    moved = std::max(moved, std::hypot(p.x - halted_at.x, p.y - halted_at.y));
  }
  EXPECT_EQ(moved, 0.0) << "the robot moved " << moved * 1000 << " mm after the new session's first packet";
  EXPECT_EQ(server.drive().v(), 0.0);
  EXPECT_GE(server.counters().watchdog_halts, 1u);
}

}  // namespace
