// Reliability of the driver's input path (issue 6): 10,000 random byte strings and every corrupted variant
// of a valid SIP (each bit flipped, each truncation, every count byte including 0-2 and 255) go through a
// connected Pioneer. Nothing may crash or hang, no bad packet may be accepted (the driver's SIP count
// must match an independent decoder's count of genuinely valid SIP frames), and a valid SIP after the
// damage must always be accepted.
#include <random>

#include <gtest/gtest.h>

#include "mrnav/robot/arcos_client.hpp"

using namespace mrnav;
using namespace mrnav::robot;

namespace {

constexpr int64_t kMs = 1'000'000;

std::vector<uint8_t> bytes_of(const arcos::Packet& p) { return {p.bytes().begin(), p.bytes().end()}; }

arcos::Sip marker_sip(uint8_t battery) {
  arcos::Sip s;
  s.xpos = 1000;
  s.ypos = 2000;
  s.thpos = -300;
  s.left_vel = 120;
  s.right_vel = 80;
  s.battery = battery;
  s.flags = 1;
  s.sonars = {{0, 500}, {3, 1500}};
  s.grip_state = 0, s.anport = 0, s.analog = 7, s.digin = 0, s.digout = 0;
  return s;
}

// A connected driver over a socket pair, the handshake scripted on simulated time.
struct Rig {
  std::unique_ptr<ArcosClient> pioneer;
  std::unique_ptr<ByteStream> robot;
  int64_t now = 0;

  Rig() {
    auto pair = make_stream_pair();
    pioneer = std::make_unique<ArcosClient>(std::move(pair.a), ArcosClientOptions{});
    robot = std::move(pair.b);
    pioneer->start_connect(now);
    uint8_t sink[512];
    for (uint8_t n = 0; n < 3; ++n) {
      while (robot->read(sink, 0).ok()) {
      }
      const auto reply = n < 2 ? arcos::command(n) : arcos::build_sync2({"r", "Pioneer", "p3dx-sh"});
      robot->write(reply.bytes(), 100);
      pioneer->step_connect(now += kMs);
    }
    robot->write(arcos::build_sip(marker_sip(1)).bytes(), 100);
    pioneer->step_connect(now += kMs);
    EXPECT_EQ(pioneer->connect_state(), ConnectState::Connected);
  }
};

// How many valid standard SIPs an independent decoder finds in these bytes.
uint64_t valid_sips_in(const std::vector<uint8_t>& bytes) {
  arcos::PacketReader r;
  r.feed(bytes);
  uint64_t n = 0;
  arcos::Sip sip;
  while (auto p = r.next()) {
    const auto b = p->bytes();
    EXPECT_EQ(arcos::checksum(p->body()), (b[b.size() - 2] << 8) | b[b.size() - 1]);
    if (arcos::parse_sip(*p, sip)) ++n;
  }
  return n;
}

// Feeds `damage`, waits out the mid-packet gap, then a valid marker SIP; checks what was accepted.
void check(Rig& rig, const std::vector<uint8_t>& damage, uint8_t marker, const std::string& what) {
  const uint64_t before = rig.pioneer->state().sips;
  const uint64_t genuine = valid_sips_in(damage);
  rig.pioneer->ingest(damage, rig.now += kMs);
  ASSERT_EQ(rig.pioneer->state().sips, before + genuine) << what << ": a bad packet was accepted as a SIP";
  rig.pioneer->ingest(bytes_of(arcos::build_sip(marker_sip(marker))), rig.now += 150 * kMs);
  ASSERT_EQ(rig.pioneer->state().sips, before + genuine + 1) << what << ": the valid SIP after it was lost";
  ASSERT_NEAR(rig.pioneer->state().battery_v, marker * 0.1, 1e-9) << what;
}

TEST(DriverReliability, TenThousandRandomByteStrings) {
  Rig rig;
  std::mt19937 rng(20130529);
  for (int trial = 0; trial < 10000; ++trial) {
    std::vector<uint8_t> v(rng() % 400);
    for (auto& b : v) b = static_cast<uint8_t>(rng());
    // Make header hits and plausible counts common, so that framing, not only the header search, is hit.
    if (v.size() > 3 && trial % 2 == 0) {
      const size_t at = rng() % (v.size() - 3);
      v[at] = 0xFA, v[at + 1] = 0xFB, v[at + 2] = static_cast<uint8_t>(rng() % 60);
    }
    if (trial % 5 == 0 && v.size() > 2) v[rng() % v.size()] = arcos::kSipStopped;
    check(rig, v, static_cast<uint8_t>(50 + trial % 200), "random string " + std::to_string(trial));
  }
  const auto& c = rig.pioneer->counters();
  EXPECT_GT(c.reader.garbage_bytes, 100000u);
  EXPECT_GT(c.reader.bad_count + c.reader.bad_checksum, 1000u);
  EXPECT_TRUE(rig.pioneer->link_ok());
}

TEST(DriverReliability, EveryCorruptedVariantOfAValidSip) {
  Rig rig;
  const auto good = bytes_of(arcos::build_sip(marker_sip(99)));
  int variants = 0;
  for (size_t i = 0; i < good.size(); ++i)
    for (int bit = 0; bit < 8; ++bit) {
      auto v = good;
      v[i] ^= static_cast<uint8_t>(1 << bit);
      check(rig, v, static_cast<uint8_t>(60 + variants++ % 100), "flip byte " + std::to_string(i) + " bit " + std::to_string(bit));
    }
  for (size_t n = 0; n < good.size(); ++n) {
    check(rig, std::vector<uint8_t>(good.begin(), good.begin() + static_cast<std::ptrdiff_t>(n)),
          static_cast<uint8_t>(60 + variants++ % 100), "truncated to " + std::to_string(n));
  }
  for (int count = 0; count < 256; ++count) {
    if (count == good[2]) continue;
    auto v = good;
    v[2] = static_cast<uint8_t>(count);
    check(rig, v, static_cast<uint8_t>(60 + variants++ % 100), "count byte " + std::to_string(count));
  }
  // The payload cut short but re-framed with a correct checksum: a valid frame, an invalid SIP.
  for (size_t n = 1; n < 20; ++n) {
    std::vector<uint8_t> body(good.begin() + 3, good.begin() + 3 + static_cast<std::ptrdiff_t>(n));
    const auto framed = bytes_of(arcos::Packet::from_body(body));
    const uint64_t bad_before = rig.pioneer->counters().bad_sips;
    check(rig, framed, static_cast<uint8_t>(60 + variants++ % 100), "short SIP payload " + std::to_string(n));
    EXPECT_EQ(rig.pioneer->counters().bad_sips, bad_before + 1);
  }
  EXPECT_EQ(variants, int(good.size()) * 8 + int(good.size()) + 255 + 19);
  EXPECT_TRUE(rig.pioneer->link_ok());
}

}  // namespace
