// libFuzzer: a connected Pioneer driver fed arbitrary bytes from the robot, with time advancing as the
// input says (so that the mid-packet gap rule is exercised). The driver must never crash, never accept a
// bad packet as a SIP (its SIP count must equal the number of valid SIP frames an independent reader
// finds in the same bytes, flushing partial frames at the same gaps), keep its state finite, and end the
// link exactly when those bytes hold a valid reset or maintenance packet.
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "mrnav/robot/arcos_client.hpp"

using namespace mrnav;
using namespace mrnav::robot;

namespace {
void require(bool ok) {
  if (!ok) __builtin_trap();
}

// Runs the handshake against a scripted robot on a socket pair, on simulated time.
std::unique_ptr<ArcosClient> connected(std::unique_ptr<ByteStream>& robot) {
  auto pair = make_stream_pair();
  auto p = std::make_unique<ArcosClient>(std::move(pair.a), ArcosClientOptions{});
  robot = std::move(pair.b);
  int64_t now = 0;
  p->start_connect(now);
  uint8_t sink[512];
  for (uint8_t n = 0; n < 3; ++n) {
    while (robot->read(sink, 0).ok()) {
    }
    const auto reply = n < 2 ? arcos::command(n) : arcos::build_sync2({"fuzz", "Pioneer", "p3dx-sh"});
    robot->write(reply.bytes(), 100);
    p->step_connect(now += 1'000'000);
  }
  arcos::Sip s;
  robot->write(arcos::build_sip(s).bytes(), 100);
  p->step_connect(now += 1'000'000);
  require(p->connect_state() == ConnectState::Connected);
  return p;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::unique_ptr<ByteStream> robot;
  auto p = connected(robot);
  const uint64_t base = p->state().sips;
  int64_t now = 10'000'000;
  size_t at = 0;
  std::vector<uint8_t> seen;
  uint64_t genuine = 0;
  bool reset = false;
  auto count_valid = [&] {
    // The independent reader: valid standard SIP frames in what was fed since the last flush.
    arcos::PacketReader r;
    arcos::Sip sip;
    for (size_t i = 0; i < seen.size(); i += 64) {
      r.feed(std::span<const uint8_t>(seen).subspan(i, std::min<size_t>(64, seen.size() - i)));
      while (auto q = r.next()) {
        if (arcos::parse_sip(*q, sip)) ++genuine;
        if (q->type() == arcos::kResetPacket || q->type() == arcos::kMaintenancePacket) reset = true;
      }
    }
    seen.clear();
  };
  while (at < size) {
    // Header byte: low 6 bits = chunk size, top 2 bits = time step (0, 10, 50 or 150 ms).
    const uint8_t h = data[at++];
    const size_t n = std::min<size_t>(1 + (h & 0x3F), size - at);
    const int64_t step = (h >> 6) == 0 ? 0 : (h >> 6) == 1 ? 10'000'000 : (h >> 6) == 2 ? 50'000'000 : 150'000'000;
    now += step;
    if (step > 100'000'000) count_valid();  // the driver drops a partial frame here too
    p->ingest({data + at, n}, now);
    seen.insert(seen.end(), data + at, data + at + n);
    at += n;
  }
  count_valid();
  const auto& s = p->state();
  require(s.sips - base == genuine);
  require(std::isfinite(s.odometry.x) && std::isfinite(s.odometry.y) && std::isfinite(s.odometry.theta));
  require(std::isfinite(s.v_mps) && std::isfinite(s.w_radps) && std::isfinite(s.battery_v));
  require(p->link_ok() == !reset);
  return 0;
}
