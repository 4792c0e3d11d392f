// The Pioneer driver: handshake (stepped on simulated time against a scripted robot, and on a real clock
// against the fake ARCOS server over a pty), recovery, SIP decoding, velocity commands, shutdown.
#include <fstream>

#include <gtest/gtest.h>

#include "fake_pioneer.hpp"
#include "scripted_robot.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/robot/arcos_client.hpp"
#include "test_support.hpp"

using namespace mrnav;
using namespace mrnav::robot;

namespace {

constexpr int64_t kMs = 1'000'000;

using test::bytes_of;
using test::connect_scripted;
using test::sample_sip;
using test::ScriptedRobot;

TEST(Pioneer, SteppedHandshakeSendsOpenEnableProfileAndZeroVelocity) {
  ArcosClientOptions o;
  o.max_vel_mm_s = 500;
  o.accel_mm_s2 = 300;
  o.decel_mm_s2 = 400;
  auto c = connect_scripted(o);
  EXPECT_EQ(c.pioneer->info().name, "scripted");
  EXPECT_EQ(c.pioneer->params().subclass, "p3dx-sh");
  // Everything the driver sent after SYNC2, in order.
  const auto& st = c.pioneer->state();
  EXPECT_EQ(st.sips, 1u);
  EXPECT_NEAR(st.battery_v, 12.5, 1e-9);
  EXPECT_NEAR(st.v_mps, 0.1, 1e-9);
  EXPECT_NEAR(st.w_radps, 10 * 0.0056, 1e-9);  // (R - L) / 2 * DiffConv
  EXPECT_TRUE(st.motors_enabled);
  EXPECT_NEAR(st.odometry.x, 0.1, 1e-9);
  EXPECT_NEAR(st.odometry.theta, M_PI / 2, 1e-3);
}

TEST(Pioneer, HandshakeCommandSequence) {
  auto pair = make_stream_pair();
  ArcosClientOptions o;
  o.max_vel_mm_s = 500;
  ArcosClient p(std::move(pair.a), o);
  ScriptedRobot robot{std::move(pair.b), {}};
  p.start_connect(0);
  for (uint8_t n = 0; n < 3; ++n) {
    robot.commands();
    robot.send(n < 2 ? arcos::command(n) : arcos::build_sync2({"r", "Pioneer", "p3at-sh"}));
    p.step_connect((n + 1) * kMs);
  }
  const auto cmds = robot.commands();
  std::vector<std::pair<int, int>> seen;
  for (const auto& c : cmds) seen.emplace_back(c.number, c.value);
  const std::vector<std::pair<int, int>> want = {{1, 0}, {4, 1}, {28, 0}, {6, 500}, {11, 0}, {21, 0}};
  EXPECT_EQ(seen, want) << "OPEN, ENABLE 1, SONAR 0, SETV 500, VEL 0, RVEL 0";
  EXPECT_EQ(p.params().subclass, "p3at-sh");
  EXPECT_EQ(p.params().diff_conv, 0.0034);
}

TEST(Pioneer, SilenceRetriesOnSimulatedTimeThenFails) {
  auto pair = make_stream_pair();
  ArcosClientOptions o;
  o.sync_timeout_ms = 1000;
  o.sync_attempts = 3;
  ArcosClient p(std::move(pair.a), o);
  ScriptedRobot robot{std::move(pair.b), {}};
  p.start_connect(0);
  EXPECT_EQ(robot.commands().size(), 3u) << "VEL 0, RVEL 0, SYNC0";
  EXPECT_EQ(p.step_connect(999 * kMs), ConnectState::Syncing);
  EXPECT_EQ(robot.commands().size(), 0u) << "nothing resent before the timeout";
  EXPECT_EQ(p.step_connect(1001 * kMs), ConnectState::Syncing);
  auto resent = robot.commands();
  ASSERT_EQ(resent.size(), 1u);
  EXPECT_EQ(resent[0].number, 0);
  EXPECT_EQ(p.step_connect(2002 * kMs), ConnectState::Syncing);
  EXPECT_EQ(p.step_connect(3003 * kMs), ConnectState::Failed);
  EXPECT_NE(p.failure().find("no reply to SYNC0"), std::string::npos) << p.failure();
  EXPECT_EQ(p.counters().sync_timeouts, 3u);
}

TEST(Pioneer, StillOpenFromAnEarlierSessionIsClosedDrainedAndResynced) {
  auto pair = make_stream_pair();
  ArcosClientOptions o;
  o.drain_ms = 300;
  ArcosClient p(std::move(pair.a), o);
  ScriptedRobot robot{std::move(pair.b), {}};
  p.start_connect(0);
  robot.commands();
  robot.send(arcos::build_sip(sample_sip()));  // the robot answers SYNC0 with a SIP: it is still open
  p.step_connect(10 * kMs);
  auto cmds = robot.commands();
  ASSERT_EQ(cmds.size(), 3u);
  EXPECT_EQ(cmds[0].number, 11) << "VEL 0: the robot may be driving on an old setpoint";
  EXPECT_EQ(cmds[0].value, 0);
  EXPECT_EQ(cmds[1].number, 21) << "RVEL 0";
  EXPECT_EQ(cmds[2].number, 2) << "CLOSE";
  EXPECT_EQ(p.connect_state(), ConnectState::Draining);
  robot.send(arcos::build_sip(sample_sip()));  // one more before the CLOSE took effect
  EXPECT_EQ(p.step_connect(200 * kMs), ConnectState::Draining);
  EXPECT_EQ(p.step_connect(311 * kMs), ConnectState::Syncing);
  cmds = robot.commands();
  ASSERT_EQ(cmds.size(), 1u);
  EXPECT_EQ(cmds[0].number, 0) << "SYNC0 again after the drain";
  EXPECT_EQ(p.counters().still_open_recoveries, 1u);
}

TEST(Pioneer, UnexpectedReplyRestartsAtSync0) {
  auto pair = make_stream_pair();
  ArcosClient p(std::move(pair.a), ArcosClientOptions{});
  ScriptedRobot robot{std::move(pair.b), {}};
  p.start_connect(0);
  robot.commands();
  robot.send(arcos::command(uint8_t{0}));
  p.step_connect(kMs);
  robot.commands();                         // SYNC1
  robot.send(arcos::command(uint8_t{0}));   // wrong echo
  p.step_connect(2 * kMs);
  auto cmds = robot.commands();
  ASSERT_EQ(cmds.size(), 1u);
  EXPECT_EQ(cmds[0].number, 0);
  EXPECT_EQ(p.counters().sync_restarts, 1u);
}

TEST(Pioneer, RepliesSplitAcrossReadsWithGarbageBetween) {
  auto pair = make_stream_pair();
  ArcosClient p(std::move(pair.a), ArcosClientOptions{});
  ScriptedRobot robot{std::move(pair.b), {}};
  p.start_connect(0);
  int64_t now = 0;
  for (uint8_t n = 0; n < 3; ++n) {
    robot.commands();
    std::vector<uint8_t> reply = {0x13, 0xFA, 0x00, 0xFB};  // garbage with a lone header byte
    const auto pkt = bytes_of(n < 2 ? arcos::command(n) : arcos::build_sync2({"split", "Pioneer", "p3dx-sh"}));
    reply.insert(reply.end(), pkt.begin(), pkt.end());
    for (uint8_t b : reply) {  // one byte per read, 1 ms apart
      robot.send_bytes({b});
      p.step_connect(now += kMs);
    }
  }
  robot.commands();
  robot.send(arcos::build_sip(sample_sip()));
  EXPECT_EQ(p.step_connect(now += kMs), ConnectState::Connected);
  EXPECT_EQ(p.info().name, "split");
  EXPECT_EQ(p.counters().reader.garbage_bytes, 12u);
}

TEST(Pioneer, MidPacketGapDropsThePartialFrame) {
  auto c = connect_scripted();
  const auto sip = bytes_of(arcos::build_sip(sample_sip(200, 111)));
  // Half a SIP, then silence for 150 ms (the rest was lost), then a complete SIP.
  c.pioneer->ingest(std::span<const uint8_t>(sip.data(), 10), c.now += kMs);
  c.pioneer->ingest(sip, c.now += 150 * kMs);
  EXPECT_EQ(c.pioneer->counters().reader.dropped_partial, 1u);
  EXPECT_EQ(c.pioneer->state().sips, 2u);
  EXPECT_NEAR(c.pioneer->state().battery_v, 11.1, 1e-9);
}

TEST(Pioneer, OdometryUnwrapsAcrossTheFifteenBitBoundary) {
  auto c = connect_scripted();  // first SIP at x = 100 mm
  // Ten steps of 0xF00 mm (under ARIA's 0x1000 wrap threshold) carry the 15-bit counter past 0x7FFF.
  for (int i = 1; i <= 10; ++i) {
    const auto x = static_cast<uint16_t>((100 + i * 0xF00) & 0x7FFF);
    c.pioneer->ingest(bytes_of(arcos::build_sip(sample_sip(x))), c.now += 100 * kMs);
  }
  EXPECT_NEAR(c.pioneer->state().odometry.x, (100 + 10 * 0xF00) * 1e-3, 1e-9);
}

TEST(Pioneer, RealSipVectorSetsEveryBumperBit) {
  MRNAV_REQUIRE_DATA(path, "pioneer/sip-standard.bin");
  std::ifstream in(path, std::ios::binary);
  const std::vector<uint8_t> raw((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto c = connect_scripted();
  c.pioneer->ingest(raw, c.now += kMs);
  const auto& s = c.pioneer->state();
  EXPECT_EQ(s.sips, 2u);
  EXPECT_NEAR(s.battery_v, 14.4, 1e-9);
  EXPECT_EQ(s.front_bumpers, 0x7F);
  EXPECT_EQ(s.rear_bumpers, 0x7F);
}

TEST(Pioneer, VelocityCommandsVelRvelAndVel2) {
  auto c = connect_scripted();
  c.robot.commands();
  ASSERT_TRUE(c.pioneer->send_velocity(-0.2, deg2rad(30), c.now));
  auto cmds = c.robot.commands();
  ASSERT_EQ(cmds.size(), 2u);
  EXPECT_EQ(cmds[0].number, 11);
  EXPECT_EQ(cmds[0].value, -200);
  EXPECT_EQ(cmds[1].number, 21);
  EXPECT_EQ(cmds[1].value, 30);

  ArcosClientOptions o;
  o.drive = DriveMode::Vel2;
  auto d = connect_scripted(o);
  d.robot.commands();
  ASSERT_TRUE(d.pioneer->send_velocity(0.2, 0.5, d.now));
  cmds = d.robot.commands();
  ASSERT_EQ(cmds.size(), 1u);
  EXPECT_EQ(cmds[0].number, 32);
  int l = 0, r = 0;
  arcos::unpack_vel2(cmds[0].value, l, r);
  // R, L = v +- w / DiffConv = 200 +- 89.3 mm/s, in 20 mm/s units.
  EXPECT_EQ(l, 6);
  EXPECT_EQ(r, 14);
  // Backwards on the left wheel: a negative packed value, sent as ARGNINT.
  ASSERT_TRUE(d.pioneer->send_velocity(0.0, 1.0, d.now));
  cmds = d.robot.commands();
  ASSERT_EQ(cmds.size(), 1u);
  arcos::unpack_vel2(cmds[0].value, l, r);
  EXPECT_LT(l, 0);
  EXPECT_GT(r, 0);
  EXPECT_EQ(l, -r);
}

TEST(Pioneer, ShutdownSendsZeroStopClose) {
  auto c = connect_scripted();
  c.robot.commands();
  c.pioneer->send_velocity(0.3, 0.0, c.now);
  c.robot.commands();
  ASSERT_TRUE(c.pioneer->shutdown(c.now));
  std::vector<std::pair<int, int>> seen;
  for (const auto& x : c.robot.commands()) seen.emplace_back(x.number, x.value);
  EXPECT_EQ(seen, (std::vector<std::pair<int, int>>{{11, 0}, {21, 0}, {29, 0}, {2, 0}}));
}

TEST(Pioneer, LinkLossIsReportedNotThrown) {
  auto c = connect_scripted();
  c.robot.link.reset();
  EXPECT_FALSE(c.pioneer->poll(c.now + kMs));
  EXPECT_FALSE(c.pioneer->link_ok());
  EXPECT_NE(c.pioneer->link_error().find("closed"), std::string::npos) << c.pioneer->link_error();
  EXPECT_FALSE(c.pioneer->pulse(c.now + 2 * kMs));
}

// Real clock, real pty, the fake ARCOS server in its own thread.
TEST(PioneerOverPty, ConnectsDrivesAndReadsOdometry) {
  test::FakePioneer robot(open_pty(), {});
  ArcosClient p(open_serial(robot.slave_path(), 9600), ArcosClientOptions{});
  MonotonicClock clock;
  auto connected = p.connect(clock);
  ASSERT_TRUE(connected) << connected.error().what;
  EXPECT_EQ(robot.opens(), 1);
  ASSERT_TRUE(p.send_velocity(0.25, 0.0, clock.now_ns()));
  const int64_t t0 = clock.now_ns();
  while (clock.now_ns() - t0 < 600 * kMs) {
    p.stream().wait_readable(20);
    ASSERT_TRUE(p.poll(clock.now_ns()));
  }
  EXPECT_NEAR(robot.v_mm_s(), 250, 1e-9);
  // About 0.25 m/s for 0.6 s, give or take a SIP period.
  EXPECT_GT(p.state().odometry.x, 0.08);
  EXPECT_LT(p.state().odometry.x, 0.2);
  EXPECT_TRUE(p.shutdown(clock.now_ns()));
}

TEST(PioneerOverPty, RecoversARobotLeftOpen) {
  test::FakePioneer::Options o;
  o.still_open = true;
  test::FakePioneer robot(open_pty(), o);
  ArcosClient p(open_serial(robot.slave_path(), 9600), ArcosClientOptions{});
  MonotonicClock clock;
  auto connected = p.connect(clock);
  ASSERT_TRUE(connected) << connected.error().what;
  EXPECT_EQ(p.counters().still_open_recoveries, 1u);
  EXPECT_EQ(robot.closes(), 1);
  EXPECT_EQ(robot.opens(), 1);
}

TEST(PioneerOverPty, SlowRobotAnswersAfterRetries) {
  test::FakePioneer::Options o;
  o.ignore_syncs = 2;
  test::FakePioneer robot(open_pty(), o);
  ArcosClientOptions po;
  po.sync_timeout_ms = 150;
  po.bauds = {9600, 38400};  // cycles the (meaningless on a pty) line speed on each silence
  ArcosClient p(open_serial(robot.slave_path(), 9600), po);
  MonotonicClock clock;
  auto connected = p.connect(clock);
  ASSERT_TRUE(connected) << connected.error().what;
  EXPECT_EQ(p.counters().sync_timeouts, 2u);
}

}  // namespace
