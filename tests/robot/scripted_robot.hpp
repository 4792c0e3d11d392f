#pragma once
// A robot played step by step by a test, on simulated time: the test holds the robot's end of a socket
// pair, reads what the driver sent and writes the replies it wants, so that handshakes, timeouts and
// the motor loop are exercised deterministically (no threads, no wall clock).
#include <memory>
#include <string>
#include <vector>

#include "mrnav/robot/arcos_client.hpp"

namespace mrnav::test {

struct ScriptedRobot {
  std::unique_ptr<robot::ByteStream> link;
  robot::arcos::PacketReader reader;

  // Every command the driver has sent since the last call (an undecodable one fails the test).
  std::vector<robot::arcos::Command> commands();
  void send(const robot::arcos::Packet& p);
  void send_bytes(const std::vector<uint8_t>& b);
};

std::vector<uint8_t> bytes_of(const robot::arcos::Packet& p);
robot::arcos::Sip sample_sip(uint16_t x = 100, uint8_t battery = 125);

struct ScriptedConnection {
  std::unique_ptr<robot::ArcosClient> pioneer;
  ScriptedRobot robot;
  int64_t now = 0;
};

// The whole handshake on simulated time (1 ms per step): the robot echoes each sync packet, names
// itself "scripted" of `subclass`, and sends its first SIP. The commands of the handshake are consumed.
// The driver's first packets are a stop (VEL 0, RVEL 0), then SYNC0 (checked here).
ScriptedConnection connect_scripted(robot::ArcosClientOptions options = {}, const std::string& subclass = "p3dx-sh");
// The same over a given pair of ends (a test wraps the driver's end to inject faults).
ScriptedConnection connect_scripted(std::unique_ptr<robot::ByteStream> driver_end,
                                    std::unique_ptr<robot::ByteStream> robot_end, robot::ArcosClientOptions options = {},
                                    const std::string& subclass = "p3dx-sh");

}  // namespace mrnav::test
