#include "mrnav/vision/flow_peers.hpp"

#include <cstring>

#include <fmt/core.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/optflow.hpp>
#include <opencv2/video/tracking.hpp>

#include "mrnav/core/error.hpp"

namespace mrnav::vision {

namespace {
cv::Mat wrap(const ImageU8& img) {
  return cv::Mat(img.height(), img.width(), CV_8UC1, const_cast<uint8_t*>(img.data()));
}
cv::Mat wrap(const ImageF& img) {
  return cv::Mat(img.height(), img.width(), CV_32FC1, const_cast<float*>(img.data()));
}
}  // namespace

struct OpenCvFlow::Impl {
  cv::Ptr<cv::DenseOpticalFlow> algorithm;
  cv::Mat flow;
};

OpenCvFlow::OpenCvFlow(const std::string& method) : method_(method), impl_(std::make_unique<Impl>()) {
  if (method == "tvl1") impl_->algorithm = cv::optflow::DualTVL1OpticalFlow::create();
  else if (method == "dis-medium") impl_->algorithm = cv::DISOpticalFlow::create(cv::DISOpticalFlow::PRESET_MEDIUM);
  else throw InputError(fmt::format("unknown OpenCV flow method '{}' (tvl1 or dis-medium)", method));
}

OpenCvFlow::~OpenCvFlow() = default;

FlowField OpenCvFlow::calc(const ImageU8& i0, const ImageU8& i1) {
  impl_->algorithm->calc(wrap(i0), wrap(i1), impl_->flow);
  const cv::Mat& m = impl_->flow;
  FlowField f(m.cols, m.rows);
  for (int y = 0; y < m.rows; ++y) {
    const auto* row = m.ptr<cv::Vec2f>(y);
    for (int x = 0; x < m.cols; ++x) f.u(x, y) = row[x][0], f.v(x, y) = row[x][1];
  }
  return f;
}

ImageU8 resize_area(const ImageU8& img, int width, int height) {
  cv::Mat out;
  cv::resize(wrap(img), out, cv::Size(width, height), 0, 0, cv::INTER_AREA);
  ImageU8 r(width, height);
  for (int y = 0; y < height; ++y) std::memcpy(&r(0, y), out.ptr<uint8_t>(y), size_t(width));
  return r;
}

FlowField resize_flow(const FlowField& flow, int width, int height) {
  cv::Mat u, v;
  cv::resize(wrap(flow.u), u, cv::Size(width, height), 0, 0, cv::INTER_AREA);
  cv::resize(wrap(flow.v), v, cv::Size(width, height), 0, 0, cv::INTER_AREA);
  const float fx = float(width) / float(flow.width()), fy = float(height) / float(flow.height());
  FlowField r(width, height);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) r.u(x, y) = u.at<float>(y, x) * fx, r.v(x, y) = v.at<float>(y, x) * fy;
  return r;
}

}  // namespace mrnav::vision
