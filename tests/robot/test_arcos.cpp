// ARCOS codec: the worked checksums of docs/robot-io.md, the real SIP test vector, framing and resync.
#include <fstream>
#include <random>

#include <gtest/gtest.h>

#include "mrnav/robot/arcos.hpp"
#include "test_support.hpp"

using namespace mrnav::robot::arcos;

namespace {

std::vector<uint8_t> bytes_of(const Packet& p) { return {p.bytes().begin(), p.bytes().end()}; }

TEST(Arcos, WorkedChecksumsFromTheSpec) {
  EXPECT_EQ(bytes_of(command(kSync0)), (std::vector<uint8_t>{0xFA, 0xFB, 0x03, 0x00, 0x00, 0x00}));
  EXPECT_EQ(bytes_of(command(Cmd::Open)), (std::vector<uint8_t>{0xFA, 0xFB, 0x03, 0x01, 0x00, 0x01}));
  EXPECT_EQ(bytes_of(command_int(Cmd::Enable, 1)),
            (std::vector<uint8_t>{0xFA, 0xFB, 0x06, 0x04, 0x3B, 0x01, 0x00, 0x05, 0x3B}));
  EXPECT_EQ(bytes_of(command_int(Cmd::Vel, -200)),
            (std::vector<uint8_t>{0xFA, 0xFB, 0x06, 0x0B, 0x1B, 0xC8, 0x00, 0xD3, 0x1B}));
  EXPECT_EQ(bytes_of(command_int(Cmd::RVel, 30)),
            (std::vector<uint8_t>{0xFA, 0xFB, 0x06, 0x15, 0x3B, 0x1E, 0x00, 0x33, 0x3B}));
  const uint8_t tty2[] = {0x2A, 0x2B, 0x02, 0x41, 0x42};
  EXPECT_EQ(checksum(tty2), 0x2C2E);
  const uint8_t overflow[] = {0xFF, 0xFF, 0x01, 0x02};
  EXPECT_EQ(checksum(overflow), 0x0101);
}

TEST(Arcos, RealSipVectorDecodes) {
  MRNAV_REQUIRE_DATA(path, "pioneer/sip-standard.bin");
  std::ifstream in(path, std::ios::binary);
  std::vector<uint8_t> raw((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  ASSERT_EQ(raw.size(), 36u);
  PacketReader r;
  r.feed(raw);
  auto p = r.next();
  ASSERT_TRUE(p) << "the real SIP must pass framing and checksum";
  EXPECT_EQ(p->type(), kSipStopped);
  EXPECT_EQ((raw[34] << 8) | raw[35], 0x11B4);
  Sip sip;
  auto s = parse_sip(*p, sip);
  ASSERT_TRUE(s) << s.error().what;
  EXPECT_FALSE(sip.moving);
  EXPECT_EQ(sip.xpos, 0);
  EXPECT_EQ(sip.battery, 0x90);  // 14.4 V
  ASSERT_EQ(sip.sonars.size(), 2u);
  EXPECT_EQ(sip.sonars[0].number, 4);
  EXPECT_EQ(sip.sonars[0].range, 0x7D00);
  EXPECT_EQ(sip.sonars[1].number, 7);
  ASSERT_TRUE(sip.digout.has_value());
  EXPECT_FALSE(sip.battery_x10.has_value());
  // Re-encoding reproduces the robot's bytes exactly.
  EXPECT_EQ(bytes_of(build_sip(sip)), raw);
}

TEST(Arcos, SplitReadsAndGarbageBeforeHeader) {
  const auto pkt = bytes_of(command_int(Cmd::Vel, 300));
  std::vector<uint8_t> stream = {0x00, 0xFA, 0x13, 0xFB, 0xFA};  // junk, including a lone FA
  stream.insert(stream.end(), pkt.begin(), pkt.end());
  PacketReader r;
  for (uint8_t b : stream) {  // one byte per read
    r.feed(std::span<const uint8_t>(&b, 1));
    if (auto p = r.next()) {
      EXPECT_EQ(bytes_of(*p), pkt);
      EXPECT_EQ(r.counters().garbage_bytes, 5u);
      return;
    }
  }
  FAIL() << "packet not found";
}

TEST(Arcos, BadCountsAndBadChecksumThenGoodFrame) {
  const auto good = bytes_of(command(Cmd::Pulse));
  for (uint8_t count : {uint8_t{0}, uint8_t{1}, uint8_t{2}, uint8_t{255}}) {
    PacketReader r;
    std::vector<uint8_t> s = {0xFA, 0xFB, count, 0x00, 0x00, 0x00};
    s.insert(s.end(), good.begin(), good.end());
    r.feed(s);
    auto p = r.next();
    ASSERT_TRUE(p) << "count " << int(count);
    EXPECT_EQ(bytes_of(*p), good);
    EXPECT_EQ(r.counters().bad_count, 1u);
    EXPECT_FALSE(r.next());
  }
  PacketReader r;
  auto bad = good;
  bad.back() ^= 0x01;
  bad.insert(bad.end(), good.begin(), good.end());
  r.feed(bad);
  auto p = r.next();
  ASSERT_TRUE(p);
  EXPECT_EQ(bytes_of(*p), good);
  EXPECT_EQ(r.counters().bad_checksum, 1u);
}

TEST(Arcos, EveryCorruptedVariantIsRejected) {
  Sip sip;
  sip.xpos = 1234, sip.thpos = -77, sip.left_vel = 100, sip.right_vel = -100, sip.battery = 130;
  sip.sonars = {{0, 500}, {1, 600}};
  const auto good = bytes_of(build_sip(sip));
  // Every single-bit flip, every truncation, every count byte.
  for (size_t i = 0; i < good.size(); ++i)
    for (int bit = 0; bit < 8; ++bit) {
      auto v = good;
      v[i] ^= uint8_t(1 << bit);
      PacketReader r;
      r.feed(v);
      while (auto p = r.next()) EXPECT_NE(bytes_of(*p), v) << "byte " << i << " bit " << bit;
      // whatever it returns must at least be internally valid, and cannot be the corrupted frame
    }
  for (size_t n = 0; n < good.size(); ++n) {
    PacketReader r;
    r.feed(std::span<const uint8_t>(good.data(), n));
    EXPECT_FALSE(r.next()) << "truncated to " << n;
  }
  for (int count = 0; count < 256; ++count) {
    if (count == good[2]) continue;
    auto v = good;
    v[2] = uint8_t(count);
    PacketReader r;
    r.feed(v);
    while (auto p = r.next()) EXPECT_EQ(checksum(p->body()), (p->bytes()[p->size() - 2] << 8) | p->bytes()[p->size() - 1]);
  }
}

TEST(Arcos, RandomBytesNeverYieldAnInvalidPacket) {
  std::mt19937 rng(42);
  for (int trial = 0; trial < 10000; ++trial) {
    std::vector<uint8_t> v(rng() % 300);
    for (auto& b : v) b = uint8_t(rng());
    if (v.size() > 2 && trial % 3 == 0) v[0] = 0xFA, v[1] = 0xFB;  // make header hits likely
    PacketReader r;
    r.feed(v);
    while (auto p = r.next()) {
      const auto b = p->bytes();
      ASSERT_EQ(b[0], 0xFA);
      ASSERT_EQ(b[1], 0xFB);
      ASSERT_EQ(size_t(b[2]) + 3, b.size());
      ASSERT_EQ(checksum(p->body()), (b[b.size() - 2] << 8) | b[b.size() - 1]);
    }
  }
}

TEST(Arcos, CommandsParseBack) {
  auto c = parse_command(command_int(Cmd::Vel, -200));
  ASSERT_TRUE(c);
  EXPECT_EQ(c->number, 11);
  EXPECT_EQ(c->value, -200);
  auto s = parse_command(command_str(Cmd::Close, "AB"));
  ASSERT_TRUE(s);
  EXPECT_EQ(s->text, "AB");
  int l = 0, r = 0;
  auto v = parse_command(vel2(-5, 7));
  ASSERT_TRUE(v);
  unpack_vel2(v->value, l, r);
  EXPECT_EQ(l, -5);
  EXPECT_EQ(r, 7);
  const uint8_t odd[] = {11, 0x44, 1, 0};
  EXPECT_FALSE(parse_command(Packet::from_body(odd)));
  const uint8_t short_int[] = {11, kArgInt, 1};
  EXPECT_FALSE(parse_command(Packet::from_body(short_int)));
}

TEST(Arcos, Sync2StringsRoundTrip) {
  auto p = build_sync2({"MyRobot", "Pioneer", "p3dx-sh"});
  auto info = parse_sync2(p);
  ASSERT_TRUE(info);
  EXPECT_EQ(info->robot_class, "Pioneer");
  EXPECT_EQ(info->subclass, "p3dx-sh");
  ASSERT_TRUE(params_for_subclass("P3DX-SH"));
  EXPECT_EQ(params_for_subclass("p3at-sh")->diff_conv, 0.0034);
  EXPECT_FALSE(params_for_subclass("b21r"));
}

TEST(Arcos, OdometryUnwrapsFifteenBitPositions) {
  const auto params = *params_for_subclass("p3dx-sh");
  Odometry odo;
  Sip s;
  s.xpos = 0x7FF0;
  odo.update(s, params);
  s.xpos = 0x0010;  // wrapped forward by 0x20
  odo.update(s, params);
  EXPECT_NEAR(odo.x(), (0x7FF0 + 0x20) * 1e-3, 1e-9);
  s.xpos = 0x7FF8;  // back again by 0x18
  odo.update(s, params);
  EXPECT_NEAR(odo.x(), (0x7FF0 + 0x08) * 1e-3, 1e-9);
  s.thpos = 1024;
  odo.update(s, params);
  EXPECT_NEAR(odo.theta(), M_PI / 2, 1e-3);
}

}  // namespace
