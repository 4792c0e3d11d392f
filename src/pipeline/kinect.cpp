#include "mrnav/pipeline/kinect.hpp"

#include <libfreenect.h>
#include <sys/time.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <thread>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include "mrnav/core/error.hpp"

namespace mrnav::pipeline {

double kinect_raw_to_metres(uint16_t raw, double max_depth_m) {
  if (raw >= kKinectNoData) return std::numeric_limits<double>::quiet_NaN();
  const double a = raw / 2842.5 + 1.1863;
  // tan() turns negative past pi/2 (raw > ~1092): the fit says nothing there.
  if (a >= 0.5 * M_PI) return std::numeric_limits<double>::quiet_NaN();
  const double d = 0.1236 * std::tan(a);
  return d > 0.0 && d <= max_depth_m ? d : std::numeric_limits<double>::quiet_NaN();
}

uint16_t kinect_metres_to_raw(double metres, double max_depth_m) {
  if (!(metres > 0.0) || metres > max_depth_m) return kKinectNoData;
  const double raw = std::round((std::atan(metres / 0.1236) - 1.1863) * 2842.5);
  if (raw < 0.0 || raw >= kKinectNoData) return kKinectNoData;
  const auto r = static_cast<uint16_t>(raw);
  // Rounding can step past the pole or the maximum; such a reading is no reading.
  return std::isnan(kinect_raw_to_metres(r, max_depth_m)) ? kKinectNoData : r;
}

KinectDepthTable::KinectDepthTable(double max_depth_m) {
  for (size_t i = 0; i < table_.size(); ++i)
    table_[i] = static_cast<float>(kinect_raw_to_metres(static_cast<uint16_t>(i), max_depth_m));
}

void KinectDepthTable::convert(std::span<const uint16_t> raw, ImageF& metres, int width, int height) const {
  if (metres.width() != width || metres.height() != height) metres = ImageF(width, height);
  const size_t n = std::min(raw.size(), metres.size());
  for (size_t i = 0; i < n; ++i) metres[i] = (*this)(raw[i]);
}

KinectSource::KinectSource(int index, SourceOptions::Kinect options, const Clock& clock)
    : index_(index), options_(options), clock_(clock), table_(options.max_depth_m),
      depth_raw_(size_t{kKinectWidth} * kKinectHeight), rgb_(size_t{kKinectWidth} * kKinectHeight * 3),
      backoff_(kReopenFirstNs, kReopenMaxNs) {
  bool missing = false;
  if (const std::string why = open_device(missing); !why.empty()) {
    if (missing) throw InputError(why);
    throw Error(why);
  }
}

std::string KinectSource::open_device(bool& missing) {
  missing = false;
  if (freenect_init(&ctx_, nullptr) < 0) {
    ctx_ = nullptr;
    return fmt::format("kinect:{}: libfreenect could not start (libusb)", index_);
  }
  freenect_set_log_level(ctx_, FREENECT_LOG_WARNING);
  freenect_select_subdevices(ctx_, FREENECT_DEVICE_CAMERA);
  const int n = freenect_num_devices(ctx_);
  if (index_ < 0 || index_ >= n) {
    close_device();
    missing = true;
    return fmt::format("kinect:{}: no Kinect at index {} ({} found; is it plugged in and allowed by the udev rule?)",
                       index_, index_, n);
  }
  if (freenect_open_device(ctx_, &dev_, index_) < 0) {
    dev_ = nullptr;
    close_device();
    return fmt::format("kinect:{}: cannot open the camera (busy, or no permission on /dev/bus/usb)", index_);
  }
  freenect_set_user(dev_, this);
  freenect_set_depth_callback(dev_, &KinectSource::depth_callback);
  freenect_set_video_callback(dev_, &KinectSource::video_callback);
  // Debian's fakenect replays only these two modes; the conversion to metres is ours.
  if (freenect_set_depth_mode(dev_, freenect_find_depth_mode(FREENECT_RESOLUTION_MEDIUM, FREENECT_DEPTH_11BIT)) < 0 ||
      freenect_set_video_mode(dev_, freenect_find_video_mode(FREENECT_RESOLUTION_MEDIUM, FREENECT_VIDEO_RGB)) < 0 ||
      freenect_start_depth(dev_) < 0 || freenect_start_video(dev_) < 0) {
    close_device();
    return fmt::format("kinect:{}: cannot start 640x480 11-bit depth and RGB video", index_);
  }
  fresh_depth_ = have_video_ = false;
  return "";
}

void KinectSource::close_device() {
  if (dev_) {
    freenect_stop_depth(dev_);
    freenect_stop_video(dev_);
    freenect_close_device(dev_);
    dev_ = nullptr;
  }
  if (ctx_) freenect_shutdown(ctx_);
  ctx_ = nullptr;
}

KinectSource::~KinectSource() { close_device(); }

void KinectSource::depth_callback(_freenect_device* dev, void* depth, uint32_t) {
  auto* self = static_cast<KinectSource*>(freenect_get_user(dev));
  std::memcpy(self->depth_raw_.data(), depth, self->depth_raw_.size() * sizeof(uint16_t));
  self->depth_t_ns_ = self->clock_.now_ns();
  self->fresh_depth_ = true;
  ++self->depth_frames_;
}

void KinectSource::video_callback(_freenect_device* dev, void* rgb, uint32_t) {
  auto* self = static_cast<KinectSource*>(freenect_get_user(dev));
  std::memcpy(self->rgb_.data(), rgb, self->rgb_.size());
  self->video_t_ns_ = self->clock_.now_ns();
  self->have_video_ = true;
  ++self->video_frames_;
}

CaptureResult KinectSource::capture(Frame& frame, int timeout_ms) {
  if (!dev_) {
    // Gone: try again when the backoff says, and wait (within the timeout) until then, never spin.
    const int64_t now = clock_.now_ns();
    if (!backoff_.due(now)) {
      std::this_thread::sleep_for(std::chrono::nanoseconds(std::min(backoff_.wait_ns(now), int64_t{timeout_ms} * 1'000'000)));
      return {CaptureStatus::NoDevice, fmt::format("kinect:{} is gone; trying to reopen it", index_)};
    }
    bool missing = false;
    if (const std::string why = open_device(missing); !why.empty()) {
      backoff_.failed(now);
      return {CaptureStatus::NoDevice, fmt::format("{}; next try in {:.0f} ms", why, ns_to_ms(backoff_.wait_ns(now)))};
    }
    backoff_.succeeded();
    ++reopens_;
    spdlog::info("kinect:{} reopened", index_);
  }
  const int64_t deadline = clock_.now_ns() + int64_t{timeout_ms} * 1'000'000;
  while (!(fresh_depth_ && have_video_)) {
    const int64_t left_us = (deadline - clock_.now_ns()) / 1000;
    if (left_us <= 0) return {CaptureStatus::Timeout, {}};
    timeval tv{static_cast<time_t>(left_us / 1'000'000), static_cast<suseconds_t>(left_us % 1'000'000)};
    const int r = freenect_process_events_timeout(ctx_, &tv);
    if (r < 0) {
      // A replay that ran out of recorded frames, or the USB device went away.
      if (depth_frames_ > 0 && std::getenv("FAKENECT_PATH"))
        return {CaptureStatus::End, fmt::format("kinect:{}: the fakenect recording ended", index_)};
      close_device();
      backoff_.failed(clock_.now_ns());
      return {CaptureStatus::NoDevice, fmt::format("kinect:{}: libfreenect event loop failed ({}); reopening, first in "
                                                   "{:.0f} ms, then up to every {:.0f} ms",
                                                   index_, r, ns_to_ms(kReopenFirstNs), ns_to_ms(kReopenMaxNs))};
    }
  }
  fresh_depth_ = false;
  frame.shape(kKinectWidth, kKinectHeight, vision::PixelFormat::Rgb24, kKinectWidth * 3);
  std::memcpy(frame.pixels.data(), rgb_.data(), rgb_.size());
  table_.convert(depth_raw_, frame.depth_m, kKinectWidth, kKinectHeight);
  frame.stamp.t_ns = depth_t_ns_;
  frame.depth_t_ns = depth_t_ns_;
  frame.dropped_before = 0;
  return {CaptureStatus::Frame, {}};
}

std::string KinectSource::describe() const {
  return fmt::format("kinect {} (640x480 11-bit depth to metres, max {:g} m, RGB video)", index_, options_.max_depth_m);
}

}  // namespace mrnav::pipeline
