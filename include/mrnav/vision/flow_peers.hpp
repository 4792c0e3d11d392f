#pragma once
// OpenCV's dense optical flow methods as peers for benchmarks and tests (mrnav bench flow), and the
// resizing that the resized-sequence measurements need. OpenCV stays an implementation detail here.
#include <memory>
#include <string>

#include "mrnav/core/image.hpp"

namespace mrnav::vision {

// One OpenCV method, created once: "tvl1" (cv::optflow::DualTVL1OpticalFlow with its defaults) or
// "dis-medium" (cv::DISOpticalFlow, PRESET_MEDIUM). calc() runs it on 8-bit grey images.
class OpenCvFlow {
 public:
  explicit OpenCvFlow(const std::string& method);
  ~OpenCvFlow();
  FlowField calc(const ImageU8& i0, const ImageU8& i1);
  const std::string& method() const { return method_; }

 private:
  struct Impl;
  std::string method_;
  std::unique_ptr<Impl> impl_;
};

// Area-averaged resizing (cv::INTER_AREA) of a grey image, and of a flow field with its vectors scaled
// by the size ratios (unknown ground truth in the source is not handled: use it on fully known flow).
ImageU8 resize_area(const ImageU8& img, int width, int height);
FlowField resize_flow(const FlowField& flow, int width, int height);

}  // namespace mrnav::vision
