#pragma once
// ARCOS / P2OS packet protocol of the Pioneer 3 (see docs/robot-io.md section 1):
//   FA FB | count N | N-2 bytes of body (command or packet type, then arguments / payload) | checksum BE
// N counts the body and the checksum. 16-bit arguments and payload fields are little-endian; the
// checksum is big-endian. Shared by the client driver (robot::ArcosClient) and the simulated Pioneer.
//
// Nothing here allocates after construction or throws on bad bytes: bad input is counted and skipped.
#include <array>
#include <cstddef>
#include <cstdint>
#include <expected>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "mrnav/core/error.hpp"

namespace mrnav::robot::arcos {

inline constexpr uint8_t kHeader0 = 0xFA;
inline constexpr uint8_t kHeader1 = 0xFB;
inline constexpr size_t kMinCount = 3;    // type byte + checksum
inline constexpr size_t kMaxCount = 249;  // newer ARCOS manuals; MobileSim drops payloads over 200
inline constexpr size_t kMaxPacket = kMaxCount + 3;
inline constexpr size_t kMaxClientBody = 200;  // keep client packets within what every server accepts

// Command numbers (ARIA ArCommands.h).
enum class Cmd : uint8_t {
  Pulse = 0,  // also SYNC0
  Open = 1,   // also SYNC1
  Close = 2,  // also SYNC2
  Enable = 4,
  SetA = 5,
  SetV = 6,
  SetO = 7,
  Move = 8,
  Rotate = 9,
  SetRv = 10,
  Vel = 11,
  Head = 12,
  DHead = 13,
  RVel = 21,
  SetRa = 23,
  Sonar = 28,
  Stop = 29,
  Vel2 = 32,
  BumpStall = 44,
  HostBaud = 50,
  EStop = 55,
  Reset = 253,
};
inline constexpr uint8_t kSync0 = 0, kSync1 = 1, kSync2 = 2;

// Argument type bytes.
inline constexpr uint8_t kArgInt = 0x3B;   // value >= 0, 2 bytes LE
inline constexpr uint8_t kArgNInt = 0x1B;  // value < 0, 2 bytes LE of |value|
inline constexpr uint8_t kArgStr = 0x2B;   // length byte, then the bytes

// Server packet types.
inline constexpr uint8_t kSipStopped = 0x32;
inline constexpr uint8_t kSipMoving = 0x33;
// Sent by the controller when it restarts (a reset, a brown-out; 0xFE: into maintenance mode).
inline constexpr uint8_t kResetPacket = 0xFF;
inline constexpr uint8_t kMaintenancePacket = 0xFE;

// The checksum of a body (bytes from offset 3 up to the checksum): sum of big-endian 16-bit words,
// masked to 16 bits; an odd last byte is XORed into the low byte.
uint16_t checksum(std::span<const uint8_t> body);

// One framed packet, stored inline (no allocation).
class Packet {
 public:
  Packet() = default;
  // Frames `body` (command/type byte first). Bodies longer than kMaxCount - 2 are truncated: callers
  // build bodies of known size.
  static Packet from_body(std::span<const uint8_t> body);

  std::span<const uint8_t> bytes() const { return {bytes_.data(), size_}; }
  std::span<const uint8_t> body() const { return size_ >= 5 ? std::span<const uint8_t>(bytes_.data() + 3, size_ - 5) : std::span<const uint8_t>(); }
  // Payload after the command/type byte.
  std::span<const uint8_t> payload() const { auto b = body(); return b.empty() ? b : b.subspan(1); }
  uint8_t type() const { return size_ > 3 ? bytes_[3] : 0; }
  size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }

 private:
  friend class PacketReader;
  std::array<uint8_t, kMaxPacket> bytes_{};
  size_t size_ = 0;
};

// Client commands.
Packet command(Cmd c);                          // no argument (PULSE, OPEN, CLOSE, STOP, ...)
Packet command(uint8_t number);                 // sync packets by number
Packet command_int(Cmd c, int value);           // ARGINT / ARGNINT (|value| clamped to 32767)
Packet command_str(Cmd c, std::string_view s);  // ARGSTR (at most kMaxClientBody - 3 bytes)
// VEL2: left and right wheel speeds in units of the robot's Vel2Divisor, each clamped to [-128, 127];
// packed high byte = left, low byte = right, sent as a signed 16-bit ARGINT/ARGNINT as ARIA does.
Packet vel2(int left_units, int right_units);

// A decoded client command (the simulated Pioneer's view).
struct Command {
  uint8_t number = 0;
  enum class Arg { None, Int, Str } arg = Arg::None;
  int value = 0;
  std::string text;  // ARGSTR only
};
// Errors: "argument type 0x44 unknown", "ARGINT needs 2 bytes, got 1", ...
Expected<Command> parse_command(const Packet& p);
// VEL2 unpacking of a parsed command's value into (left, right) units.
void unpack_vel2(int value, int& left_units, int& right_units);

// Incremental reader of a byte stream: feed() what arrived, next() returns whole valid packets. It
// resynchronises on FA FB after garbage, rejects counts outside [3, 249] and bad checksums (counting
// each), and never grows: at most kBuffer bytes are held (older bytes are dropped as garbage).
class PacketReader {
 public:
  static constexpr size_t kBuffer = 4 * kMaxPacket;
  struct Counters {
    uint64_t packets = 0;        // valid packets returned
    uint64_t bad_checksum = 0;   // complete frames whose checksum did not match
    uint64_t bad_count = 0;      // count byte outside [3, 249]
    uint64_t garbage_bytes = 0;  // bytes skipped while looking for FA FB
    uint64_t dropped_partial = 0;  // partial frames discarded by discard_partial()
  };

  void feed(std::span<const uint8_t> bytes);
  std::optional<Packet> next();
  // Bytes of an unfinished frame (a frame started but not complete).
  bool has_partial() const { return size_ > 0; }
  // Drops an unfinished frame (the driver calls this after a >100 ms mid-packet gap, as ARIA does).
  void discard_partial();
  const Counters& counters() const { return counters_; }

 private:
  void drop(size_t n);
  std::array<uint8_t, kBuffer> buf_{};
  size_t size_ = 0;
  Counters counters_;
};

// SYNC2 reply: three NUL-terminated strings after the type byte (name, class, subclass).
struct SyncInfo {
  std::string name;
  std::string robot_class;
  std::string subclass;
};
std::optional<SyncInfo> parse_sync2(const Packet& p);
Packet build_sync2(const SyncInfo& info);

// Standard SIP (type 0x32 stopped / 0x33 moving), raw fields as sent (docs/robot-io.md section 1.7).
struct SonarReading {
  uint8_t number;
  uint16_t range;
};
struct Sip {
  bool moving = false;
  uint16_t xpos = 0;  // low 15 bits significant
  uint16_t ypos = 0;
  int16_t thpos = 0;  // 4096 units per turn on ARCOS P3
  int16_t left_vel = 0;
  int16_t right_vel = 0;
  uint8_t battery = 0;  // 0.1 V
  uint8_t stall_bumpers_lo = 0;  // bit0 left stall, bits 1-7 rear bumpers
  uint8_t stall_bumpers_hi = 0;  // bit0 right stall, bits 1-7 front bumpers
  int16_t control = 0;
  uint16_t flags = 0;  // bit0 motors enabled
  uint8_t compass = 0;
  std::vector<SonarReading> sonars;  // reserve before use to avoid allocation
  // Trailing fields, present only when the packet carries them.
  std::optional<uint8_t> grip_state, anport, analog, digin, digout;
  std::optional<uint16_t> battery_x10;
  std::optional<uint8_t> charge_state;
  std::optional<int16_t> rot_vel;  // 0.1 deg/s

  bool left_stall() const { return stall_bumpers_lo & 1; }
  bool right_stall() const { return stall_bumpers_hi & 1; }
  uint8_t rear_bumpers() const { return uint8_t(stall_bumpers_lo >> 1); }
  uint8_t front_bumpers() const { return uint8_t(stall_bumpers_hi >> 1); }
  bool motors_enabled() const { return flags & 1; }
};
// Errors name the field that did not fit: "SIP too short for SONAR readings (n=5)".
Expected<Sip> parse_sip(const Packet& p, Sip& out);
Packet build_sip(const Sip& sip);

// Conversion factors by robot subclass (ARIA params/*.p; docs/robot-io.md section 1.7).
struct RobotParams {
  std::string subclass;
  double dist_conv = 1.0;     // mm per position unit
  double angle_conv = 0.001534;  // rad per heading unit (2 pi / 4096)
  double vel_conv = 1.0;      // mm/s per velocity unit
  double range_conv = 1.0;    // mm per sonar unit
  double diff_conv = 0.0056;  // (R - L)/2 * diff_conv = rad/s
  int vel2_divisor = 20;      // mm/s per VEL2 unit
  double max_vel = 2200;      // mm/s
  double max_rvel = 500;      // deg/s
};
// Known subclasses: p3dx-sh, p3at-sh, p3dx, p3at (case-insensitive). Unknown: nullopt.
std::optional<RobotParams> params_for_subclass(std::string_view subclass);

// Unwraps SIP positions into a continuous pose in the robot's odometry frame (metres, radians): the
// 15-bit XPOS/YPOS counters are differenced and corrected by +-0x8000 when a step exceeds 0x1000
// (ARIA's rule); the first SIP sets the starting counts.
class Odometry {
 public:
  void reset() { started_ = false; }
  void update(const Sip& sip, const RobotParams& params);
  bool started() const { return started_; }
  double x() const { return x_; }
  double y() const { return y_; }
  double theta() const { return theta_; }

 private:
  bool started_ = false;
  uint16_t last_x_ = 0, last_y_ = 0;
  int64_t count_x_ = 0, count_y_ = 0;
  double x_ = 0, y_ = 0, theta_ = 0;
};

}  // namespace mrnav::robot::arcos
