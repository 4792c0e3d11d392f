#pragma once
// Byte streams to a robot: a serial tty (termios raw 8N1 at a chosen baud), a pseudo-terminal (tests and
// the simulated Pioneer; a pty slave is a tty, so the same code opens it), TCP (MobileSim/AMRISim on port
// 8101), or one end of an in-process socket pair (tests). See docs/robot-io.md sections 1.4, 2.
//
// Contract: a ByteStream is used by one thread at a time (the motor thread owns the serial port alone).
// Every call returns within its timeout: reads and writes go through poll() on a non-blocking descriptor.
// Nothing throws after opening; failures come back as IoResult values that say what happened.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>

namespace mrnav::robot {

enum class IoStatus {
  Ok,       // `bytes` were transferred (reads: at least 1)
  Timeout,  // nothing arrived / could be written within the timeout
  Closed,   // the other end hung up (pty master closed, TCP peer closed, USB adapter unplugged)
  Error,    // any other failure; `error` holds errno
};

struct IoResult {
  IoStatus status = IoStatus::Ok;
  size_t bytes = 0;
  int error = 0;  // errno for Closed/Error
  bool ok() const { return status == IoStatus::Ok; }
};

// "closed (EIO)", "timeout", ...
std::string describe(const IoResult& r);

class ByteStream {
 public:
  virtual ~ByteStream() = default;
  // Reads what is available, waiting up to timeout_ms (0: do not wait) for the first byte.
  virtual IoResult read(std::span<uint8_t> out, int timeout_ms) = 0;
  // Writes all of `bytes` unless the timeout (total) passes or the link fails; `bytes` in the result
  // says how much went out.
  virtual IoResult write(std::span<const uint8_t> bytes, int timeout_ms) = 0;
  // Waits until input is readable (or hung up) for up to timeout_ms. True when read() would not wait.
  virtual bool wait_readable(int timeout_ms) = 0;
  // Descriptor to poll() together with others (the motor thread also waits on its command waker).
  virtual int poll_fd() const = 0;
  // Changes the line speed; false where that has no meaning (TCP, socket pairs).
  virtual bool set_baud(int baud) = 0;
  virtual bool is_serial() const = 0;
  // Discards unread input (termios flush on a tty; a drain read elsewhere).
  virtual void flush_input() = 0;
  // "/dev/ttyS0 at 9600 baud", "tcp 127.0.0.1:8101", ...
  virtual const std::string& name() const = 0;
};

// Bauds the Pioneer speaks (HOSTBAUD table): 9600 19200 38400 57600 115200.
bool supported_baud(int baud);

// Opens a tty or pty slave as a raw 8N1 serial line without flow control (CLOCAL|CREAD, VMIN=VTIME=0),
// flushed, and exclusive: locked (flock) and TIOCEXCL while open. Throws InputError naming the device when
// it cannot be opened or is not a tty, Error when another program holds it.
std::unique_ptr<ByteStream> open_serial(const std::string& device, int baud);
// Connects to host:port with a timeout. Throws InputError on a bad address, Error when it cannot connect.
std::unique_ptr<ByteStream> open_tcp(const std::string& host, int port, int timeout_ms = 2000);
// "tcp:HOST:PORT" opens TCP; anything else is a serial device path.
std::unique_ptr<ByteStream> open_stream(const std::string& spec, int baud);
// An already-open descriptor (socket pair end, pty master); the stream owns it and closes it.
std::unique_ptr<ByteStream> adopt_fd(int fd, std::string name);

// A connected pair of in-process streams (AF_UNIX socket pair), for tests and in-process robots.
struct StreamPair {
  std::unique_ptr<ByteStream> a;
  std::unique_ptr<ByteStream> b;
};
StreamPair make_stream_pair();

// A pseudo-terminal: the master end as a stream and the slave's path (open it with open_serial). The
// slave is set raw at once and held open by `slave_hold` until reset, so that the master neither echoes
// nor reads EIO before a client opens the slave. Closing the master hangs up the client.
class FdHold {
 public:
  explicit FdHold(int fd = -1) : fd_(fd) {}
  FdHold(FdHold&& o) noexcept : fd_(o.fd_) { o.fd_ = -1; }
  FdHold& operator=(FdHold&& o) noexcept;
  FdHold(const FdHold&) = delete;
  FdHold& operator=(const FdHold&) = delete;
  ~FdHold() { reset(); }
  void reset();
  int get() const { return fd_; }

 private:
  int fd_;
};

struct Pty {
  std::unique_ptr<ByteStream> master;
  std::string slave_path;
  FdHold slave_hold;
};
Pty open_pty();

}  // namespace mrnav::robot
