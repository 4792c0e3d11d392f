#include "mrnav/robot/arcos.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include <fmt/core.h>

namespace mrnav::robot::arcos {

uint16_t checksum(std::span<const uint8_t> body) {
  uint32_t c = 0;
  size_t i = 0;
  for (; i + 1 < body.size(); i += 2) c = (c + ((uint32_t(body[i]) << 8) | body[i + 1])) & 0xFFFF;
  if (i < body.size()) c ^= body[i];
  return static_cast<uint16_t>(c);
}

Packet Packet::from_body(std::span<const uint8_t> body) {
  Packet p;
  const size_t n = std::min(body.size(), kMaxCount - 2);
  p.bytes_[0] = kHeader0;
  p.bytes_[1] = kHeader1;
  p.bytes_[2] = static_cast<uint8_t>(n + 2);
  std::memcpy(p.bytes_.data() + 3, body.data(), n);
  const uint16_t c = checksum(body.first(n));
  p.bytes_[3 + n] = static_cast<uint8_t>(c >> 8);
  p.bytes_[4 + n] = static_cast<uint8_t>(c & 0xFF);
  p.size_ = n + 5;
  return p;
}

Packet command(Cmd c) { return command(static_cast<uint8_t>(c)); }

Packet command(uint8_t number) {
  const uint8_t body[1] = {number};
  return Packet::from_body(body);
}

Packet command_int(Cmd c, int value) {
  const int mag = std::min(std::abs(value), 32767);
  const uint8_t body[4] = {static_cast<uint8_t>(c), value < 0 ? kArgNInt : kArgInt, static_cast<uint8_t>(mag & 0xFF),
                           static_cast<uint8_t>((mag >> 8) & 0xFF)};
  return Packet::from_body(body);
}

Packet command_str(Cmd c, std::string_view s) {
  std::array<uint8_t, kMaxClientBody> body{};
  const size_t n = std::min(s.size(), kMaxClientBody - 3);
  body[0] = static_cast<uint8_t>(c);
  body[1] = kArgStr;
  body[2] = static_cast<uint8_t>(n);
  std::memcpy(body.data() + 3, s.data(), n);
  return Packet::from_body(std::span<const uint8_t>(body.data(), n + 3));
}

Packet vel2(int left_units, int right_units) {
  const int l = std::clamp(left_units, -128, 127), r = std::clamp(right_units, -128, 127);
  // ARIA: com2Bytes(VEL2, left, right) = comInt((left << 8) | (right & 0xff)) as a signed 16-bit value.
  const int16_t packed = static_cast<int16_t>((l << 8) | (r & 0xFF));
  return command_int(Cmd::Vel2, packed);
}

void unpack_vel2(int value, int& left_units, int& right_units) {
  const uint16_t u = static_cast<uint16_t>(static_cast<int16_t>(value));
  left_units = static_cast<int8_t>(u >> 8);
  right_units = static_cast<int8_t>(u & 0xFF);
}

Expected<Command> parse_command(const Packet& p) {
  const auto body = p.body();
  if (body.empty()) return fail("empty packet");
  Command c;
  c.number = body[0];
  if (body.size() == 1) return c;
  const uint8_t type = body[1];
  if (type == kArgInt || type == kArgNInt) {
    if (body.size() != 4) return fail("command {}: integer argument needs 2 bytes, got {}", c.number, body.size() - 2);
    const int mag = body[2] | (body[3] << 8);
    c.arg = Command::Arg::Int;
    c.value = type == kArgInt ? mag : -mag;
    return c;
  }
  if (type == kArgStr) {
    if (body.size() < 3 || body.size() != size_t(body[2]) + 3)
      return fail("command {}: string argument length does not match the packet", c.number);
    c.arg = Command::Arg::Str;
    c.text.assign(reinterpret_cast<const char*>(body.data() + 3), body[2]);
    return c;
  }
  return fail("command {}: unknown argument type 0x{:02X}", c.number, type);
}

void PacketReader::feed(std::span<const uint8_t> bytes) {
  while (!bytes.empty()) {
    if (size_ == buf_.size()) {
      // Full of bytes that never formed a packet: drop the oldest half as garbage.
      counters_.garbage_bytes += buf_.size() / 2;
      drop(buf_.size() / 2);
    }
    const size_t n = std::min(bytes.size(), buf_.size() - size_);
    std::memcpy(buf_.data() + size_, bytes.data(), n);
    size_ += n;
    bytes = bytes.subspan(n);
  }
}

void PacketReader::drop(size_t n) {
  n = std::min(n, size_);
  std::memmove(buf_.data(), buf_.data() + n, size_ - n);
  size_ -= n;
}

void PacketReader::discard_partial() {
  if (size_ == 0) return;
  ++counters_.dropped_partial;
  size_ = 0;
}

std::optional<Packet> PacketReader::next() {
  for (;;) {
    // Find the header.
    size_t skip = 0;
    while (skip < size_ && !(buf_[skip] == kHeader0 && (skip + 1 == size_ || buf_[skip + 1] == kHeader1))) ++skip;
    if (skip > 0) {
      counters_.garbage_bytes += skip;
      drop(skip);
    }
    if (size_ < 3) return std::nullopt;
    const size_t count = buf_[2];
    if (count < kMinCount || count > kMaxCount) {
      ++counters_.bad_count;
      drop(1);  // resync after this header
      continue;
    }
    if (size_ < count + 3) return std::nullopt;
    const std::span<const uint8_t> body(buf_.data() + 3, count - 2);
    const uint16_t want = static_cast<uint16_t>((buf_[count + 1] << 8) | buf_[count + 2]);
    if (checksum(body) != want) {
      ++counters_.bad_checksum;
      drop(1);  // a real packet may start inside this one
      continue;
    }
    Packet p;
    std::memcpy(p.bytes_.data(), buf_.data(), count + 3);
    p.size_ = count + 3;
    drop(count + 3);
    ++counters_.packets;
    return p;
  }
}

std::optional<SyncInfo> parse_sync2(const Packet& p) {
  const auto pl = p.payload();
  if (p.type() != kSync2) return std::nullopt;
  SyncInfo info;
  std::string* fields[3] = {&info.name, &info.robot_class, &info.subclass};
  size_t field = 0;
  for (uint8_t b : pl) {
    if (field >= 3) break;
    if (b == 0) ++field;
    else fields[field]->push_back(static_cast<char>(b));
  }
  if (field < 3) return std::nullopt;
  return info;
}

Packet build_sync2(const SyncInfo& info) {
  std::vector<uint8_t> body{kSync2};
  for (const std::string* s : {&info.name, &info.robot_class, &info.subclass}) {
    body.insert(body.end(), s->begin(), s->end());
    body.push_back(0);
  }
  return Packet::from_body(body);
}

namespace {
struct Cursor {
  std::span<const uint8_t> d;
  size_t at = 0;
  bool has(size_t n) const { return at + n <= d.size(); }
  uint8_t u8() { return d[at++]; }
  uint16_t u16() {
    const uint16_t v = static_cast<uint16_t>(d[at] | (d[at + 1] << 8));
    at += 2;
    return v;
  }
  int16_t s16() { return static_cast<int16_t>(u16()); }
};
void put16(std::vector<uint8_t>& b, uint16_t v) {
  b.push_back(static_cast<uint8_t>(v & 0xFF));
  b.push_back(static_cast<uint8_t>(v >> 8));
}
}  // namespace

Expected<Sip> parse_sip(const Packet& p, Sip& s) {
  if (p.type() != kSipStopped && p.type() != kSipMoving)
    return fail("packet type 0x{:02X} is not a standard SIP", p.type());
  Cursor c{p.payload()};
  if (!c.has(19)) return fail("SIP too short: {} payload bytes, need 19", c.d.size());
  s.moving = p.type() == kSipMoving;
  s.xpos = c.u16() & 0x7FFF;
  s.ypos = c.u16() & 0x7FFF;
  s.thpos = c.s16();
  s.left_vel = c.s16();
  s.right_vel = c.s16();
  s.battery = c.u8();
  s.stall_bumpers_lo = c.u8();
  s.stall_bumpers_hi = c.u8();
  s.control = c.s16();
  s.flags = c.u16();
  s.compass = c.u8();
  const uint8_t n = c.u8();
  if (!c.has(size_t(n) * 3)) return fail("SIP too short for its {} sonar readings", n);
  s.sonars.clear();
  for (uint8_t i = 0; i < n; ++i) {
    const uint8_t num = c.u8();
    s.sonars.push_back({num, c.u16()});
  }
  auto opt8 = [&](std::optional<uint8_t>& f) { f = c.has(1) ? std::optional<uint8_t>(c.u8()) : std::nullopt; };
  opt8(s.grip_state);
  opt8(s.anport);
  opt8(s.analog);
  opt8(s.digin);
  opt8(s.digout);
  s.battery_x10 = c.has(2) ? std::optional<uint16_t>(c.u16()) : std::nullopt;
  opt8(s.charge_state);
  s.rot_vel = c.has(2) ? std::optional<int16_t>(c.s16()) : std::nullopt;
  return s;
}

Packet build_sip(const Sip& s) {
  std::vector<uint8_t> b;
  b.reserve(64 + s.sonars.size() * 3);
  b.push_back(s.moving ? kSipMoving : kSipStopped);
  put16(b, s.xpos & 0x7FFF);
  put16(b, s.ypos & 0x7FFF);
  put16(b, static_cast<uint16_t>(s.thpos));
  put16(b, static_cast<uint16_t>(s.left_vel));
  put16(b, static_cast<uint16_t>(s.right_vel));
  b.push_back(s.battery);
  b.push_back(s.stall_bumpers_lo);
  b.push_back(s.stall_bumpers_hi);
  put16(b, static_cast<uint16_t>(s.control));
  put16(b, s.flags);
  b.push_back(s.compass);
  b.push_back(static_cast<uint8_t>(s.sonars.size()));
  for (const auto& r : s.sonars) {
    b.push_back(r.number);
    put16(b, r.range);
  }
  // Trailing fields in order; each only if it and all before it are present.
  for (const auto* f : {&s.grip_state, &s.anport, &s.analog, &s.digin, &s.digout}) {
    if (!f->has_value()) return Packet::from_body(b);
    b.push_back(**f);
  }
  if (!s.battery_x10) return Packet::from_body(b);
  put16(b, *s.battery_x10);
  if (!s.charge_state) return Packet::from_body(b);
  b.push_back(*s.charge_state);
  if (!s.rot_vel) return Packet::from_body(b);
  put16(b, static_cast<uint16_t>(*s.rot_vel));
  return Packet::from_body(b);
}

std::optional<RobotParams> params_for_subclass(std::string_view subclass) {
  std::string s(subclass);
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
  constexpr double kAngle = 2.0 * M_PI / 4096.0;
  if (s == "p3dx-sh") return RobotParams{"p3dx-sh", 1.0, kAngle, 1.0, 1.0, 0.0056, 20, 2200, 500};
  if (s == "p3at-sh") return RobotParams{"p3at-sh", 1.0, kAngle, 1.0, 1.0, 0.0034, 20, 1200, 300};
  if (s == "p3dx") return RobotParams{"p3dx", 0.485, kAngle, 1.0, 1.0, 0.0056, 20, 2200, 500};
  if (s == "p3at") return RobotParams{"p3at", 0.465, kAngle, 1.0, 1.0, 0.0034, 20, 1200, 300};
  return std::nullopt;
}

void Odometry::update(const Sip& sip, const RobotParams& params) {
  auto step = [](uint16_t now, uint16_t last) {
    int d = int(now) - int(last);
    if (d > 0x1000) d -= 0x8000;
    else if (d < -0x1000) d += 0x8000;
    return d;
  };
  if (!started_) {
    started_ = true;
    count_x_ = sip.xpos;
    count_y_ = sip.ypos;
  } else {
    count_x_ += step(sip.xpos, last_x_);
    count_y_ += step(sip.ypos, last_y_);
  }
  last_x_ = sip.xpos;
  last_y_ = sip.ypos;
  x_ = double(count_x_) * params.dist_conv * 1e-3;
  y_ = double(count_y_) * params.dist_conv * 1e-3;
  theta_ = std::remainder(double(sip.thpos) * params.angle_conv, 2.0 * M_PI);
}

}  // namespace mrnav::robot::arcos
