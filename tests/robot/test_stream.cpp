// Byte streams: pty, socket pair and TCP round trips, timeouts, hang-up detection, open errors.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/robot/stream.hpp"

using namespace mrnav;
using namespace mrnav::robot;

namespace {

std::vector<uint8_t> read_all(ByteStream& s, size_t n, int timeout_ms) {
  std::vector<uint8_t> out;
  const int64_t deadline = monotonic_ns() + int64_t{timeout_ms} * 1'000'000;
  uint8_t buf[256];
  while (out.size() < n && monotonic_ns() < deadline) {
    auto r = s.read(buf, 20);
    if (r.ok()) out.insert(out.end(), buf, buf + r.bytes);
    else if (r.status != IoStatus::Timeout) break;
  }
  return out;
}

TEST(Stream, PtyIsARawSerialLine) {
  Pty pty = open_pty();
  auto client = open_serial(pty.slave_path, 9600);
  EXPECT_TRUE(client->is_serial());
  EXPECT_TRUE(client->set_baud(115200));
  // Bytes that a cooked tty would mangle: CR, NL, ^C, ^D, XON/XOFF, 0xFF.
  const std::vector<uint8_t> bytes = {0xFA, 0xFB, 0x0D, 0x0A, 0x03, 0x04, 0x11, 0x13, 0xFF, 0x00};
  ASSERT_TRUE(client->write(bytes, 100).ok());
  EXPECT_EQ(read_all(*pty.master, bytes.size(), 1000), bytes);
  ASSERT_TRUE(pty.master->write(bytes, 100).ok());
  EXPECT_EQ(read_all(*client, bytes.size(), 1000), bytes);
}

TEST(Stream, ReadTimesOutWithoutBlocking) {
  auto pair = make_stream_pair();
  uint8_t buf[8];
  const int64_t t0 = monotonic_ns();
  auto r = pair.a->read(buf, 30);
  EXPECT_EQ(r.status, IoStatus::Timeout);
  EXPECT_GE(monotonic_ns() - t0, 25'000'000);
  EXPECT_EQ(pair.a->read(buf, 0).status, IoStatus::Timeout);
  EXPECT_FALSE(pair.a->wait_readable(0));
}

TEST(Stream, HangupIsReportedAsClosed) {
  {
    auto pair = make_stream_pair();
    pair.b.reset();
    uint8_t buf[8];
    EXPECT_EQ(pair.a->read(buf, 50).status, IoStatus::Closed);
    const uint8_t x[1] = {1};
    EXPECT_EQ(pair.a->write(x, 50).status, IoStatus::Closed);
  }
  // A pty whose master goes away: the client (slave) reads EIO, which is a hang-up.
  Pty pty = open_pty();
  auto client = open_serial(pty.slave_path, 9600);
  pty.master.reset();
  pty.slave_hold.reset();
  uint8_t buf[8];
  const auto r = client->read(buf, 100);
  EXPECT_EQ(r.status, IoStatus::Closed) << describe(r);
}

TEST(Stream, TcpConnectsToALocalServer) {
  const int listener = ::socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(listener, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(listener, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  ASSERT_EQ(::listen(listener, 1), 0);
  socklen_t len = sizeof addr;
  ::getsockname(listener, reinterpret_cast<sockaddr*>(&addr), &len);
  const int port = ntohs(addr.sin_port);
  auto client = open_stream("tcp:127.0.0.1:" + std::to_string(port), 9600);
  EXPECT_FALSE(client->is_serial());
  EXPECT_FALSE(client->set_baud(9600));
  const int server = ::accept(listener, nullptr, nullptr);
  ASSERT_GE(server, 0);
  auto srv = adopt_fd(server, "server");
  const std::vector<uint8_t> bytes = {0xFA, 0xFB, 0x03, 0x00, 0x00, 0x00};
  ASSERT_TRUE(client->write(bytes, 100).ok());
  EXPECT_EQ(read_all(*srv, bytes.size(), 1000), bytes);
  ::close(listener);
}

TEST(Stream, OpenErrorsNameTheDevice) {
  try {
    open_serial("/dev/does-not-exist-mrnav", 9600);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("/dev/does-not-exist-mrnav"), std::string::npos) << e.what();
  }
  try {
    open_serial("/dev/null", 9600);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("not a serial port"), std::string::npos) << e.what();
  }
  EXPECT_THROW(open_serial("/dev/null", 1234), InputError);
  EXPECT_THROW(open_stream("tcp:localhost", 9600), InputError);
  EXPECT_THROW(open_stream("tcp:localhost:80x", 9600), InputError);
  EXPECT_THROW(open_stream("tcp:localhost:70000", 9600), InputError);
  EXPECT_TRUE(supported_baud(38400));
  EXPECT_FALSE(supported_baud(4800));
}

// One client per port: a second open while the first holds it fails naming the device; once the first
// closes, the port opens again.
TEST(Stream, SerialPortIsOpenedExclusively) {
  Pty pty = open_pty();
  auto first = open_serial(pty.slave_path, 9600);
  try {
    auto second = open_serial(pty.slave_path, 9600);
    ADD_FAILURE() << "a second client opened " << pty.slave_path;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(pty.slave_path + ": the serial port is in use"), std::string::npos) << e.what();
  }
  first.reset();
  EXPECT_NO_THROW(open_serial(pty.slave_path, 9600));
}

}  // namespace
