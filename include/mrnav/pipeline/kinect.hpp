#pragma once
// Kinect v1 through libfreenect (docs/robot-io.md section 4): 640x480 FREENECT_DEPTH_11BIT raw disparity,
// converted to metres on the CPU (2047 = no data), and 640x480 FREENECT_VIDEO_RGB as the frame's image.
// Those two modes are also the only ones Debian's fakenect replays, so the same code runs on a recording
// (`fakenect DIR mrnavd ...`; the test writes its own recording in fakenect's format).
//
// Contract: opened at setup; capture() is called by the capture thread only and runs libfreenect's event
// loop (callbacks land on that same thread). A frame is emitted per depth frame, with the newest video
// frame as its image; capture waits until both have arrived once.
#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "mrnav/pipeline/source.hpp"

struct _freenect_context;
struct _freenect_device;

namespace mrnav::pipeline {

inline constexpr int kKinectWidth = 640;
inline constexpr int kKinectHeight = 480;
inline constexpr uint16_t kKinectNoData = 2047;  // FREENECT_DEPTH_RAW_NO_VALUE

// Raw 11-bit disparity to metres by the community fit d = 0.1236 tan(raw / 2842.5 + 1.1863), defined for
// raw < 2047 where the fit is positive; NaN elsewhere and beyond max_depth_m.
double kinect_raw_to_metres(uint16_t raw, double max_depth_m = 10.0);
// The inverse of that fit, rounded to the nearest raw value: what a Kinect would report for a surface at
// `metres` (the simulator's depth goes through it and back through the table, so it carries the Kinect's
// quantisation). kKinectNoData for no reading (0, NaN) and for depths outside the fit's range
// (below 0.1236 tan(1.1863) = 0.305 m, or beyond max_depth_m).
uint16_t kinect_metres_to_raw(double metres, double max_depth_m = 10.0);

// The same as a 2048-entry table (built once at setup), applied to a whole frame.
class KinectDepthTable {
 public:
  explicit KinectDepthTable(double max_depth_m);
  float operator()(uint16_t raw) const { return table_[raw & 0x7FF]; }
  void convert(std::span<const uint16_t> raw, ImageF& metres, int width, int height) const;

 private:
  std::array<float, 2048> table_{};
};

class KinectSource final : public FrameSource {
 public:
  KinectSource(int index, SourceOptions::Kinect options, const Clock& clock);
  ~KinectSource() override;
  KinectSource(const KinectSource&) = delete;
  KinectSource& operator=(const KinectSource&) = delete;

  CaptureResult capture(Frame& frame, int timeout_ms) override;
  std::string describe() const override;
  size_t max_frame_bytes() const override { return size_t{kKinectWidth} * kKinectHeight * 3; }
  bool has_depth() const override { return true; }

  uint64_t depth_frames() const { return depth_frames_; }
  uint64_t reopens() const { return reopens_; }
  // After the device goes away: the first reopen try after 250 ms (a USB glitch), then doubling to one
  // every 4 s (a Kinect unplugged costs a libusb scan every 4 s, not a spinning capture thread).
  static constexpr int64_t kReopenFirstNs = 250'000'000;
  static constexpr int64_t kReopenMaxNs = 4'000'000'000;
  uint64_t video_frames() const { return video_frames_; }

 private:
  // "" or why not; `missing`: no Kinect at the index (a usage error at start-up).
  std::string open_device(bool& missing);
  void close_device();
  static void depth_callback(_freenect_device* dev, void* depth, uint32_t timestamp);
  static void video_callback(_freenect_device* dev, void* rgb, uint32_t timestamp);

  int index_;
  SourceOptions::Kinect options_;
  const Clock& clock_;
  KinectDepthTable table_;
  _freenect_context* ctx_ = nullptr;
  _freenect_device* dev_ = nullptr;
  std::vector<uint16_t> depth_raw_;
  std::vector<uint8_t> rgb_;
  bool fresh_depth_ = false;
  bool have_video_ = false;
  int64_t depth_t_ns_ = 0;
  int64_t video_t_ns_ = 0;
  uint64_t depth_frames_ = 0;
  uint64_t video_frames_ = 0;
  uint64_t reopens_ = 0;
  ReopenBackoff backoff_;
};

}  // namespace mrnav::pipeline
