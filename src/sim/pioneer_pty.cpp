#include "mrnav/sim/pioneer_pty.hpp"

#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include "mrnav/core/error.hpp"

namespace mrnav::sim {
namespace fs = std::filesystem;

PtyLink::PtyLink(const fs::path& link) {
  master_ = ::posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (master_ < 0) throw Error(fmt::format("cannot open a pseudo-terminal: {}", std::strerror(errno)));
  char name[256] = {};
  if (::grantpt(master_) != 0 || ::unlockpt(master_) != 0 || ::ptsname_r(master_, name, sizeof name) != 0) {
    const int e = errno;
    ::close(master_);
    throw Error(fmt::format("cannot set up the pseudo-terminal: {}", std::strerror(e)));
  }
  slave_path_ = name;
  slave_ = ::open(name, O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  termios t{};
  if (slave_ < 0 || ::tcgetattr(slave_, &t) != 0) {
    const int e = errno;
    if (slave_ >= 0) ::close(slave_);
    ::close(master_);
    throw Error(fmt::format("{}: cannot open the pty slave: {}", slave_path_, std::strerror(e)));
  }
  // Raw 8N1 at 9600 like the robot's port, so nothing (echo, CR/LF mapping) touches the bytes before a
  // client sets its own mode.
  ::cfmakeraw(&t);
  ::cfsetspeed(&t, B9600);
  t.c_cflag |= CLOCAL | CREAD;
  ::tcsetattr(slave_, TCSANOW, &t);

  if (!link.empty()) {
    std::error_code ec;
    const auto st = fs::symlink_status(link, ec);
    if (fs::exists(st) || fs::is_symlink(st)) {
      if (!fs::is_symlink(st)) {
        ::close(slave_);
        ::close(master_);
        throw InputError(fmt::format("--link {}: exists and is not a symlink; not replacing it", link.string()));
      }
      fs::remove(link, ec);
    }
    fs::create_symlink(slave_path_, link, ec);
    if (ec) {
      ::close(slave_);
      ::close(master_);
      throw Error(fmt::format("--link {}: cannot create the symlink: {}", link.string(), ec.message()));
    }
    link_ = link;
  }
}

PtyLink::~PtyLink() {
  if (!link_.empty()) {
    std::error_code ec;
    if (fs::read_symlink(link_, ec) == fs::path(slave_path_)) fs::remove(link_, ec);
  }
  if (slave_ >= 0) ::close(slave_);
  if (master_ >= 0) ::close(master_);
}

size_t PtyLink::read_some(std::vector<uint8_t>& into) {
  size_t total = 0;
  uint8_t buf[4096];
  for (;;) {
    const ssize_t n = ::read(master_, buf, sizeof buf);
    if (n > 0) {
      into.insert(into.end(), buf, buf + n);
      total += size_t(n);
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    break;  // EAGAIN: nothing more now
  }
  return total;
}

bool PtyLink::wait_readable(int timeout_ms) const {
  pollfd p{master_, POLLIN, 0};
  for (;;) {
    const int r = ::poll(&p, 1, timeout_ms);
    if (r < 0 && errno == EINTR) continue;
    return r > 0 && (p.revents & POLLIN);
  }
}

size_t PtyLink::write(std::span<const uint8_t> bytes) {
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(master_, bytes.data() + done, bytes.size() - done);
    if (n > 0) {
      done += size_t(n);
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    break;  // EAGAIN: the slave's input queue is full
  }
  return done;
}

PioneerPty::PioneerPty(const Scenario& scenario, const fs::path& link) : server_(scenario), pty_(link) {
  in_.reserve(4096);
  out_.reserve(4096);
}

PioneerPty::~PioneerPty() { stop(); }

size_t PioneerPty::pump() {
  std::lock_guard lock(mutex_);
  in_.clear();
  const size_t n = pty_.read_some(in_);
  if (n) server_.receive(in_);
  return n;
}

size_t PioneerPty::receive(size_t expected_bytes, std::chrono::milliseconds wall_timeout) {
  const int64_t deadline = monotonic_ns() + std::chrono::duration_cast<std::chrono::nanoseconds>(wall_timeout).count();
  size_t got = pump();
  while (got < expected_bytes) {
    const int64_t left = deadline - monotonic_ns();
    if (left <= 0) break;
    if (pty_.wait_readable(static_cast<int>(std::max<int64_t>(1, left / 1'000'000)))) got += pump();
  }
  return got;
}

void PioneerPty::flush_locked() {
  out_.clear();
  server_.take_output(out_);
  if (out_.empty()) return;
  const size_t n = pty_.write(out_);
  bytes_not_sent_ += out_.size() - n;
}

void PioneerPty::step(int64_t now_ns) {
  std::lock_guard lock(mutex_);
  server_.step(now_ns);
  flush_locked();
}

void PioneerPty::start(const Clock& clock) {
  if (running()) throw Error("sim pioneer: already running");
  stop_ = false;
  int64_t base = 0;
  {
    std::lock_guard lock(mutex_);
    base = server_.now();
  }
  const int64_t t0 = clock.now_ns();  // here, not in the thread: time counts from this call
  thread_ = std::thread([this, &clock, base, t0] { run(clock, base, t0); });
}

void PioneerPty::stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

void PioneerPty::run(const Clock& clock, int64_t base, int64_t t0) {
  while (!stop_) {
    {
      std::lock_guard lock(mutex_);
      in_.clear();
      if (pty_.read_some(in_)) server_.receive(in_);
      server_.step(base + clock.now_ns() - t0);
      flush_locked();
    }
    // Replies go out within about a millisecond of a request; SIPs within 2 ms of their time.
    pty_.wait_readable(2);
  }
}

PioneerPty::Status PioneerPty::status() const {
  std::lock_guard lock(mutex_);
  Status s;
  s.now_ns = server_.now();
  s.open = server_.open();
  s.motors = server_.motors_enabled();
  s.halted = server_.halted();
  s.stalled = server_.drive().stalled();
  s.true_pose = server_.drive().true_pose();
  s.odometry = server_.drive().odometry();
  s.v = server_.drive().v();
  s.w = server_.drive().w();
  s.counters = server_.counters();
  s.bytes_not_sent = bytes_not_sent_;
  return s;
}

std::vector<uint8_t> PioneerPty::capture() const {
  std::lock_guard lock(mutex_);
  return server_.capture();
}

}  // namespace mrnav::sim
