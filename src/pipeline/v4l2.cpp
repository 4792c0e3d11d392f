#include "mrnav/pipeline/v4l2.hpp"

#include <fcntl.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <thread>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include "mrnav/core/error.hpp"

namespace mrnav::pipeline {

namespace {

constexpr int64_t kMs = 1'000'000;

std::string fourcc(uint32_t f) {
  std::string s(4, ' ');
  for (int i = 0; i < 4; ++i) s[size_t(i)] = static_cast<char>((f >> (8 * i)) & 0xFF);
  return s;
}

uint32_t bytes_per_pixel(uint32_t pixfmt) { return pixfmt == V4L2_PIX_FMT_GREY ? 1 : 2; }

bool device_gone(int error) { return error == ENODEV || error == EIO || error == ENXIO || error == EBADF; }

class KernelV4l2 final : public V4l2Device {
 public:
  ~KernelV4l2() override { close(); }
  int open(const std::string& path) override {
    fd_ = ::open(path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
    return fd_ < 0 ? -errno : 0;
  }
  void close() override {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  int ioctl(unsigned long request, void* arg) override {
    int r;
    do {
      r = ::ioctl(fd_, request, arg);
    } while (r < 0 && errno == EINTR);
    return r < 0 ? -errno : 0;
  }
  void* mmap(size_t length, off_t offset) override {
    return ::mmap(nullptr, length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, offset);
  }
  void munmap(void* address, size_t length) override { ::munmap(address, length); }
  int poll(int timeout_ms) override {
    pollfd p{fd_, POLLIN, 0};
    const int r = ::poll(&p, 1, timeout_ms);
    if (r < 0) return errno == EINTR ? 0 : -errno;
    if (r > 0 && (p.revents & (POLLERR | POLLHUP | POLLNVAL)) && !(p.revents & POLLIN)) return -ENODEV;
    return r;
  }

 private:
  int fd_ = -1;
};

// A copy of a field taken under the fake's lock (the test reads it while the capture thread writes).
template <class T>
T locked(std::mutex& mutex, const T& field) {
  std::lock_guard lock(mutex);
  return field;
}

}  // namespace

std::unique_ptr<V4l2Device> make_kernel_v4l2() { return std::make_unique<KernelV4l2>(); }

// ---------------------------------------------------------------------------------------------------
// FakeV4l2


FakeV4l2::FakeV4l2(Options options) : options_(std::move(options)) {}

FakeV4l2::~FakeV4l2() { close(); }

int FakeV4l2::check_alive() const { return gone_ ? -ENODEV : (open_ ? 0 : -EBADF); }

int FakeV4l2::open(const std::string&) {
  std::lock_guard lock(mutex_);
  if (gone_) return -ENODEV;
  open_ = true;
  ++opens_;
  return 0;
}

void FakeV4l2::close() {
  std::lock_guard lock(mutex_);
  if (memfd_ >= 0) ::close(memfd_);
  memfd_ = -1;
  bufs_.clear();
  done_order_.clear();
  streaming_ = false;
  open_ = false;
}

int FakeV4l2::ioctl(unsigned long request, void* arg) {
  std::lock_guard lock(mutex_);
  if (const int e = check_alive()) return e;
  switch (request) {
    case VIDIOC_QUERYCAP: {
      auto* c = static_cast<v4l2_capability*>(arg);
      *c = {};
      std::snprintf(reinterpret_cast<char*>(c->driver), sizeof c->driver, "mrnav-fake");
      std::snprintf(reinterpret_cast<char*>(c->card), sizeof c->card, "mrnav fake camera");
      c->device_caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
      c->capabilities = c->device_caps | V4L2_CAP_DEVICE_CAPS;
      return 0;
    }
    case VIDIOC_ENUM_FMT: {
      auto* f = static_cast<v4l2_fmtdesc*>(arg);
      if (f->index >= options_.formats.size()) return -EINVAL;
      f->pixelformat = options_.formats[f->index];
      return 0;
    }
    case VIDIOC_S_FMT:
    case VIDIOC_G_FMT: {
      auto* f = static_cast<v4l2_format*>(arg);
      if (f->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return -EINVAL;
      if (request == VIDIOC_S_FMT) {
        if (streaming_ || !bufs_.empty()) return -EBUSY;
        const auto& fm = options_.formats;
        pixfmt_ = std::find(fm.begin(), fm.end(), f->fmt.pix.pixelformat) != fm.end() ? f->fmt.pix.pixelformat : fm[0];
        width_ = std::clamp<uint32_t>(f->fmt.pix.width, 2, options_.max_width) & ~1u;
        height_ = std::clamp<uint32_t>(f->fmt.pix.height, 1, options_.max_height);
        bytesperline_ = width_ * bytes_per_pixel(pixfmt_) + options_.row_padding;
        sizeimage_ = bytesperline_ * height_;
      }
      f->fmt.pix.pixelformat = pixfmt_;
      f->fmt.pix.width = width_;
      f->fmt.pix.height = height_;
      f->fmt.pix.bytesperline = bytesperline_;
      f->fmt.pix.sizeimage = sizeimage_;
      f->fmt.pix.field = V4L2_FIELD_NONE;
      return 0;
    }
    case VIDIOC_S_PARM: return 0;
    case VIDIOC_REQBUFS: {
      auto* r = static_cast<v4l2_requestbuffers*>(arg);
      if (r->memory != V4L2_MEMORY_MMAP) return -EINVAL;
      if (streaming_) return -EBUSY;
      if (memfd_ >= 0) ::close(memfd_);
      memfd_ = -1;
      bufs_.clear();
      done_order_.clear();
      if (r->count == 0) return 0;
      r->count = std::min(r->count, options_.max_buffers);
      const size_t page = static_cast<size_t>(::sysconf(_SC_PAGESIZE));
      buffer_bytes_ = (sizeimage_ + page - 1) / page * page;
      memfd_ = ::memfd_create("mrnav-fake-v4l2", MFD_CLOEXEC);
      if (memfd_ < 0 || ::ftruncate(memfd_, off_t(buffer_bytes_ * r->count)) != 0) return -ENOMEM;
      bufs_.assign(r->count, Buf{});
      return 0;
    }
    case VIDIOC_QUERYBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (b->index >= bufs_.size()) return -EINVAL;
      b->length = sizeimage_;
      b->m.offset = static_cast<uint32_t>(b->index * buffer_bytes_);
      return 0;
    }
    case VIDIOC_QBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (b->index >= bufs_.size() || bufs_[b->index].queued) return -EINVAL;
      bufs_[b->index] = Buf{};
      bufs_[b->index].queued = true;
      return 0;
    }
    case VIDIOC_DQBUF: {
      if (!streaming_) return -EINVAL;
      if (eagain_ > 0) {
        --eagain_;
        return -EAGAIN;
      }
      if (done_order_.empty()) return -EAGAIN;
      const uint32_t i = done_order_.front();
      done_order_.pop_front();
      Buf& s = bufs_[i];
      auto* b = static_cast<v4l2_buffer*>(arg);
      b->index = i;
      b->sequence = s.sequence;
      b->flags = s.flags;
      b->bytesused = s.bytesused;
      b->field = V4L2_FIELD_NONE;
      b->timestamp.tv_sec = static_cast<time_t>(s.t_ns / 1'000'000'000);
      b->timestamp.tv_usec = static_cast<suseconds_t>((s.t_ns % 1'000'000'000) / 1000);
      s.queued = false;
      s.done = false;
      return 0;
    }
    case VIDIOC_STREAMON: streaming_ = true; return 0;
    case VIDIOC_STREAMOFF:
      streaming_ = false;
      done_order_.clear();
      for (auto& b : bufs_) b = Buf{};
      return 0;
    default: return -ENOTTY;
  }
}

void* FakeV4l2::mmap(size_t length, off_t offset) {
  std::lock_guard lock(mutex_);
  if (check_alive() != 0 || memfd_ < 0) return MAP_FAILED;
  return ::mmap(nullptr, length, PROT_READ | PROT_WRITE, MAP_SHARED, memfd_, offset);
}

void FakeV4l2::munmap(void* address, size_t length) { ::munmap(address, length); }

int FakeV4l2::poll(int timeout_ms) {
  std::unique_lock lock(mutex_);
  if (const int e = check_alive()) return e;
  auto ready = [&] { return gone_ || !done_order_.empty(); };
  if (!ready()) cv_.wait_for(lock, std::chrono::milliseconds(std::max(0, timeout_ms)), ready);
  if (gone_) return -ENODEV;
  return done_order_.empty() ? 0 : 1;
}

void FakeV4l2::push_frame(uint8_t value, int64_t t_ns, uint32_t sequence_skip, bool error) {
  std::lock_guard lock(mutex_);
  if (!open_ || gone_ || !streaming_) return;
  sequence_ += sequence_skip;
  auto it = std::find_if(bufs_.begin(), bufs_.end(), [](const Buf& b) { return b.queued && !b.done; });
  if (it == bufs_.end()) {
    ++sequence_;  // no buffer queued: the driver loses this frame, as a real one does
    return;
  }
  const size_t i = static_cast<size_t>(it - bufs_.begin());
  void* map = ::mmap(nullptr, sizeimage_, PROT_READ | PROT_WRITE, MAP_SHARED, memfd_, off_t(i * buffer_bytes_));
  if (map == MAP_FAILED) return;
  auto* px = static_cast<uint8_t*>(map);
  const uint32_t bpp = bytes_per_pixel(pixfmt_);
  for (uint32_t y = 0; y < height_; ++y) {
    uint8_t* row = px + size_t(y) * bytesperline_;
    for (uint32_t x = 0; x < width_; ++x) {
      const uint8_t luma = static_cast<uint8_t>((x + y + value) & 0xFF);
      if (bpp == 1) {
        row[x] = luma;
      } else {
        row[2 * x] = luma;
        row[2 * x + 1] = 128;
      }
    }
    std::memset(row + width_ * bpp, 0xEE, bytesperline_ - width_ * bpp);
  }
  ::munmap(map, sizeimage_);
  it->done = true;
  it->sequence = sequence_++;
  it->flags = (options_.monotonic ? V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC : V4L2_BUF_FLAG_TIMESTAMP_UNKNOWN) |
              (error ? V4L2_BUF_FLAG_ERROR : 0u);
  it->bytesused = sizeimage_;
  it->t_ns = t_ns;
  done_order_.push_back(static_cast<uint32_t>(i));
  cv_.notify_all();
}

void FakeV4l2::vanish() {
  std::lock_guard lock(mutex_);
  gone_ = true;
  cv_.notify_all();
}

void FakeV4l2::reappear() {
  std::lock_guard lock(mutex_);
  gone_ = false;
}

void FakeV4l2::fail_next_dqbuf_eagain(int count) {
  std::lock_guard lock(mutex_);
  eagain_ = count;
}

int FakeV4l2::opens() const { return locked(mutex_, opens_); }
bool FakeV4l2::streaming() const { return locked(mutex_, streaming_); }
uint32_t FakeV4l2::width() const { return locked(mutex_, width_); }
uint32_t FakeV4l2::height() const { return locked(mutex_, height_); }
uint32_t FakeV4l2::bytesperline() const { return locked(mutex_, bytesperline_); }

// ---------------------------------------------------------------------------------------------------
// V4l2Source

V4l2Source::V4l2Source(std::string path, SourceOptions::V4l2 options, std::unique_ptr<V4l2Device> device,
                       const Clock& clock)
    : path_(std::move(path)), options_(std::move(options)), device_(std::move(device)), clock_(clock) {
  if (const std::string why = start(); !why.empty()) throw InputError(fmt::format("v4l2:{}: {}", path_, why));
}

V4l2Source::~V4l2Source() { stop(); }

std::string V4l2Source::start() {
  if (const int e = device_->open(path_); e < 0) return fmt::format("cannot open: {}", std::strerror(-e));
  auto fail = [&](std::string why) {
    stop();
    return why;
  };
  v4l2_capability cap{};
  if (const int e = device_->ioctl(VIDIOC_QUERYCAP, &cap); e < 0)
    return fail(fmt::format("not a V4L2 device (VIDIOC_QUERYCAP: {})", std::strerror(-e)));
  const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
  if (!(caps & V4L2_CAP_VIDEO_CAPTURE) || !(caps & V4L2_CAP_STREAMING))
    return fail("the device cannot stream video capture (needs VIDEO_CAPTURE and STREAMING)");

  std::vector<uint32_t> formats;
  for (uint32_t i = 0; i < 64; ++i) {
    v4l2_fmtdesc d{};
    d.index = i;
    d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (device_->ioctl(VIDIOC_ENUM_FMT, &d) < 0) break;
    formats.push_back(d.pixelformat);
  }
  const uint32_t wanted = options_.format == "grey" ? V4L2_PIX_FMT_GREY : V4L2_PIX_FMT_YUYV;
  const uint32_t other = wanted == V4L2_PIX_FMT_GREY ? V4L2_PIX_FMT_YUYV : V4L2_PIX_FMT_GREY;
  auto has = [&](uint32_t f) { return std::find(formats.begin(), formats.end(), f) != formats.end(); };
  const uint32_t use = has(wanted) ? wanted : (has(other) ? other : 0);
  if (use == 0) {
    std::string list;
    for (uint32_t f : formats) list += (list.empty() ? "" : ", ") + fourcc(f);
    return fail(fmt::format("offers neither YUYV nor GREY (formats: {}); use a camera with a raw format",
                            list.empty() ? "none" : list));
  }

  v4l2_format fmt{};
  fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  fmt.fmt.pix.width = static_cast<uint32_t>(options_.width);
  fmt.fmt.pix.height = static_cast<uint32_t>(options_.height);
  fmt.fmt.pix.pixelformat = use;
  fmt.fmt.pix.field = V4L2_FIELD_NONE;
  if (const int e = device_->ioctl(VIDIOC_S_FMT, &fmt); e < 0)
    return fail(fmt::format("VIDIOC_S_FMT {}x{} {}: {}", options_.width, options_.height, fourcc(use), std::strerror(-e)));
  // The driver may adjust any of these: read them back.
  pixfmt_ = fmt.fmt.pix.pixelformat;
  if (pixfmt_ != V4L2_PIX_FMT_GREY && pixfmt_ != V4L2_PIX_FMT_YUYV)
    return fail(fmt::format("the driver switched the format to {}", fourcc(pixfmt_)));
  width_ = fmt.fmt.pix.width;
  height_ = fmt.fmt.pix.height;
  if (width_ > uint32_t(kMaxSourceSide) || height_ > uint32_t(kMaxSourceSide) || width_ == 0 || height_ == 0)
    return fail(fmt::format("the driver set the size to {}", frame_size_problem(int(std::min<uint32_t>(width_, 1u << 30)),
                                                                                int(std::min<uint32_t>(height_, 1u << 30)))));
  bytesperline_ = std::max(fmt.fmt.pix.bytesperline, width_ * bytes_per_pixel(pixfmt_));
  sizeimage_ = std::max(fmt.fmt.pix.sizeimage, bytesperline_ * height_);

  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  parm.parm.capture.timeperframe = {1000, static_cast<uint32_t>(std::lround(options_.fps * 1000))};
  if (const int e = device_->ioctl(VIDIOC_S_PARM, &parm); e < 0)
    spdlog::debug("v4l2:{}: frame rate not settable ({})", path_, std::strerror(-e));

  v4l2_requestbuffers req{};
  req.count = static_cast<uint32_t>(options_.buffers);
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  if (const int e = device_->ioctl(VIDIOC_REQBUFS, &req); e < 0)
    return fail(fmt::format("VIDIOC_REQBUFS: {}", std::strerror(-e)));
  if (req.count < 2) return fail(fmt::format("the driver granted {} buffers, need at least 2", req.count));
  for (uint32_t i = 0; i < req.count; ++i) {
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    b.index = i;
    if (const int e = device_->ioctl(VIDIOC_QUERYBUF, &b); e < 0)
      return fail(fmt::format("VIDIOC_QUERYBUF {}: {}", i, std::strerror(-e)));
    void* a = device_->mmap(b.length, static_cast<off_t>(b.m.offset));
    if (a == MAP_FAILED) return fail(fmt::format("mmap of buffer {}: {}", i, std::strerror(errno)));
    maps_.push_back({a, b.length});
  }
  for (uint32_t i = 0; i < req.count; ++i) {
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    b.index = i;
    if (const int e = device_->ioctl(VIDIOC_QBUF, &b); e < 0) return fail(fmt::format("VIDIOC_QBUF: {}", std::strerror(-e)));
  }
  v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (const int e = device_->ioctl(VIDIOC_STREAMON, &type); e < 0)
    return fail(fmt::format("VIDIOC_STREAMON: {}", std::strerror(-e)));
  open_ = true;
  have_sequence_ = false;
  return "";
}

void V4l2Source::stop() {
  if (open_) {
    v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    device_->ioctl(VIDIOC_STREAMOFF, &type);
  }
  for (const auto& m : maps_) device_->munmap(m.address, m.length);
  maps_.clear();
  v4l2_requestbuffers req{};
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  device_->ioctl(VIDIOC_REQBUFS, &req);
  device_->close();
  open_ = false;
}

CaptureResult V4l2Source::lost(int error, const char* doing) {
  stop();
  next_reopen_ns_ = clock_.now_ns() + int64_t{options_.reopen_ms} * kMs;
  return {CaptureStatus::NoDevice, fmt::format("camera {} vanished ({} while {}); reopening every {} ms", path_,
                                               std::strerror(error), doing, options_.reopen_ms)};
}

CaptureResult V4l2Source::capture(Frame& frame, int timeout_ms) {
  if (!open_) {
    const int64_t now = clock_.now_ns();
    if (now < next_reopen_ns_) {
      const int64_t wait_ms = std::min<int64_t>(timeout_ms, (next_reopen_ns_ - now) / kMs + 1);
      std::this_thread::sleep_for(std::chrono::milliseconds(wait_ms));
      return {CaptureStatus::NoDevice, fmt::format("camera {} is gone; reopening every {} ms", path_, options_.reopen_ms)};
    }
    if (const std::string why = start(); !why.empty()) {
      next_reopen_ns_ = now + int64_t{options_.reopen_ms} * kMs;
      return {CaptureStatus::NoDevice, fmt::format("camera {}: {}; retrying every {} ms", path_, why, options_.reopen_ms)};
    }
    ++stats_.reopens;
    spdlog::info("camera {} reopened: {}x{} {}", path_, width_, height_, fourcc(pixfmt_));
  }

  const int ready = device_->poll(timeout_ms);
  if (ready == 0) return {CaptureStatus::Timeout, {}};
  if (ready < 0) {
    if (device_gone(-ready)) return lost(-ready, "waiting for a frame");
    return {CaptureStatus::Error, fmt::format("camera {}: poll: {}", path_, std::strerror(-ready))};
  }

  // Drain to the newest frame, re-queueing older ones at once.
  bool have = false;
  v4l2_buffer newest{};
  uint32_t gap = 0;
  for (;;) {
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    const int e = device_->ioctl(VIDIOC_DQBUF, &b);
    if (e == -EAGAIN) break;
    if (e < 0) {
      if (device_gone(-e)) return lost(-e, "dequeuing");
      return {CaptureStatus::Error, fmt::format("camera {}: VIDIOC_DQBUF: {}", path_, std::strerror(-e))};
    }
    if (have_sequence_ && b.sequence > last_sequence_ + 1) gap += b.sequence - last_sequence_ - 1;
    have_sequence_ = true;
    last_sequence_ = b.sequence;
    if (have) {
      ++stats_.skipped;
      device_->ioctl(VIDIOC_QBUF, &newest);
    }
    newest = b;
    have = true;
  }
  if (!have) return {CaptureStatus::Timeout, {}};
  stats_.dropped += gap;

  auto requeue = [&] {
    if (const int e = device_->ioctl(VIDIOC_QBUF, &newest); e < 0 && device_gone(-e)) return false;
    return true;
  };
  if ((newest.flags & V4L2_BUF_FLAG_ERROR) || newest.bytesused < bytesperline_ * height_ || newest.index >= maps_.size()) {
    ++stats_.error_buffers;
    const bool alive = requeue();
    if (!alive) return lost(ENODEV, "re-queueing");
    return {CaptureStatus::Error, fmt::format("camera {}: corrupt frame (sequence {}, {} of {} bytes{})", path_,
                                              newest.sequence, newest.bytesused, bytesperline_ * height_,
                                              (newest.flags & V4L2_BUF_FLAG_ERROR) ? ", error flag" : "")};
  }

  int64_t t_ns;
  if ((newest.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC) {
    t_ns = int64_t{newest.timestamp.tv_sec} * 1'000'000'000 + int64_t{newest.timestamp.tv_usec} * 1000;
  } else {
    if (!warned_clock_) spdlog::warn("camera {}: buffers are not stamped with CLOCK_MONOTONIC; stamping on arrival", path_);
    warned_clock_ = true;
    t_ns = clock_.now_ns();
  }
  frame.shape(static_cast<int>(width_), static_cast<int>(height_),
              pixfmt_ == V4L2_PIX_FMT_GREY ? vision::PixelFormat::Grey : vision::PixelFormat::Yuyv,
              static_cast<int>(bytesperline_));
  std::memcpy(frame.pixels.data(), maps_[newest.index].address, frame.bytes());
  frame.stamp.t_ns = t_ns;
  frame.dropped_before = gap;
  frame.depth_m = ImageF();
  ++stats_.frames;
  if (!requeue()) return lost(ENODEV, "re-queueing");
  return {CaptureStatus::Frame, {}};
}

std::string V4l2Source::describe() const {
  return fmt::format("v4l2 {} {}x{} {} (bytesperline {}, {} buffers)", path_, width_, height_, fourcc(pixfmt_),
                     bytesperline_, maps_.size());
}

}  // namespace mrnav::pipeline
