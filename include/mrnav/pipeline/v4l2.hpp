#pragma once
// V4L2 capture (docs/robot-io.md section 3): raw ioctls, mmap streaming, native GREY or YUYV, monotonic
// kernel timestamps, newest-frame draining, dropped-frame detection from sequence gaps, and a reopen loop
// after the device vanishes (ENODEV: a USB camera unplugged).
//
// The kernel is reached through V4l2Device, a small interface with two implementations: KernelV4l2
// (open/ioctl/mmap/poll on /dev/videoN) and FakeV4l2 (user space: memfd buffers, synthetic frames,
// injected EAGAIN, error flags, sequence gaps, ENODEV), so V4l2Source is tested in CI without a camera.
//
// Contract: a V4l2Source and its device are used by the capture thread only. A FakeV4l2's control
// methods (push_frame, vanish, ...) may be called from another thread: they lock an internal mutex.
#include <linux/videodev2.h>
#include <sys/types.h>

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "mrnav/pipeline/source.hpp"

namespace mrnav::pipeline {

class V4l2Device {
 public:
  virtual ~V4l2Device() = default;
  // 0 on success, else -errno.
  virtual int open(const std::string& path) = 0;
  virtual void close() = 0;
  virtual int ioctl(unsigned long request, void* arg) = 0;
  // MAP_FAILED on failure.
  virtual void* mmap(size_t length, off_t offset) = 0;
  virtual void munmap(void* address, size_t length) = 0;
  // >0 a buffer is ready, 0 timeout, <0 -errno (POLLERR after unplug reads as -ENODEV).
  virtual int poll(int timeout_ms) = 0;
};

std::unique_ptr<V4l2Device> make_kernel_v4l2();

class FakeV4l2 final : public V4l2Device {
 public:
  struct Options {
    std::vector<uint32_t> formats = {V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_GREY};
    uint32_t max_width = 640, max_height = 480;
    uint32_t row_padding = 0;   // bytesperline = width * bpp + padding
    bool monotonic = true;      // timestamp flag the buffers carry
    uint32_t max_buffers = 8;
  };
  FakeV4l2() : FakeV4l2(Options{}) {}
  explicit FakeV4l2(Options options);
  ~FakeV4l2() override;

  int open(const std::string& path) override;
  void close() override;
  int ioctl(unsigned long request, void* arg) override;
  void* mmap(size_t length, off_t offset) override;
  void munmap(void* address, size_t length) override;
  int poll(int timeout_ms) override;

  // Test controls (any thread).
  // Queues a frame into the next free driver buffer: pixel (x, y) luma = (x + y + value) & 255 (chroma
  // 128); `sequence_skip` frames are lost before it; `error` sets V4L2_BUF_FLAG_ERROR.
  void push_frame(uint8_t value, int64_t t_ns, uint32_t sequence_skip = 0, bool error = false);
  void vanish();    // every later call fails with ENODEV until reappear()
  void reappear();
  void fail_next_dqbuf_eagain(int count);
  int opens() const;
  bool streaming() const;
  uint32_t width() const;
  uint32_t height() const;
  uint32_t bytesperline() const;

 private:
  int check_alive() const;
  Options options_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  bool open_ = false;
  bool gone_ = false;
  bool streaming_ = false;
  int opens_ = 0;
  int eagain_ = 0;
  uint32_t pixfmt_ = V4L2_PIX_FMT_YUYV;
  uint32_t width_ = 640, height_ = 480, bytesperline_ = 1280, sizeimage_ = 640 * 480 * 2;
  int memfd_ = -1;
  size_t buffer_bytes_ = 0;
  struct Buf {
    bool queued = false;  // owned by the "driver"
    bool done = false;    // filled, waiting for DQBUF
    uint32_t sequence = 0;
    uint32_t flags = 0;
    uint32_t bytesused = 0;
    int64_t t_ns = 0;
  };
  std::vector<Buf> bufs_;
  std::deque<uint32_t> done_order_;
  uint32_t sequence_ = 0;
};

struct V4l2Stats {
  uint64_t frames = 0;
  uint64_t dropped = 0;        // sequence gaps (kernel or driver lost them)
  uint64_t skipped = 0;        // older frames drained unprocessed to keep only the newest
  uint64_t error_buffers = 0;  // V4L2_BUF_FLAG_ERROR or short bytesused
  uint64_t reopens = 0;
};

class V4l2Source final : public FrameSource {
 public:
  // Opens and starts streaming at once (throws InputError naming the device when that fails at setup).
  V4l2Source(std::string path, SourceOptions::V4l2 options, std::unique_ptr<V4l2Device> device, const Clock& clock);
  ~V4l2Source() override;
  CaptureResult capture(Frame& frame, int timeout_ms) override;
  std::string describe() const override;
  size_t max_frame_bytes() const override { return sizeimage_; }
  const V4l2Stats& stats() const { return stats_; }
  bool is_open() const { return open_; }

 private:
  // Setup sequence; returns "" or what failed. Leaves the device closed on failure.
  std::string start();
  void stop();
  CaptureResult lost(int error, const char* doing);

  std::string path_;
  SourceOptions::V4l2 options_;
  std::unique_ptr<V4l2Device> device_;
  const Clock& clock_;
  bool open_ = false;
  uint32_t pixfmt_ = 0;
  uint32_t width_ = 0, height_ = 0, bytesperline_ = 0, sizeimage_ = 0;
  struct Mapping {
    void* address = nullptr;
    size_t length = 0;
  };
  std::vector<Mapping> maps_;
  bool have_sequence_ = false;
  uint32_t last_sequence_ = 0;
  bool warned_clock_ = false;
  int64_t next_reopen_ns_ = 0;
  V4l2Stats stats_;
};

}  // namespace mrnav::pipeline
