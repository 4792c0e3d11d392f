#pragma once
// The simulated Pioneer's controller: the ARCOS server side of docs/robot-io.md section 1, on simulated time,
// transport-free (bytes in, bytes out). It
//  - frames and checks client bytes with robot::arcos::PacketReader (bad checksums, bad counts, garbage
//    between packets are counted and skipped; it resynchronises on FA FB);
//  - answers the sync handshake (SYNC0 and SYNC1 echoed verbatim, SYNC2 answered with name, class
//    "Pioneer" and subclass), then OPEN starts the SIP stream (one standard SIP every sip_period of
//    simulated time, positions wrapped to 15 bits), motors disabled until ENABLE 1;
//  - obeys VEL, RVEL, ROTATE, VEL2, MOVE, HEAD, DHEAD, STOP, ESTOP, SETA, SETV, SETRA, SETRV, SETO,
//    ENABLE, PULSE, CLOSE, RESET, SONAR (BUMPSTALL and HOSTBAUD are accepted and change nothing);
//  - with SONAR 1 (off until then) fires the P3-DX's two sonar rings, three transducers of each per SIP
//    in ring order, each echo the nearest wall or box within its beam (5 rays over +-12.5 degrees from
//    the true pose; 5000 mm when nothing is within 5 m), carried in the SIP's sonar readings;
//  - halts the robot when no valid packet came for `watchdog` seconds and resumes the old setpoint when
//    traffic returns;
//  - drives the DiffDrive body (accelerations, odometry noise and slip, collisions: stall bits set).
// step(now) is the only thing that advances time; nothing reads a clock, so a run is deterministic.
//
// Contract: single-threaded; the owner (PioneerPty, a closed-loop runner, a test) serialises all calls.
#include <cstdint>
#include <span>
#include <vector>

#include "mrnav/robot/arcos.hpp"
#include "mrnav/sim/robot_model.hpp"
#include "mrnav/sim/scenario.hpp"

namespace mrnav::sim {

class ArcosServer {
 public:
  struct Counters {
    uint64_t bytes_received = 0;
    uint64_t packets = 0;          // valid frames
    uint64_t bad_checksum = 0;     // frames whose checksum did not match
    uint64_t bad_count = 0;        // count byte outside [3, 249]
    uint64_t garbage_bytes = 0;    // bytes skipped while looking for FA FB
    uint64_t bad_arguments = 0;    // valid frames whose argument did not parse (e.g. ARGINT with 1 byte)
    uint64_t ignored = 0;          // valid commands that mean nothing now (unknown number, before OPEN,
                                   // out-of-order sync)
    uint64_t commands = 0;         // commands obeyed
    uint64_t sips_sent = 0;
    uint64_t bytes_sent = 0;
    uint64_t capture_dropped = 0;  // received bytes beyond the capture limit (not kept)
    uint64_t watchdog_halts = 0;
    uint64_t collisions = 0;
    uint64_t rejected() const { return bad_checksum + bad_count + garbage_bytes + bad_arguments; }
  };

  // The scenario's robot section sets limits, start pose, noise, watchdog and SIP period; collisions are
  // checked against its room and boxes. Throws InputError when the start pose collides.
  explicit ArcosServer(const Scenario& scenario, size_t capture_limit = size_t(64) << 20);

  // Client bytes. Complete packets act at once, at the current simulated time.
  void receive(std::span<const uint8_t> bytes);
  // Advances simulated time to now_ns (no-op if not later than now()), emitting SIPs on the way.
  void step(int64_t now_ns);
  // Moves the bytes produced so far (sync replies, SIPs) into `into` (appended).
  void take_output(std::vector<uint8_t>& into);

  int64_t now() const { return now_; }
  bool open() const { return open_; }
  bool motors_enabled() const { return motors_; }
  bool halted() const { return halted_; }  // by the watchdog
  const DiffDrive& drive() const { return drive_; }
  const Counters& counters() const { return counters_; }
  const std::vector<uint8_t>& capture() const { return capture_; }  // every byte received, in order
  const robot::arcos::RobotParams& params() const { return params_; }
  const robot::arcos::SyncInfo& sync_info() const { return info_; }

 private:
  enum class TransMode { Velocity, Move, Wheels };
  enum class RotMode { Velocity, Heading };

  void handle(const robot::arcos::Packet& p);
  void handle_closed(const robot::arcos::Command& c, const robot::arcos::Packet& p);
  void handle_open(const robot::arcos::Command& c);
  void send(const robot::arcos::Packet& p);
  void send_sip();
  void targets(double& v, double& w);
  void reset_motion();

  const Scenario scenario_;
  robot::arcos::RobotParams params_;
  robot::arcos::SyncInfo info_;
  CollisionWorld world_;
  DiffDrive drive_;
  robot::arcos::PacketReader reader_;
  size_t capture_limit_;
  std::vector<uint8_t> capture_;
  std::vector<uint8_t> out_;
  Counters counters_;

  int64_t now_ = 0;
  int64_t last_rx_ = 0;
  int64_t next_sip_ = 0;
  int64_t watchdog_ns_, sip_period_ns_;
  int sync_ = 0;  // handshake step reached: 0 none, 1 after SYNC0, 2 after SYNC1, 3 after SYNC2
  bool open_ = false, motors_ = false, halted_ = false;
  bool sonar_ = false;
  int sonar_next_[2] = {0, 8};  // the next transducer of each ring to fire
  bool stalled_since_sip_ = false;

  TransMode trans_mode_ = TransMode::Velocity;
  RotMode rot_mode_ = RotMode::Velocity;
  double v_set_ = 0.0, w_set_ = 0.0;               // m/s, rad/s
  double left_set_ = 0.0, right_set_ = 0.0;        // m/s (VEL2)
  double move_target_ = 0.0, move_start_ = 0.0;    // m of encoder distance
  double heading_target_ = 0.0;                    // rad, odometry frame
  robot::arcos::Sip sip_;                          // reused: no allocation per SIP after the first
};

}  // namespace mrnav::sim
