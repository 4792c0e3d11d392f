// The simulated Pioneer's ARCOS server in-process (bytes in, bytes out, simulated time): handshake, SIPs
// and their odometry, velocity commands with the acceleration limits, the watchdog, corrupted input,
// collisions. Every SIP is decoded with the parser that reads the real robot's test vector.
#include <cmath>
#include <fstream>
#include <map>

#include <gtest/gtest.h>

#include "mrnav/robot/arcos.hpp"
#include "mrnav/sim/arcos_server.hpp"
#include "test_support.hpp"

using namespace mrnav;
using namespace mrnav::sim;
namespace arcos = mrnav::robot::arcos;

namespace {

constexpr int64_t kMs = 1'000'000;

// A client's view of the server: sends packets, steps time, decodes everything that comes back.
struct Bench {
  explicit Bench(const Scenario& s) : server(s), params(*arcos::params_for_subclass(s.robot.subclass)) {}
  ArcosServer server;
  arcos::RobotParams params;
  arcos::PacketReader reader;
  arcos::Odometry odometry;
  std::vector<arcos::Packet> replies;  // non-SIP packets
  std::vector<arcos::Sip> sips;
  std::vector<int64_t> sip_times;  // simulated time each SIP arrived (steps end on the SIP ticks)
  std::vector<Pose2> sip_odometry;  // the server's own odometry at that time
  int64_t t = 0;

  void send(const arcos::Packet& p) { server.receive(p.bytes()); }
  void send_raw(std::vector<uint8_t> bytes) { server.receive(bytes); }
  void advance(int64_t dt_ns, int64_t step_ns = 10 * kMs) {
    const int64_t end = t + dt_ns;
    while (t < end) {
      t = std::min(end, t + step_ns);
      server.step(t);
      collect();
    }
  }
  // Advances while keeping the link alive with a PULSE every 500 ms, as a client must.
  void drive(int64_t dt_ns) {
    const int64_t end = t + dt_ns;
    while (t < end) {
      send(arcos::command(arcos::Cmd::Pulse));
      advance(std::min<int64_t>(500 * kMs, end - t));
    }
  }
  void collect() {
    std::vector<uint8_t> out;
    server.take_output(out);
    reader.feed(out);
    while (auto p = reader.next()) {
      if (p->type() == arcos::kSipStopped || p->type() == arcos::kSipMoving) {
        arcos::Sip s;
        auto r = arcos::parse_sip(*p, s);
        ASSERT_TRUE(r) << r.error().what;
        odometry.update(s, params);
        sips.push_back(s);
        sip_times.push_back(t);
        sip_odometry.push_back(server.drive().odometry());
      } else {
        replies.push_back(*p);
      }
    }
  }
  void connect() {
    for (uint8_t n : {arcos::kSync0, arcos::kSync1, arcos::kSync2}) {
      send(arcos::command(n));
      advance(10 * kMs);
    }
    send(arcos::command_int(arcos::Cmd::Open, 1));  // ARIA sends OPEN with an int argument
    advance(10 * kMs);
    send(arcos::command_int(arcos::Cmd::Enable, 1));
    advance(10 * kMs);
  }
};

Scenario empty_room() { return parse_scenario("[room]\nx = [-5, 95]\ny = [-10, 10]\n", "empty.toml"); }

std::vector<uint8_t> bytes_of(const arcos::Packet& p) { return {p.bytes().begin(), p.bytes().end()}; }

TEST(SimPioneer, HandshakeEchoesSyncAndNamesTheRobot) {
  Bench b(empty_room());
  b.send(arcos::command(arcos::kSync0));
  b.advance(10 * kMs);
  ASSERT_EQ(b.replies.size(), 1u);
  EXPECT_EQ(bytes_of(b.replies[0]), (std::vector<uint8_t>{0xFA, 0xFB, 0x03, 0x00, 0x00, 0x00}));
  b.send(arcos::command(arcos::kSync1));
  b.advance(10 * kMs);
  ASSERT_EQ(b.replies.size(), 2u);
  EXPECT_EQ(bytes_of(b.replies[1]), (std::vector<uint8_t>{0xFA, 0xFB, 0x03, 0x01, 0x00, 0x01}));
  b.send(arcos::command(arcos::kSync2));
  b.advance(10 * kMs);
  ASSERT_EQ(b.replies.size(), 3u);
  const auto info = arcos::parse_sync2(b.replies[2]);
  ASSERT_TRUE(info);
  EXPECT_EQ(info->name, "mrnav-sim");
  EXPECT_EQ(info->robot_class, "Pioneer");
  EXPECT_EQ(info->subclass, "p3dx-sh");
  EXPECT_TRUE(b.sips.empty()) << "no SIPs before OPEN";
  b.send(arcos::command(arcos::Cmd::Open));
  b.advance(1000 * kMs);
  EXPECT_EQ(b.sips.size(), 10u) << "one SIP per 100 ms";
  EXPECT_FALSE(b.sips.back().motors_enabled()) << "motors come up disabled";
  EXPECT_FALSE(b.sips.back().moving);
  ASSERT_TRUE(b.sips.back().rot_vel.has_value()) << "trailing fields present";
  EXPECT_EQ(b.sips.back().battery, 130);
  b.send(arcos::command_int(arcos::Cmd::Enable, 1));
  b.advance(200 * kMs);
  EXPECT_TRUE(b.sips.back().motors_enabled());
  // CLOSE stops the SIP stream and the robot; the next session starts with SYNC0 again.
  b.send(arcos::command(arcos::Cmd::Close));
  b.advance(500 * kMs);
  const size_t n = b.sips.size();
  b.advance(500 * kMs);
  EXPECT_EQ(b.sips.size(), n);
  EXPECT_FALSE(b.server.open());
}

// The simulator's SIP and the real robot's test vector go through the same reader and parser, with the
// fields at the same offsets (battery at byte 14, flags at 19, sonar count at 22).
TEST(SimPioneer, SipHasTheRealVectorsLayout) {
  MRNAV_REQUIRE_DATA(path, "pioneer/sip-standard.bin");
  std::ifstream in(path, std::ios::binary);
  const std::vector<uint8_t> real((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  arcos::PacketReader reader;
  reader.feed(real);
  const auto real_packet = reader.next();
  ASSERT_TRUE(real_packet);
  arcos::Sip real_sip;
  ASSERT_TRUE(arcos::parse_sip(*real_packet, real_sip));
  EXPECT_EQ(real[14], real_sip.battery);

  Bench b(empty_room());
  b.connect();
  b.advance(100 * kMs);
  std::vector<uint8_t> raw;
  b.server.step(b.t + 100 * kMs);
  b.server.take_output(raw);
  ASSERT_GE(raw.size(), 23u);
  ASSERT_TRUE(raw[3] == arcos::kSipStopped || raw[3] == arcos::kSipMoving);
  EXPECT_EQ(raw[14], 130) << "13.0 V at the real vector's battery offset";
  EXPECT_EQ(raw[19] & 1, 1) << "motors-enabled flag at the real vector's FLAGS offset";
  EXPECT_EQ(raw[22], 0) << "no sonar readings";
  arcos::PacketReader r2;
  r2.feed(raw);
  const auto p = r2.next();
  ASSERT_TRUE(p);
  arcos::Sip sip;
  ASSERT_TRUE(arcos::parse_sip(*p, sip));
  EXPECT_EQ(sip.battery, 130);
  EXPECT_TRUE(sip.motors_enabled());
}

TEST(SimPioneer, OutOfOrderSyncIsIgnoredUntilSync0) {
  Bench b(empty_room());
  b.send(arcos::command(arcos::kSync1));
  b.send(arcos::command(arcos::kSync2));
  b.send(arcos::command(arcos::Cmd::Open));
  b.advance(300 * kMs);
  EXPECT_TRUE(b.replies.empty());
  EXPECT_TRUE(b.sips.empty());
  EXPECT_EQ(b.server.counters().ignored, 3u);
  b.connect();
  EXPECT_TRUE(b.server.open());
}

// VEL 300 mm/s from rest with TransAccel 300 mm/s^2: 1 s of ramp (0.15 m), then 0.3 m/s.
TEST(SimPioneer, VelocityCommandMovesTheOdometryAsTheProfileSays) {
  Bench b(empty_room());
  b.connect();
  const int64_t t0 = b.t;
  b.send(arcos::command_int(arcos::Cmd::Vel, 300));
  b.drive(3000 * kMs);
  const double t = (b.t - t0) * 1e-9;
  const double expected = 0.15 + 0.3 * (t - 1.0);
  ASSERT_FALSE(b.sips.empty());
  const arcos::Sip& last = b.sips.back();
  EXPECT_TRUE(last.moving);
  EXPECT_EQ(last.left_vel, 300);
  EXPECT_EQ(last.right_vel, 300);
  const double t_sip = (b.sip_times.back() - t0) * 1e-9;
  EXPECT_NEAR(b.odometry.x(), 0.15 + 0.3 * (t_sip - 1.0), 1.01e-3) << "SIP positions are whole millimetres";
  EXPECT_NEAR(b.odometry.y(), 0.0, 1e-3);
  EXPECT_NEAR(b.server.drive().true_pose().x, expected, 1e-9);
  // Velocity reported as moving while ramping, stopping with TransDecel after STOP.
  b.send(arcos::command(arcos::Cmd::Stop));
  b.drive(1500 * kMs);
  EXPECT_FALSE(b.sips.back().moving);
  EXPECT_NEAR(b.server.drive().true_pose().x, expected + 0.15, 1e-9) << "0.3 m/s at 0.3 m/s^2 stops in 0.15 m";
}

TEST(SimPioneer, RotationAndVel2) {
  Bench b(empty_room());
  b.connect();
  // RVEL 30 deg/s with RotAccel 100 deg/s^2: 0.3 s ramp (4.5 deg), then 30 deg/s.
  const int64_t t0 = b.t;
  b.send(arcos::command_int(arcos::Cmd::RVel, 30));
  b.drive(2000 * kMs);
  const double t = (b.t - t0) * 1e-9;
  EXPECT_NEAR(rad2deg(b.server.drive().true_pose().theta), 4.5 + 30.0 * (t - 0.3), 1e-6);
  EXPECT_NEAR(b.sips.back().rot_vel.value_or(0), 300, 1) << "0.1 deg/s units";
  EXPECT_GT(b.sips.back().right_vel, 0);
  EXPECT_LT(b.sips.back().left_vel, 0) << "counter-clockwise: right wheel forward";
  const double t_sip = (b.sip_times.back() - t0) * 1e-9;
  EXPECT_NEAR(rad2deg(b.odometry.theta()), 4.5 + 30.0 * (t_sip - 0.3), 0.1) << "4096 units per turn";
  b.send(arcos::command(arcos::Cmd::Stop));
  b.drive(1000 * kMs);
  // VEL2 left 5 right 15 units of 20 mm/s: v = 200 mm/s, w = 200 mm/s / 357 mm.
  b.send(arcos::vel2(5, 15));
  b.drive(3000 * kMs);
  EXPECT_EQ(b.sips.back().left_vel, 100);
  EXPECT_EQ(b.sips.back().right_vel, 300);
  EXPECT_NEAR(b.server.drive().w(), 0.2 / (2.0 / 0.0056 * 1e-3), 1e-9);
  // Backwards left wheel: VEL2 packs a negative 16-bit value (ARGNINT).
  b.send(arcos::vel2(-5, 5));
  b.drive(2000 * kMs);
  EXPECT_EQ(b.sips.back().left_vel, -100);
  EXPECT_EQ(b.sips.back().right_vel, 100);
}

// 40 m along x: XPOS wraps past 0x7FFF (32.767 m) and the client's unwrapping stays continuous.
TEST(SimPioneer, PositionsWrapAt15Bits) {
  Bench b(empty_room());
  b.connect();
  b.send(arcos::command_int(arcos::Cmd::Vel, 2000));
  bool wrapped = false;
  while (b.server.drive().true_pose().x < 40.0) {
    b.drive(500 * kMs);
    for (size_t i = 1; i < b.sips.size(); ++i) wrapped |= b.sips[i].xpos < b.sips[i - 1].xpos;
  }
  EXPECT_TRUE(wrapped);
  EXPECT_GT(b.odometry.x(), 40.0 - 0.25);
  EXPECT_NEAR(b.odometry.x(), b.sip_odometry.back().x, 1e-3) << "unwrapped: continuous past 32.767 m";
}

// No packet for 2 s: the robot halts (with its deceleration); a PULSE resumes the old setpoint.
TEST(SimPioneer, WatchdogHaltsAndTrafficResumes) {
  Bench b(empty_room());
  b.connect();
  b.send(arcos::command_int(arcos::Cmd::Vel, 300));
  b.drive(1500 * kMs);
  b.send(arcos::command(arcos::Cmd::Pulse));
  const int64_t silent_from = b.t;
  b.advance(1900 * kMs);
  EXPECT_FALSE(b.server.halted());
  EXPECT_EQ(b.sips.back().left_vel, 300) << "still driving before 2 s of silence";
  b.advance(200 * kMs);
  EXPECT_TRUE(b.server.halted());
  b.advance(1200 * kMs);  // 300 mm/s at 300 mm/s^2: stopped after 1 s
  EXPECT_FALSE(b.sips.back().moving);
  EXPECT_EQ(b.sips.back().left_vel, 0);
  EXPECT_EQ(b.server.counters().watchdog_halts, 1u);
  EXPECT_GE(b.t - silent_from, 2000 * kMs);
  // Traffic returns: the old setpoint (300 mm/s) comes back, with the acceleration limit.
  b.send(arcos::command(arcos::Cmd::Pulse));
  const int64_t resumed = b.t;
  EXPECT_FALSE(b.server.halted());
  b.drive(500 * kMs);
  EXPECT_TRUE(b.sips.back().moving);
  EXPECT_NEAR(b.sips.back().left_vel, 300.0 * (b.sip_times.back() - resumed) * 1e-9, 1.0) << "ramping at 300 mm/s^2";
  b.drive(1000 * kMs);
  EXPECT_EQ(b.sips.back().left_vel, 300);
}

// Bad checksums, bad counts, truncated packets, bad arguments and garbage between packets are rejected,
// counted, and the server resynchronises on FA FB: the good packets around them all act.
TEST(SimPioneer, CorruptedBytesAreRejectedAndItResyncs) {
  Bench b(empty_room());
  b.connect();
  const auto before = b.server.counters();
  auto bad_checksum = bytes_of(arcos::command_int(arcos::Cmd::Vel, 900));
  ASSERT_EQ(bad_checksum.size(), 9u);
  bad_checksum[8] ^= 0x5A;
  b.send_raw(bad_checksum);
  b.send_raw({0x13, 0x37, 0xFA, 0x00, 0xFB, 0x42});                 // garbage, with a lone FA
  b.send_raw({0xFA, 0xFB, 0x02, 0x00, 0x00});                       // count 2: too short
  b.send_raw({0xFA, 0xFB, 0x06, 0x0B, 0x3B});                       // a packet cut short ...
  b.send(arcos::command_int(arcos::Cmd::Vel, 200));                 // ... swallows part of this one
  const uint8_t body[] = {0x0B, 0x3B, 0x01};                        // VEL with a 1-byte ARGINT
  b.send(arcos::Packet::from_body(body));
  b.send_raw({0xFF, 0xFF, 0xFF});
  b.send(arcos::command_int(arcos::Cmd::Vel, 250));                 // good: must act
  b.drive(2000 * kMs);
  const auto& c = b.server.counters();
  EXPECT_GE(c.bad_checksum - before.bad_checksum, 1u);
  EXPECT_GE(c.bad_count - before.bad_count, 1u);
  EXPECT_GE(c.garbage_bytes - before.garbage_bytes, 6u);
  EXPECT_EQ(c.bad_arguments - before.bad_arguments, 1u);
  EXPECT_EQ(b.sips.back().left_vel, 250) << "the last good VEL acts; the corrupted VEL 900 did not";
  // Every byte received is in the capture, in order.
  EXPECT_EQ(b.server.capture().size(), c.bytes_received);
  const auto& cap = b.server.capture();
  EXPECT_TRUE(std::search(cap.begin(), cap.end(), bad_checksum.begin(), bad_checksum.end()) != cap.end());
}

TEST(SimPioneer, CollisionStopsTheRobotAndSetsTheStallBits) {
  const Scenario s = parse_scenario("[room]\nx = [-3, 8]\ny = [-3, 3]\n[[box]]\nname = \"crate\"\ncentre = [2.0, 0.0]\n"
                                    "size = [0.4, 1.0, 0.5]\n",
                                    "crate.toml");
  Bench b(s);
  b.connect();
  b.send(arcos::command_int(arcos::Cmd::Vel, 400));
  b.drive(8000 * kMs);
  const Pose2 p = b.server.drive().true_pose();
  EXPECT_NEAR(p.x + 0.210, 2.0 - 0.2, 0.01) << "the front bumper stops at the crate's face";
  EXPECT_TRUE(b.sips.back().left_stall());
  EXPECT_TRUE(b.sips.back().right_stall());
  EXPECT_EQ(b.server.counters().collisions, 1u);
  EXPECT_EQ(b.server.drive().touching(), "crate");
  b.send(arcos::command_int(arcos::Cmd::Vel, -200));
  b.drive(1000 * kMs);
  EXPECT_FALSE(b.sips.back().left_stall());
  EXPECT_LT(b.server.drive().true_pose().x, p.x - 0.05);
}

TEST(SimPioneer, SonarRingsEchoTheRoomAfterSonar1) {
  const Scenario s = parse_scenario("[room]\nx = [-3, 8]\ny = [-3, 3]\n[[box]]\nname = \"crate\"\ncentre = [2.0, 0.0]\n"
                                    "size = [0.4, 1.0, 0.5]\n",
                                    "crate.toml");
  Bench b(s);
  b.connect();
  b.advance(500 * kMs);
  for (const auto& sip : b.sips) EXPECT_TRUE(sip.sonars.empty()) << "off until SONAR 1";
  b.send(arcos::command_int(arcos::Cmd::Sonar, 1));
  const size_t from = b.sips.size();
  b.advance(1000 * kMs);
  ASSERT_GE(b.sips.size(), from + 3);
  // Three transducers of each ring per SIP, in ring order: after three SIPs every one has fired.
  std::map<int, int> range;
  for (size_t i = from; i < b.sips.size(); ++i) {
    EXPECT_EQ(b.sips[i].sonars.size(), 6u);
    for (const auto& r : b.sips[i].sonars) range[r.number] = r.range;
  }
  EXPECT_EQ(range.size(), 16u);
  // Sonar 3 (166, 27 mm, 10 degrees): the crate's face at x = 1.8 m, nearest along the beam's -2.5
  // degree edge; sonar 0 (69, 136 mm, 90 degrees): the wall at y = 3 m straight out; sonar 11 (-255,
  // -27 mm, -170 degrees): the wall at x = -3 m, nearest along its -182.5 degree edge.
  EXPECT_NEAR(range[3], (1.8 - 0.166) / std::cos(2.5 * M_PI / 180) * 1000, 1.0);
  EXPECT_NEAR(range[0], (3.0 - 0.136) * 1000, 1.0);
  EXPECT_NEAR(range[11], (3.0 - 0.255) / std::cos(2.5 * M_PI / 180) * 1000, 1.0);
  b.send(arcos::command_int(arcos::Cmd::Sonar, 0));
  const size_t off = b.sips.size();
  b.advance(300 * kMs);
  ASSERT_GT(b.sips.size(), off + 1);
  EXPECT_TRUE(b.sips.back().sonars.empty());
}

TEST(SimPioneer, OdometryNoiseAndSlipAreDeterministic) {
  Scenario s = empty_room();
  s.robot.odometry_noise = 0.05;
  s.robot.slip = 0.1;
  auto run = [&] {
    Bench b(s);
    b.connect();
    b.send(arcos::command_int(arcos::Cmd::Vel, 500));
    b.drive(4000 * kMs);
    return std::pair{b.server.drive().odometry().x, b.server.drive().true_pose().x};
  };
  const auto [odo1, true1] = run();
  const auto [odo2, true2] = run();
  EXPECT_EQ(odo1, odo2);
  EXPECT_EQ(true1, true2);
  EXPECT_NEAR(true1 / odo1, 0.9, 0.03) << "slip: the ground moves 90 % of what the encoders count";
}

TEST(SimPioneer, MoveAndHeadPositionCommands) {
  Bench b(empty_room());
  b.connect();
  b.send(arcos::command_int(arcos::Cmd::Move, 500));
  b.drive(6000 * kMs);
  EXPECT_NEAR(b.server.drive().odometry().x, 0.5, 1e-3);
  EXPECT_FALSE(b.sips.back().moving);
  b.send(arcos::command_int(arcos::Cmd::Head, 90));
  b.drive(5000 * kMs);
  EXPECT_NEAR(rad2deg(b.server.drive().odometry().theta), 90.0, 0.2);
  b.send(arcos::command_int(arcos::Cmd::DHead, -45));
  b.drive(5000 * kMs);
  EXPECT_NEAR(rad2deg(b.server.drive().odometry().theta), 45.0, 0.2);
}

}  // namespace
