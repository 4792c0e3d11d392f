// The simulated Pioneer over a real pseudo-terminal: a small client opens the device with termios as a
// serial port (raw 8N1, 9600 baud, VMIN = VTIME = 0), runs the full handshake and a velocity command, and
// checks the SIP odometry; in lockstep (deterministic) and free-running on the monotonic clock.
#include <cerrno>
#include <filesystem>
#include <thread>

#include <gtest/gtest.h>

#include "mrnav/core/time.hpp"
#include "mrnav/robot/arcos.hpp"
#include "mrnav/sim/clock.hpp"
#include "mrnav/sim/pioneer_pty.hpp"
#include "test_support.hpp"

// After the Vulkan headers (through test_support): termios.h defines B0, a name Vulkan-Hpp uses.
#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

using namespace mrnav;
using namespace mrnav::sim;
namespace arcos = mrnav::robot::arcos;
using std::chrono::milliseconds;

namespace {

constexpr int64_t kMs = 1'000'000;

// The client side: a serial port opened the way docs/robot-io.md section 1.4 says.
class SerialClient {
 public:
  explicit SerialClient(const std::string& device) {
    fd_ = ::open(device.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
    if (fd_ < 0) return;
    termios t{};
    ::tcgetattr(fd_, &t);
    ::cfmakeraw(&t);
    ::cfsetispeed(&t, B9600);
    ::cfsetospeed(&t, B9600);
    t.c_cflag |= CLOCAL | CREAD;
    t.c_cflag &= ~CRTSCTS;
    t.c_cc[VMIN] = 0;
    t.c_cc[VTIME] = 0;
    ::tcsetattr(fd_, TCSANOW, &t);
    ::tcflush(fd_, TCIOFLUSH);
  }
  ~SerialClient() {
    if (fd_ >= 0) ::close(fd_);
  }
  bool ok() const { return fd_ >= 0; }
  size_t send(const arcos::Packet& p) {
    const auto b = p.bytes();
    size_t done = 0;
    while (done < b.size()) {
      const ssize_t n = ::write(fd_, b.data() + done, b.size() - done);
      if (n > 0) done += size_t(n);
      else if (n < 0 && errno != EINTR && errno != EAGAIN) break;
    }
    return done;
  }
  // Reads whatever arrives within timeout_ms and decodes it.
  void poll_in(int timeout_ms) {
    pollfd p{fd_, POLLIN, 0};
    const int64_t end = monotonic_ns() + int64_t(timeout_ms) * kMs;
    for (;;) {
      const int64_t left = (end - monotonic_ns()) / kMs;
      if (::poll(&p, 1, int(std::max<int64_t>(0, left))) <= 0) break;
      uint8_t buf[512];
      const ssize_t n = ::read(fd_, buf, sizeof buf);
      if (n <= 0) break;
      reader_.feed(std::span<const uint8_t>(buf, size_t(n)));
      while (auto pk = reader_.next()) {
        if (pk->type() == arcos::kSipStopped || pk->type() == arcos::kSipMoving) {
          arcos::Sip s;
          if (arcos::parse_sip(*pk, s)) {
            odometry.update(s, *arcos::params_for_subclass("p3dx-sh"));
            sips.push_back(s);
          }
        } else {
          replies.push_back(*pk);
        }
      }
      if (left <= 0) break;
    }
  }
  // Waits until a reply (not a SIP) has come, up to timeout_ms.
  bool await_reply(size_t count, int timeout_ms) {
    const int64_t end = monotonic_ns() + int64_t(timeout_ms) * kMs;
    while (replies.size() < count && monotonic_ns() < end) poll_in(20);
    return replies.size() >= count;
  }
  std::vector<arcos::Packet> replies;
  std::vector<arcos::Sip> sips;
  arcos::Odometry odometry;

 private:
  int fd_ = -1;
  arcos::PacketReader reader_;
};

Scenario room() { return parse_scenario("[room]\nx = [-3, 10]\ny = [-4, 4]\n", "pty.toml"); }

// Lockstep: the test is the runner. It knows what the client wrote, so receive(n) makes delivery
// deterministic, and simulated time only moves in step().
TEST(SimPioneerPty, HandshakeAndVelocityOverARealPty) {
  PioneerPty sim(room());
  ASSERT_TRUE(sim.device().starts_with("/dev/pts/")) << sim.device();
  SerialClient client(sim.device());
  ASSERT_TRUE(client.ok()) << "cannot open " << sim.device();
  int64_t t = 0;
  auto exchange = [&](const arcos::Packet& p) {
    const size_t n = client.send(p);
    ASSERT_EQ(sim.receive(n, milliseconds(2000)), n) << "the pty delivered fewer bytes than were written";
    t += 10 * kMs;
    sim.step(t);
  };
  exchange(arcos::command(arcos::kSync0));
  ASSERT_TRUE(client.await_reply(1, 2000));
  exchange(arcos::command(arcos::kSync1));
  ASSERT_TRUE(client.await_reply(2, 2000));
  exchange(arcos::command(arcos::kSync2));
  ASSERT_TRUE(client.await_reply(3, 2000));
  EXPECT_EQ(client.replies[0].type(), arcos::kSync0);
  EXPECT_EQ(client.replies[1].type(), arcos::kSync1);
  const auto info = arcos::parse_sync2(client.replies[2]);
  ASSERT_TRUE(info);
  EXPECT_EQ(info->robot_class, "Pioneer");
  EXPECT_EQ(info->subclass, "p3dx-sh");
  exchange(arcos::command(arcos::Cmd::Open));
  exchange(arcos::command_int(arcos::Cmd::Enable, 1));
  exchange(arcos::command_int(arcos::Cmd::Vel, 300));
  const int64_t t_vel = t - 10 * kMs;  // VEL acted at the start of its step
  // 3 s of simulated time in 10 ms steps, a PULSE every 500 ms, the client reading as it goes.
  while (t < t_vel + 3000 * kMs) {
    if ((t - t_vel) % (500 * kMs) == 0) exchange(arcos::command(arcos::Cmd::Pulse));
    else sim.step(t += 10 * kMs);
    client.poll_in(0);
  }
  client.poll_in(200);
  ASSERT_GE(client.sips.size(), 29u);
  EXPECT_TRUE(client.sips.back().motors_enabled());
  EXPECT_EQ(client.sips.back().left_vel, 300);
  // The last SIP is at the last 100 ms tick after OPEN; its x = 0.15 m of ramp + 0.3 m/s after 1 s.
  const auto st = sim.status();
  EXPECT_NEAR(client.odometry.x(), st.odometry.x, 0.031) << "within one SIP period of motion";
  EXPECT_GT(client.odometry.x(), 0.6);
  EXPECT_NEAR(st.true_pose.x, 0.15 + 0.3 * ((t - t_vel) * 1e-9 - 1.0), 1e-9);
  EXPECT_EQ(st.counters.rejected(), 0u);
  EXPECT_EQ(st.counters.watchdog_halts, 0u);
  // The capture holds exactly the client's bytes.
  EXPECT_EQ(sim.capture().size(), st.counters.bytes_received);
}

TEST(SimPioneerPty, FreeRunningOnTheMonotonicClock) {
  const auto link = test::scratch_dir() / "pioneer";
  MonotonicClock clock;
  {
    PioneerPty sim(room(), link);
    ASSERT_TRUE(std::filesystem::is_symlink(link));
    sim.start(clock);
    SerialClient client(link.string());
    ASSERT_TRUE(client.ok());
    size_t expect = 0;
    for (uint8_t n : {arcos::kSync0, arcos::kSync1, arcos::kSync2}) {
      client.send(arcos::command(n));
      ASSERT_TRUE(client.await_reply(++expect, 2000)) << "sync " << int(n);
    }
    client.send(arcos::command(arcos::Cmd::Open));
    client.send(arcos::command_int(arcos::Cmd::Enable, 1));
    client.send(arcos::command_int(arcos::Cmd::Vel, 200));
    const int64_t start = monotonic_ns();
    while (monotonic_ns() - start < 1200 * kMs) {
      client.send(arcos::command(arcos::Cmd::Pulse));
      client.poll_in(200);
    }
    sim.stop();
    EXPECT_GE(client.sips.size(), 6u) << "about 10 SIPs a second";
    EXPECT_GT(client.odometry.x(), 0.0);
    EXPECT_TRUE(client.sips.back().moving);
    EXPECT_GT(sim.status().now_ns, 1000 * kMs);
  }
  EXPECT_FALSE(std::filesystem::exists(std::filesystem::symlink_status(link))) << "the link is removed at the end";
}

// Free-running on a simulated clock: the thread follows the clock, whatever the wall clock does.
TEST(SimPioneerPty, FreeRunningFollowsASimulatedClock) {
  SimulatedClock clock(0);
  PioneerPty sim(room());
  sim.start(clock);
  clock.advance(1500 * kMs);
  clock.set(1000 * kMs);  // ignored: time does not go back
  EXPECT_EQ(clock.now_ns(), 1500 * kMs);
  const int64_t until = monotonic_ns() + 2000 * kMs;
  while (sim.status().now_ns < 1500 * kMs && monotonic_ns() < until) std::this_thread::sleep_for(milliseconds(5));
  sim.stop();
  EXPECT_EQ(sim.status().now_ns, 1500 * kMs);
}

}  // namespace
