#include "fake_pioneer.hpp"

#include <chrono>
#include <cmath>

#include "mrnav/core/geometry.hpp"
#include "mrnav/core/time.hpp"

namespace mrnav::test {

using namespace robot::arcos;

FakePioneer::FakePioneer(std::unique_ptr<robot::ByteStream> stream, Options options)
    : stream_(std::move(stream)), options_(std::move(options)) {
  open_ = options_.still_open;
  ignore_ = options_.ignore_syncs;
  thread_ = std::thread([this] { run(); });
}

FakePioneer::FakePioneer(robot::Pty pty, Options options)
    : stream_(std::move(pty.master)), hold_(std::move(pty.slave_hold)), slave_path_(pty.slave_path),
      options_(std::move(options)) {
  open_ = options_.still_open;
  ignore_ = options_.ignore_syncs;
  thread_ = std::thread([this] { run(); });
}

FakePioneer::~FakePioneer() { close_link(); }

void FakePioneer::close_link() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  std::lock_guard lock(mutex_);
  stream_.reset();
  hold_.reset();
}

void FakePioneer::set_stall(uint8_t lo, uint8_t hi) {
  std::lock_guard lock(mutex_);
  options_.stall_lo = lo;
  options_.stall_hi = hi;
}

void FakePioneer::reset() {
  std::lock_guard lock(mutex_);
  const uint8_t body[] = {kResetPacket};
  send(Packet::from_body(body));
  open_ = false;
  expect_sync_ = 0;
  v_ = w_ = 0;
  motors_ = sonar_on_ = false;
}

void FakePioneer::send(const Packet& p) { stream_->write(p.bytes(), 100); }

void FakePioneer::send_sip(int64_t now) {
  // Integrate the wheels since the last SIP (mm, rad), then report 15-bit wrapped positions.
  const double dt = last_step_ ? ns_to_s(now - last_step_) : 0.0;
  last_step_ = now;
  th_ += deg2rad(w_) * dt;
  x_ += v_ * std::cos(th_) * dt;
  y_ += v_ * std::sin(th_) * dt;
  Sip s;
  s.moving = v_ != 0 || w_ != 0;
  s.xpos = static_cast<uint16_t>(static_cast<int64_t>(std::lround(x_)) & 0x7FFF);
  s.ypos = static_cast<uint16_t>(static_cast<int64_t>(std::lround(y_)) & 0x7FFF);
  s.thpos = static_cast<int16_t>(std::lround(std::remainder(th_, 2 * M_PI) / (2 * M_PI / 4096)));
  const double half = deg2rad(w_) / 0.0056;  // (R - L) / 2 * DiffConv = w
  s.left_vel = static_cast<int16_t>(std::lround(v_ - half));
  s.right_vel = static_cast<int16_t>(std::lround(v_ + half));
  s.battery = options_.battery;
  s.stall_bumpers_lo = options_.stall_lo;
  s.stall_bumpers_hi = options_.stall_hi;
  s.flags = motors_ ? 1 : 0;
  if (sonar_on_ && options_.sonars)
    for (uint8_t i = 0; i < 16; ++i) s.sonars.push_back({i, 5000});
  send(build_sip(s));
  ++sips_;
  last_sip_ = now;
}

void FakePioneer::handle(const Packet& p, int64_t now) {
  auto c = parse_command(p);
  if (!c) {
    parse_errors_.push_back(c.error().what);
    return;
  }
  received_.push_back({now, *c});
  const uint8_t n = c->number;
  if (!open_) {
    if (n == 1 && expect_sync_ == 3) {  // OPEN after a completed sync starts the servers
      open_ = true;
      ++opens_;
      last_step_ = now;
      return;
    }
    if (n > 2) return;  // the wait state ignores everything but sync packets
    if (ignore_ > 0) {
      --ignore_;
      return;
    }
    if (n == 0) expect_sync_ = 0;
    if (n != expect_sync_) {
      expect_sync_ = 0;  // out of order: start again at SYNC0
      return;
    }
    if (n < 2) send(command(n));
    else send(build_sync2({options_.name, "Pioneer", options_.subclass}));
    expect_sync_ = n + 1;
    return;
  }
  switch (n) {
    case 2:  // CLOSE
      open_ = false;
      sonar_on_ = false;
      expect_sync_ = 0;
      v_ = w_ = 0;
      ++closes_;
      return;
    case 4: motors_ = c->value != 0; return;
    case 28: sonar_on_ = c->value != 0; return;
    case 11: v_ = c->value; return;
    case 21: w_ = c->value; return;
    case 29: v_ = w_ = 0; return;
    case 32: {
      int l = 0, r = 0;
      unpack_vel2(c->value, l, r);
      v_ = 10.0 * (l + r);                        // 20 mm/s units, averaged
      w_ = rad2deg((r - l) * 20.0 / 2 * 0.0056);  // (R - L)/2 * DiffConv
      return;
    }
    default: return;
  }
}

void FakePioneer::run() {
  uint8_t buf[512];
  while (!stop_) {
    const bool readable = stream_->wait_readable(5);
    const int64_t now = monotonic_ns();
    bool peer_gone = false;
    {
      std::lock_guard lock(mutex_);
      if (readable) {
        const auto r = stream_->read(buf, 0);
        if (r.ok()) {
          raw_.insert(raw_.end(), buf, buf + r.bytes);
          reader_.feed(std::span<const uint8_t>(buf, r.bytes));
          while (auto p = reader_.next()) handle(*p, now);
        } else if (r.status != robot::IoStatus::Timeout) {
          peer_gone = true;  // the client closed its end; keep serving, a new client may connect
        }
      }
      if (open_ && now - last_sip_ >= options_.sip_period_ns) send_sip(now);
    }
    if (peer_gone) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

std::vector<FakePioneer::Received> FakePioneer::received() const {
  std::lock_guard lock(mutex_);
  return received_;
}
std::vector<uint8_t> FakePioneer::raw() const {
  std::lock_guard lock(mutex_);
  return raw_;
}
bool FakePioneer::open() const {
  std::lock_guard lock(mutex_);
  return open_;
}
int FakePioneer::opens() const {
  std::lock_guard lock(mutex_);
  return opens_;
}
int FakePioneer::closes() const {
  std::lock_guard lock(mutex_);
  return closes_;
}
int FakePioneer::sips_sent() const {
  std::lock_guard lock(mutex_);
  return sips_;
}
double FakePioneer::v_mm_s() const {
  std::lock_guard lock(mutex_);
  return v_;
}
double FakePioneer::w_deg_s() const {
  std::lock_guard lock(mutex_);
  return w_;
}
PacketReader::Counters FakePioneer::counters() const {
  std::lock_guard lock(mutex_);
  return reader_.counters();
}
std::vector<std::string> FakePioneer::parse_errors() const {
  std::lock_guard lock(mutex_);
  return parse_errors_;
}

std::optional<int64_t> FakePioneer::first(uint8_t number, std::optional<int> value, int64_t after_ns) const {
  std::lock_guard lock(mutex_);
  for (const auto& r : received_)
    if (r.t_ns >= after_ns && r.cmd.number == number && (!value || r.cmd.value == *value)) return r.t_ns;
  return std::nullopt;
}

}  // namespace mrnav::test
