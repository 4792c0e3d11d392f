#pragma once
// The Pioneer 3 client driver: ARCOS over a ByteStream (docs/robot-io.md section 1).
//
//   connect:  SYNC0 -> SYNC1 -> SYNC2 (each after the previous echo, sync_timeout_ms per reply), with
//             recovery: a SIP during sync means the robot is still open from an earlier session (send
//             CLOSE, drain, resync); before SYNC0 a stop (VEL 0 + RVEL 0), so that a robot still open
//             from a killed session, which ARCOS resumes on any traffic, stops at our first packet; an unexpected reply restarts at SYNC0; silence retries (cycling the
//             baud list on a tty) up to sync_attempts. Then OPEN, ENABLE 1, the motion profile, and the
//             first SIP. Subclass from the SYNC2 strings picks the conversion factors.
//   running:  poll() reads whatever arrived (never blocks), decodes SIPs (odometry with 15-bit unwrap,
//             velocities, battery, stall/bumper bits, motor flags), counts and skips everything bad; a
//             reset packet (0xFF, or 0xFE in maintenance mode: the microcontroller restarted) ends the
//             link at once (writes still go out, so the stop sequence can follow);
//             velocity commands as VEL + RVEL or VEL2; pulse() keeps the 2 s server watchdog fed.
//   shutdown: zero velocity, STOP, CLOSE.
//
// Contract: one thread owns a Pioneer (the motor thread; the closed-loop simulation steps it from its
// own loop). Every call returns within its stated time; nothing throws after construction. Time is
// passed in (`now_ns`, from a mrnav::Clock), so the driver runs on simulated time as well.
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "mrnav/core/error.hpp"
#include "mrnav/core/geometry.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/robot/arcos.hpp"
#include "mrnav/robot/sonar.hpp"
#include "mrnav/robot/stream.hpp"

namespace mrnav::robot {

enum class DriveMode { VelRvel, Vel2 };

struct ArcosClientOptions {
  int sync_timeout_ms = 1000;       // per handshake reply (ARIA waits 1000 ms)
  int sync_attempts = 10;           // silent or failed attempts before giving up
  int drain_ms = 300;               // after CLOSE when the robot was still open
  int first_sip_timeout_ms = 2000;  // after OPEN
  std::vector<int> bauds;           // baud search order on a tty (first = the configured one)
  std::string subclass;             // empty: from SYNC2; else forces the conversion factors
  std::string fallback_subclass = "p3dx-sh";  // when SYNC2 names a subclass we have no factors for
  bool enable_motors = true;        // ENABLE 1 after OPEN (motors come up disabled)
  bool sonar = false;               // SONAR 1/0 after OPEN
  DriveMode drive = DriveMode::VelRvel;
  // Motion profile sent after OPEN; 0 leaves the robot's FLASH default.
  int max_vel_mm_s = 0;      // SETV
  int max_rvel_deg_s = 0;    // SETRV
  int accel_mm_s2 = 0;       // SETA (+)
  int decel_mm_s2 = 0;       // SETA (-)
  int rot_accel_deg_s2 = 0;  // SETRA
  int write_timeout_ms = 50;
  int64_t mid_packet_gap_ns = 100'000'000;  // drop a partial frame after this gap (ARIA)
};

// What the robot last reported, converted to SI units. Trivially copyable (it crosses threads by value).
struct RobotState {
  int64_t t_ns = 0;       // when the SIP arrived (the driver's clock)
  uint64_t sips = 0;      // SIPs decoded so far
  Pose2 odometry;         // metres, radians; odometry frame of the robot (x forward, y left, theta CCW)
  double v_mps = 0.0;     // translational velocity from the wheel speeds
  double w_radps = 0.0;   // rotational velocity (ROTVEL when sent, else (R - L)/2 * DiffConvFactor)
  double left_mps = 0.0, right_mps = 0.0;  // the wheel speeds as reported
  double battery_v = 0.0;
  bool moving = false;    // SIP type 0x33
  bool motors_enabled = false;
  bool left_stall = false;
  bool right_stall = false;
  uint8_t front_bumpers = 0;  // bits of the front bumper segments (only meaningful on robots that have them)
  uint8_t rear_bumpers = 0;
  uint16_t flags = 0;
  // The newest echo of each sonar transducer (by its number), with the time its SIP arrived.
  SonarEchoes sonar{};
};

enum class ConnectState { Idle, Syncing, Draining, Opening, Connected, Failed };

class ArcosClient {
 public:
  struct Counters {
    arcos::PacketReader::Counters reader;
    uint64_t bad_sips = 0;          // valid frames whose SIP payload did not parse
    uint64_t other_packets = 0;     // valid frames of types we do not use (config, encoder, ...)
    uint64_t sync_restarts = 0;     // unexpected replies during sync
    uint64_t still_open_recoveries = 0;
    uint64_t sync_timeouts = 0;
    uint64_t commands_sent = 0;
    uint64_t bytes_sent = 0;
    uint64_t bytes_received = 0;
    uint64_t write_failures = 0;    // writes that timed out (whole or in part) or failed
  };

  ArcosClient(std::unique_ptr<ByteStream> stream, ArcosClientOptions options);

  // --- Handshake, steppable: start_connect once, then step_connect until Connected or Failed. Each step
  // reads what arrived and sends what is due; it never waits.
  void start_connect(int64_t now_ns);
  ConnectState step_connect(int64_t now_ns);
  // Handshake in one call on a real clock: steps and waits on the stream (at most the sum of the
  // per-step timeouts). Fails with the reason (failure()).
  Expected<> connect(const Clock& clock);
  ConnectState connect_state() const { return connect_state_; }
  const std::string& failure() const { return failure_; }

  // --- Connected operation.
  // Reads and decodes everything available without waiting. False when the link is gone (reason in
  // link_error()); a timed-out read is not an error.
  bool poll(int64_t now_ns);
  // Feeds bytes as if they had been read (poll() uses it; fuzzing and tests call it directly).
  void ingest(std::span<const uint8_t> bytes, int64_t now_ns);
  // Velocity command: VEL + RVEL (mm/s, deg/s rounded) or VEL2 (wheel speeds in Vel2Divisor units).
  bool send_velocity(double v_mps, double w_radps, int64_t now_ns);
  bool send_stop_motion(int64_t now_ns) { return send_velocity(0.0, 0.0, now_ns); }
  bool pulse(int64_t now_ns);
  bool send(const arcos::Packet& p, int64_t now_ns);
  // Zero velocity, STOP, CLOSE. Returns false if the link failed on the way.
  bool shutdown(int64_t now_ns);

  // False once the link is gone: an I/O failure, or the robot's reset packet (link_error() says which).
  bool link_ok() const { return link_error_.empty(); }
  // Whether writes can still go out (false only after an I/O failure; a reset robot still reads).
  bool can_write() const { return !io_failed_; }
  // True (once) when a write timed out or went out in part since the last call: the robot may hold a
  // half packet and has not got the command.
  bool take_write_fault() { return std::exchange(write_fault_, false); }
  const std::string& link_error() const { return link_error_; }
  const RobotState& state() const { return state_; }
  const arcos::SyncInfo& info() const { return info_; }
  const arcos::RobotParams& params() const { return params_; }
  // The counters so far (a copy: the owning thread's; other threads get them from the owner).
  Counters counters() const;
  // When the last packet went out whole.
  int64_t last_tx_ns() const { return last_tx_ns_; }
  int64_t last_rx_ns() const { return last_rx_ns_; }
  ByteStream& stream() { return *stream_; }
  // The velocity (mm/s, deg/s; or VEL2 units) last sent, to skip repeats.
  struct Sent {
    bool valid = false;
    int a = 0, b = 0;
    int64_t t_ns = 0;
  };
  const Sent& last_velocity() const { return sent_; }
  // The integer units send_velocity() would send for (v, w): (mm/s, deg/s) or VEL2 (left, right).
  std::pair<int, int> velocity_units(double v_mps, double w_radps) const;

 private:
  void handle(const arcos::Packet& p, int64_t now_ns);
  void handle_sip(const arcos::Packet& p, int64_t now_ns);
  void send_sync(uint8_t n, int64_t now_ns);
  void restart_sync(int64_t now_ns);
  void after_sync2(const arcos::Packet& p, int64_t now_ns);
  void fail(std::string why);
  void link_failed(const IoResult& r, const char* doing);

  std::unique_ptr<ByteStream> stream_;
  ArcosClientOptions options_;
  arcos::PacketReader reader_;
  arcos::Sip sip_;
  arcos::Odometry odometry_;
  arcos::SyncInfo info_;
  arcos::RobotParams params_;
  RobotState state_;
  Counters counters_;

  ConnectState connect_state_ = ConnectState::Idle;
  uint8_t awaiting_ = 0;          // sync reply we wait for
  int64_t deadline_ns_ = 0;       // of the current handshake step
  int attempts_ = 0;
  size_t baud_index_ = 0;
  std::string failure_;
  std::string link_error_;
  bool io_failed_ = false;
  bool write_fault_ = false;
  int64_t last_tx_ns_ = 0;
  int64_t last_rx_ns_ = 0;
  int64_t last_byte_ns_ = 0;
  Sent sent_;
};

const char* to_string(ConnectState s);

}  // namespace mrnav::robot
