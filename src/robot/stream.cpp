#include "mrnav/robot/stream.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/file.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/time.hpp"

namespace mrnav::robot {

std::string describe(const IoResult& r) {
  switch (r.status) {
    case IoStatus::Ok: return fmt::format("ok ({} bytes)", r.bytes);
    case IoStatus::Timeout: return "timeout";
    case IoStatus::Closed:
      return r.error ? fmt::format("closed by the other end ({})", std::strerror(r.error)) : "closed by the other end";
    case IoStatus::Error: return fmt::format("error ({})", std::strerror(r.error));
  }
  return "?";
}

FdHold& FdHold::operator=(FdHold&& o) noexcept {
  if (this != &o) {
    reset();
    fd_ = o.fd_;
    o.fd_ = -1;
  }
  return *this;
}

void FdHold::reset() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

bool supported_baud(int baud) {
  return baud == 9600 || baud == 19200 || baud == 38400 || baud == 57600 || baud == 115200;
}

namespace {

speed_t baud_constant(int baud) {
  switch (baud) {
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 115200: return B115200;
    default: return B0;
  }
}

// Hang-up and error conditions that mean the link is gone (as opposed to "try again").
bool is_closed_errno(int e) { return e == EIO || e == ENXIO || e == ENODEV || e == EPIPE || e == ECONNRESET || e == EBADF; }

class FdStream final : public ByteStream {
 public:
  FdStream(int fd, std::string name, bool serial, bool exclusive = false)
      : fd_(fd), name_(std::move(name)), serial_(serial), exclusive_(exclusive) {
    struct stat st {};
    socket_ = ::fstat(fd_, &st) == 0 && S_ISSOCK(st.st_mode);
  }
  ~FdStream() override {
    if (fd_ < 0) return;
    if (exclusive_) ::ioctl(fd_, TIOCNXCL);  // the flag outlives us while another holds the tty open
    ::close(fd_);
  }

  IoResult read(std::span<uint8_t> out, int timeout_ms) override {
    if (out.empty()) return {IoStatus::Ok, 0, 0};
    for (bool waited = false;;) {
      const ssize_t n = ::read(fd_, out.data(), out.size());
      if (n > 0) return {IoStatus::Ok, static_cast<size_t>(n), 0};
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK)
        return {is_closed_errno(errno) ? IoStatus::Closed : IoStatus::Error, 0, errno};
      // A socket reads 0 at end of stream; a raw tty (VMIN = VTIME = 0) reads 0 when it has nothing, and
      // also once it has been hung up, which only poll() tells apart.
      if (n == 0 && !serial_) return {IoStatus::Closed, 0, 0};
      pollfd p{fd_, POLLIN, 0};
      const int r = poll_once(p, waited ? 0 : timeout_ms);
      if (r < 0) return {IoStatus::Error, 0, errno};
      if (p.revents & (POLLHUP | POLLERR | POLLNVAL)) return {IoStatus::Closed, 0, EIO};
      if (r == 0 || waited) return {IoStatus::Timeout, 0, 0};
      waited = true;
    }
  }

  IoResult write(std::span<const uint8_t> bytes, int timeout_ms) override {
    size_t done = 0;
    const int64_t deadline = monotonic_ns() + int64_t{timeout_ms} * 1'000'000;
    while (done < bytes.size()) {
      // On a socket, a peer that went away must come back as EPIPE, not as SIGPIPE.
      const ssize_t n = socket_ ? ::send(fd_, bytes.data() + done, bytes.size() - done, MSG_NOSIGNAL)
                                : ::write(fd_, bytes.data() + done, bytes.size() - done);
      if (n > 0) {
        done += static_cast<size_t>(n);
        continue;
      }
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK)
        return {is_closed_errno(errno) ? IoStatus::Closed : IoStatus::Error, done, errno};
      const int64_t left_ms = (deadline - monotonic_ns()) / 1'000'000;
      if (left_ms <= 0) return {IoStatus::Timeout, done, 0};
      pollfd p{fd_, POLLOUT, 0};
      const int r = poll_once(p, static_cast<int>(left_ms));
      if (r < 0) return {IoStatus::Error, done, errno};
      if (r == 0) return {IoStatus::Timeout, done, 0};
      if (p.revents & (POLLERR | POLLHUP | POLLNVAL)) return {IoStatus::Closed, done, EIO};
    }
    return {IoStatus::Ok, done, 0};
  }

  bool wait_readable(int timeout_ms) override {
    pollfd p{fd_, POLLIN, 0};
    return poll_once(p, timeout_ms) > 0;
  }

  int poll_fd() const override { return fd_; }

  bool set_baud(int baud) override {
    if (!serial_) return false;
    const speed_t s = baud_constant(baud);
    if (s == B0) return false;
    termios t{};
    if (::tcgetattr(fd_, &t) != 0) return false;
    ::cfsetispeed(&t, s);
    ::cfsetospeed(&t, s);
    if (::tcsetattr(fd_, TCSANOW, &t) != 0) return false;
    baud_ = baud;
    return true;
  }

  bool is_serial() const override { return serial_; }

  void flush_input() override {
    if (serial_) {
      ::tcflush(fd_, TCIFLUSH);
      return;
    }
    uint8_t sink[256];
    while (::read(fd_, sink, sizeof sink) > 0) {
    }
  }

  const std::string& name() const override { return name_; }

 private:
  static int poll_once(pollfd& p, int timeout_ms) {
    for (;;) {
      const int r = ::poll(&p, 1, timeout_ms);
      if (r >= 0 || errno != EINTR) return r;
    }
  }

  int fd_;
  std::string name_;
  bool serial_;
  bool exclusive_ = false;
  bool socket_ = false;
  int baud_ = 0;
};

void set_nonblocking(int fd) {
  const int flags = ::fcntl(fd, F_GETFL, 0);
  ::fcntl(fd, F_SETFL, flags | O_NONBLOCK);
}

}  // namespace

std::unique_ptr<ByteStream> open_serial(const std::string& device, int baud) {
  if (!supported_baud(baud))
    throw InputError(fmt::format("{}: baud {} is not one the Pioneer speaks (9600, 19200, 38400, 57600, 115200)",
                                 device, baud));
  const int fd = ::open(device.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) throw InputError(fmt::format("{}: cannot open the serial port: {}", device, std::strerror(errno)));
  // One client per port: a second mrnavd (or anything else) interleaving commands would drive the robot
  // with both. The lock is on the device itself (flock, released when we close it, also by a crash);
  // TIOCEXCL also keeps out programs that do not lock (root excepted).
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int e = errno;
    ::close(fd);
    throw Error(fmt::format("{}: the serial port is in use by another program ({})", device,
                            e == EWOULDBLOCK ? "locked" : std::strerror(e)));
  }
  termios t{};
  if (::tcgetattr(fd, &t) != 0) {
    const int e = errno;
    ::close(fd);
    throw InputError(fmt::format("{}: not a serial port ({})", device, std::strerror(e)));
  }
  ::cfmakeraw(&t);  // 8 data bits, no parity, no echo, no line editing
  t.c_cflag &= ~static_cast<tcflag_t>(CSTOPB | CRTSCTS | PARENB);
  t.c_cflag |= CLOCAL | CREAD | CS8;
  t.c_iflag &= ~static_cast<tcflag_t>(IXON | IXOFF | IXANY);
  t.c_cc[VMIN] = 0;
  t.c_cc[VTIME] = 0;
  ::cfsetispeed(&t, baud_constant(baud));
  ::cfsetospeed(&t, baud_constant(baud));
  if (::tcsetattr(fd, TCSANOW, &t) != 0) {
    const int e = errno;
    ::close(fd);
    throw InputError(fmt::format("{}: cannot set raw 8N1 at {} baud: {}", device, baud, std::strerror(e)));
  }
  ::tcflush(fd, TCIOFLUSH);
  const bool exclusive = ::ioctl(fd, TIOCEXCL) == 0;
  return std::make_unique<FdStream>(fd, fmt::format("{} at {} baud", device, baud), true, exclusive);
}

std::unique_ptr<ByteStream> open_tcp(const std::string& host, int port, int timeout_ms) {
  if (port <= 0 || port > 65535) throw InputError(fmt::format("tcp:{}:{}: port out of range [1, 65535]", host, port));
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  const std::string port_text = std::to_string(port);
  if (const int e = ::getaddrinfo(host.c_str(), port_text.c_str(), &hints, &found); e != 0)
    throw InputError(fmt::format("tcp:{}:{}: cannot resolve the host: {}", host, port, ::gai_strerror(e)));
  std::string last_error = "no address";
  for (addrinfo* a = found; a; a = a->ai_next) {
    const int fd = ::socket(a->ai_family, a->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, a->ai_protocol);
    if (fd < 0) continue;
    int r = ::connect(fd, a->ai_addr, a->ai_addrlen);
    if (r != 0 && errno == EINPROGRESS) {
      pollfd p{fd, POLLOUT, 0};
      r = ::poll(&p, 1, timeout_ms);
      int err = 0;
      socklen_t len = sizeof err;
      if (r == 1 && ::getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len) == 0 && err == 0) r = 0;
      else {
        errno = r == 0 ? ETIMEDOUT : (err ? err : errno);
        r = -1;
      }
    }
    if (r == 0) {
      const int one = 1;
      ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
      ::freeaddrinfo(found);
      return std::make_unique<FdStream>(fd, fmt::format("tcp {}:{}", host, port), false);
    }
    last_error = std::strerror(errno);
    ::close(fd);
  }
  ::freeaddrinfo(found);
  throw Error(fmt::format("tcp:{}:{}: cannot connect: {}", host, port, last_error));
}

std::unique_ptr<ByteStream> open_stream(const std::string& spec, int baud) {
  if (spec.starts_with("tcp:")) {
    const std::string rest = spec.substr(4);
    const size_t colon = rest.rfind(':');
    if (colon == std::string::npos || colon == 0)
      throw InputError(fmt::format("'{}': expected tcp:HOST:PORT (MobileSim listens on 8101)", spec));
    int port = 0;
    try {
      size_t used = 0;
      port = std::stoi(rest.substr(colon + 1), &used);
      if (used != rest.size() - colon - 1) throw std::invalid_argument("trailing");
    } catch (const std::exception&) {
      throw InputError(fmt::format("'{}': the port after the last ':' is not a number", spec));
    }
    return open_tcp(rest.substr(0, colon), port);
  }
  return open_serial(spec, baud);
}

std::unique_ptr<ByteStream> adopt_fd(int fd, std::string name) {
  set_nonblocking(fd);
  const bool serial = ::isatty(fd) == 1;
  return std::make_unique<FdStream>(fd, std::move(name), serial);
}

StreamPair make_stream_pair() {
  int fds[2];
  if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0, fds) != 0)
    throw Error(fmt::format("socketpair: {}", std::strerror(errno)));
  return {std::make_unique<FdStream>(fds[0], "socket pair (a)", false),
          std::make_unique<FdStream>(fds[1], "socket pair (b)", false)};
}

Pty open_pty() {
  const int master = ::posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (master < 0) throw Error(fmt::format("posix_openpt: {}", std::strerror(errno)));
  if (::grantpt(master) != 0 || ::unlockpt(master) != 0) {
    const int e = errno;
    ::close(master);
    throw Error(fmt::format("grantpt/unlockpt: {}", std::strerror(e)));
  }
  char path[128];
  if (::ptsname_r(master, path, sizeof path) != 0) {
    const int e = errno;
    ::close(master);
    throw Error(fmt::format("ptsname: {}", std::strerror(e)));
  }
  const int slave = ::open(path, O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (slave < 0) {
    const int e = errno;
    ::close(master);
    throw Error(fmt::format("{}: {}", path, std::strerror(e)));
  }
  termios t{};
  ::tcgetattr(slave, &t);
  ::cfmakeraw(&t);
  ::tcsetattr(slave, TCSANOW, &t);
  Pty pty;
  pty.master = std::make_unique<FdStream>(master, fmt::format("pty master of {}", path), false);
  pty.slave_path = path;
  pty.slave_hold = FdHold(slave);
  return pty;
}

}  // namespace mrnav::robot
