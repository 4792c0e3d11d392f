#include "scripted_robot.hpp"

#include <gtest/gtest.h>

namespace mrnav::test {

using namespace robot;

std::vector<arcos::Command> ScriptedRobot::commands() {
  std::vector<arcos::Command> out;
  uint8_t buf[512];
  for (;;) {
    auto r = link->read(buf, 0);
    if (!r.ok()) break;
    reader.feed(std::span<const uint8_t>(buf, r.bytes));
  }
  while (auto p = reader.next()) {
    auto c = arcos::parse_command(*p);
    EXPECT_TRUE(c) << "the driver sent an undecodable command";
    if (c) out.push_back(*c);
  }
  return out;
}

void ScriptedRobot::send(const arcos::Packet& p) { ASSERT_TRUE(link->write(p.bytes(), 100).ok()); }
void ScriptedRobot::send_bytes(const std::vector<uint8_t>& b) { ASSERT_TRUE(link->write(b, 100).ok()); }

std::vector<uint8_t> bytes_of(const arcos::Packet& p) { return {p.bytes().begin(), p.bytes().end()}; }

arcos::Sip sample_sip(uint16_t x, uint8_t battery) {
  arcos::Sip s;
  s.xpos = x;
  s.ypos = 50;
  s.thpos = 1024;  // 90 degrees
  s.left_vel = 90;
  s.right_vel = 110;
  s.battery = battery;
  s.flags = 1;
  return s;
}

ScriptedConnection connect_scripted(ArcosClientOptions options, const std::string& subclass) {
  auto pair = make_stream_pair();
  return connect_scripted(std::move(pair.a), std::move(pair.b), std::move(options), subclass);
}

ScriptedConnection connect_scripted(std::unique_ptr<ByteStream> driver_end, std::unique_ptr<ByteStream> robot_end,
                                    ArcosClientOptions options, const std::string& subclass) {
  constexpr int64_t kMs = 1'000'000;
  ScriptedConnection c{std::make_unique<ArcosClient>(std::move(driver_end), options), ScriptedRobot{std::move(robot_end), {}},
                       0};
  c.pioneer->start_connect(c.now);
  for (uint8_t n = 0; n < 3; ++n) {
    auto cmds = c.robot.commands();
    if (n == 0) {
      // A stop first: a robot still open from a killed session resumes its old setpoint on any traffic.
      EXPECT_EQ(cmds.size(), 3u);
      EXPECT_TRUE(cmds.size() >= 2 && cmds[0].number == 11 && cmds[0].value == 0 && cmds[1].number == 21 &&
                  cmds[1].value == 0)
          << "the first packets are VEL 0 and RVEL 0";
      if (cmds.size() >= 2) cmds.erase(cmds.begin(), cmds.begin() + 2);
    }
    EXPECT_EQ(cmds.size(), 1u);
    EXPECT_EQ(cmds.empty() ? 255 : cmds[0].number, n);
    c.robot.send(n < 2 ? arcos::command(n) : arcos::build_sync2({"scripted", "Pioneer", subclass}));
    c.now += kMs;
    EXPECT_EQ(c.pioneer->step_connect(c.now), n < 2 ? ConnectState::Syncing : ConnectState::Opening);
  }
  c.robot.send(arcos::build_sip(sample_sip()));
  c.now += kMs;
  EXPECT_EQ(c.pioneer->step_connect(c.now), ConnectState::Connected);
  c.robot.commands();
  return c;
}

}  // namespace mrnav::test
