#pragma once
// Frame sources: where the daemon's images (and metric depth) come from.
//   v4l2:/dev/videoN  a V4L2 camera, mmap streaming, GREY or YUYV (v4l2.hpp)
//   kinect:N          a Kinect v1 through libfreenect: 11-bit depth -> metres, RGB video -> grey (kinect.hpp)
//   dir:PATH          a directory of images of any size, in name order, looped, paced at a frame rate
//   sim:SCENARIO      the simulator's rendered camera (registered by the simulator; see register_source)
//
// Contract: a FrameSource is opened at setup (may throw InputError/Error with a clear message) and then
// used by one thread, the capture thread, which calls capture() in a loop. capture() never throws and
// returns within its timeout (plus the time of one frame's copy). It writes into a Frame from the
// daemon's preallocated pool; a Frame's pixel storage grows only when a larger image arrives.
#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "mrnav/core/image.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/vision/ref.hpp"

namespace mrnav::pipeline {

// Identity of one captured frame, carried by everything derived from it (latency end to end).
struct FrameStamp {
  uint64_t id = 0;   // capture order, from 1
  int64_t t_ns = 0;  // capture time, CLOCK_MONOTONIC (or the simulation's clock)
};

struct Frame {
  FrameStamp stamp;
  int width = 0;
  int height = 0;
  vision::PixelFormat format = vision::PixelFormat::Grey;
  int row_bytes = 0;              // bytes per row including padding (V4L2 bytesperline)
  std::vector<uint8_t> pixels;    // height * row_bytes bytes are valid
  ImageF depth_m;                 // metric depth (metres, NaN = no data) when the source has it, else empty
  int64_t depth_t_ns = 0;         // when that depth was captured
  uint32_t dropped_before = 0;    // frames the source lost just before this one (sequence gaps)

  size_t bytes() const { return static_cast<size_t>(row_bytes) * static_cast<size_t>(height); }
  // Sizes the pixel storage (growing only) and sets the geometry.
  void shape(int w, int h, vision::PixelFormat f, int row);
};

enum class CaptureStatus {
  Frame,     // `frame` holds a new frame
  Timeout,   // nothing within the timeout (normal; the caller loops)
  NoDevice,  // the device is gone; the source keeps trying to reopen it (message says so once)
  Error,     // a bad frame or file; skipped, the next call goes on
  End,       // a finite source ran out (dir source with loop = false, a replay that ended)
};

struct CaptureResult {
  CaptureStatus status = CaptureStatus::Timeout;
  std::string message;  // for NoDevice / Error / End: what and where
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  virtual CaptureResult capture(Frame& frame, int timeout_ms) = 0;
  // "dir /data/run1 (412 images, 10 fps, looped)", "v4l2 /dev/video0 640x480 YUYV 30 fps", ...
  virtual std::string describe() const = 0;
  // Upper bound of frame bytes, to size the pool at setup (0 when unknown: frames grow on first use).
  virtual size_t max_frame_bytes() const { return 0; }
  virtual bool has_depth() const { return false; }
};

// The largest image a source may deliver, either side (above any camera mrnavd drives: 4K is 3840): a
// bigger one is a bad file or a broken driver, and an Error naming it, not an allocation.
inline constexpr int kMaxSourceSide = 8192;
// "" when w x h is a size a frame may have, else why not.
std::string frame_size_problem(int width, int height);

// When to try reopening a device that went away: first after first_ns, then twice as long after each
// failed try, up to max_ns, so that a device gone for good costs one try every max_ns and the capture
// thread waits (never spins) in between. A success starts again at first_ns.
class ReopenBackoff {
 public:
  ReopenBackoff(int64_t first_ns, int64_t max_ns) : first_ns_(first_ns), max_ns_(max_ns), delay_ns_(first_ns) {}
  // The device went away, or a try failed, at now_ns.
  void failed(int64_t now_ns) {
    next_ns_ = now_ns + delay_ns_;
    delay_ns_ = std::min(delay_ns_ * 2, max_ns_);
    ++failures_;
  }
  void succeeded() { delay_ns_ = first_ns_, failures_ = 0; }
  bool due(int64_t now_ns) const { return now_ns >= next_ns_; }
  int64_t wait_ns(int64_t now_ns) const { return std::max<int64_t>(next_ns_ - now_ns, 0); }
  int64_t next_delay_ns() const { return delay_ns_; }  // after the next failure
  uint64_t failures() const { return failures_; }      // in a row

 private:
  int64_t first_ns_, max_ns_, delay_ns_;
  int64_t next_ns_ = 0;
  uint64_t failures_ = 0;
};

// Options of every source kind (the [source] section of mrnavd.toml).
struct SourceOptions {
  std::string spec;         // v4l2:/dev/videoN | kinect:N | dir:PATH | sim:SCENARIO
  double fps = 10.0;        // dir: pacing
  bool loop = true;         // dir: start again after the last image
  struct V4l2 {
    std::string format = "yuyv";  // yuyv | grey
    int width = 640;
    int height = 480;
    double fps = 30.0;
    int buffers = 4;
    int reopen_ms = 1000;
  } v4l2;
  struct Kinect {
    double max_depth_m = 10.0; // deeper readings count as no data
  } kinect;
};

// A parsed source spec. Throws InputError: "source 'foo': expected v4l2:/dev/videoN, kinect:N, dir:PATH
// or sim:SCENARIO".
struct SourceSpec {
  std::string kind;  // v4l2, kinect, dir, sim
  std::string arg;
};
SourceSpec parse_source_spec(const std::string& spec);

// Opens the source the options name. Throws InputError/Error naming the device or path.
std::unique_ptr<FrameSource> open_source(const SourceOptions& options, const Clock& clock);

// Other areas register their kinds here at setup (the simulator registers "sim"); open_source consults
// this table before its built-in kinds.
using SourceFactory = std::function<std::unique_ptr<FrameSource>(const SourceSpec&, const SourceOptions&, const Clock&)>;
void register_source(const std::string& kind, SourceFactory factory);

// Image-directory source: every png/jpg/jpeg/pgm/ppm/bmp/tif/tiff in `dir`, sorted by name, read as
// grey, one per 1/fps seconds of `clock`. A file that cannot be read is skipped with an Error result.
class DirSource final : public FrameSource {
 public:
  DirSource(const std::filesystem::path& dir, double fps, bool loop, const Clock& clock);
  CaptureResult capture(Frame& frame, int timeout_ms) override;
  std::string describe() const override;
  size_t count() const { return files_.size(); }

 private:
  std::filesystem::path dir_;
  std::vector<std::filesystem::path> files_;
  double fps_;
  bool loop_;
  const Clock& clock_;
  size_t next_ = 0;
  int64_t next_due_ns_ = 0;
  uint64_t frames_ = 0;
};

}  // namespace mrnav::pipeline
