#include "mrnav/vision/image_ops.hpp"

#include <algorithm>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"

namespace mrnav::vision {

using gpu::KernelDesc;
using gpu::ShaderId;

GaussianTaps::GaussianTaps(gpu::Context& ctx, double sigma, int radius)
    : sigma_(sigma), taps_(ref::gaussian_taps(sigma, radius)), buffer_(ctx, taps_.size() * sizeof(float)) {
  std::vector<float> f(taps_.begin(), taps_.end());
  gpu::upload(ctx, buffer_, std::span<const float>(f));
}

ImageOps::ImageOps(gpu::Context& ctx, gpu::Build build) {
  for (int f = 0; f < 4; ++f)
    for (int quad = 0; quad < 2; ++quad)
      convert_[quad][f] = gpu::Kernel::declare(
          ctx, KernelDesc{.shader = quad ? ShaderId::convert_u8_quad : ShaderId::convert_u8, .buffers = 2,
                          .push_bytes = sizeof(ConvertPush), .spec = {int32_t{f}}});
  for (int a = 0; a < 2; ++a)
    for (int d = 0; d < 2; ++d)
      blur_[a][d] = gpu::Kernel::declare(ctx, KernelDesc{.shader = ShaderId::blur_1d, .buffers = 4,
                                                         .push_bytes = sizeof(BlurPush), .spec = {int32_t{a}, false, d == 1}});
  for (int c = 0; c < 2; ++c) {
    resample_[c] = gpu::Kernel::declare(ctx, KernelDesc{.shader = ShaderId::resample, .buffers = 2,
                                                        .push_bytes = sizeof(ResamplePush), .spec = {c == 1}});
    warp_[c] = gpu::Kernel::declare(ctx, KernelDesc{.shader = ShaderId::warp, .buffers = 4,
                                                    .push_bytes = sizeof(SizePush), .spec = {c == 1}});
  }
  gradient_ =
      gpu::Kernel::declare(ctx, KernelDesc{.shader = ShaderId::gradient, .buffers = 3, .push_bytes = sizeof(SizePush)});
  if (build == gpu::Build::Now) gpu::build_kernels(ctx, kernels());
}

std::vector<gpu::Kernel*> ImageOps::kernels() {
  std::vector<gpu::Kernel*> out;
  for (auto& row : convert_)
    for (auto& k : row) out.push_back(&k);
  for (auto& row : blur_)
    for (auto& k : row) out.push_back(&k);
  for (auto& k : resample_) out.push_back(&k);
  for (auto& k : warp_) out.push_back(&k);
  out.push_back(&gradient_);
  return out;
}

void ImageOps::to_float(gpu::CommandList& cmd, PixelFormat format, const gpu::Buffer& src, int row_bytes,
                        const gpu::Buffer& dst, int width, int height, float scale) const {
  // Four pixels per invocation when every row starts on a word and ends on a texel of four floats.
  const bool quad = width % 4 == 0 && row_bytes % 4 == 0;
  const auto& k = convert_[quad][static_cast<int>(format)];
  cmd.dispatch(k, {src, dst}, gpu::CommandList::cover(k, uint32_t(quad ? width / 4 : width), uint32_t(height)),
               ConvertPush{width, height, row_bytes, scale});
}

void ImageOps::blur_1d(gpu::CommandList& cmd, int axis, const GaussianTaps& taps, const gpu::Buffer& src,
                       const gpu::Buffer& dst, int width, int height, bool decimate) const {
  const auto& k = blur_[axis][decimate ? 1 : 0];
  // The range binding (the normalisation, off here) is not read; the taps fill it.
  cmd.dispatch(k, {src, dst, taps.buffer(), taps.buffer()}, blur_groups(k, axis, width, height, decimate),
               BlurPush{width, height, taps.radius()});
}

gpu::Groups ImageOps::blur_groups(const gpu::Kernel& k, int axis, int width, int height, bool decimate) {
  const uint32_t ow = decimate && axis == 0 ? (uint32_t(width) + 1) / 2 : uint32_t(width);
  const uint32_t oh = decimate && axis == 1 ? (uint32_t(height) + 1) / 2 : uint32_t(height);
  const auto along = [](uint32_t n) { return (n + kBlurOutputs - 1) / kBlurOutputs; };
  return gpu::CommandList::cover(k, axis == 0 ? along(ow) : ow, axis == 1 ? along(oh) : oh);
}

void ImageOps::zoom_half(gpu::CommandList& cmd, const GaussianTaps& taps, const gpu::Buffer& src,
                         const gpu::Buffer& tmp, const gpu::Buffer& dst, int width, int height) const {
  blur_1d(cmd, 0, taps, src, tmp, width, height, true);
  // tmp written by the horizontal pass, read by the vertical pass
  cmd.barrier(gpu::Hazard::ComputeToCompute);
  blur_1d(cmd, 1, taps, tmp, dst, (width + 1) / 2, height, true);
}

void ImageOps::zoom_out(gpu::CommandList& cmd, const GaussianTaps& taps, const gpu::Buffer& src,
                        const gpu::Buffer& tmp, const gpu::Buffer& smooth, const gpu::Buffer& dst, int width,
                        int height, int dst_width, int dst_height, double zoom) const {
  if (zoom == 0.5) {  // bicubic sampling at (2x, 2y) returns samples: two decimating passes
    if (dst_width != (width + 1) / 2 || dst_height != (height + 1) / 2)
      throw Error(fmt::format("ImageOps::zoom_out: {}x{} at zoom 1/2 is {}x{}, not {}x{}", width, height,
                              (width + 1) / 2, (height + 1) / 2, dst_width, dst_height));
    zoom_half(cmd, taps, src, tmp, dst, width, height);
    return;
  }
  gaussian(cmd, taps, src, tmp, smooth, width, height);
  // smooth written by the blur, read by the resample
  cmd.barrier(gpu::Hazard::ComputeToCompute);
  const float s = static_cast<float>(1.0 / zoom);
  resample(cmd, Interp::Bicubic, smooth, width, height, dst, dst_width, dst_height, s, s);
}

void ImageOps::gaussian(gpu::CommandList& cmd, const GaussianTaps& taps, const gpu::Buffer& src,
                        const gpu::Buffer& tmp, const gpu::Buffer& dst, int width, int height) const {
  blur_1d(cmd, 0, taps, src, tmp, width, height);
  // tmp written by the horizontal pass, read by the vertical pass
  cmd.barrier(gpu::Hazard::ComputeToCompute);
  blur_1d(cmd, 1, taps, tmp, dst, width, height);
}

void ImageOps::resample(gpu::CommandList& cmd, Interp interp, const gpu::Buffer& src, int src_width, int src_height,
                        const gpu::Buffer& dst, int dst_width, int dst_height, float scale_x, float scale_y,
                        float gain) const {
  const auto& k = resample_[static_cast<int>(interp)];
  cmd.dispatch(k, {src, dst}, gpu::CommandList::cover(k, uint32_t(dst_width), uint32_t(dst_height)),
               ResamplePush{src_width, src_height, dst_width, dst_height, scale_x, scale_y, gain});
}

void ImageOps::gradient(gpu::CommandList& cmd, const gpu::Buffer& src, const gpu::Buffer& gx, const gpu::Buffer& gy,
                        int width, int height) const {
  cmd.dispatch(gradient_, {src, gx, gy}, gpu::CommandList::cover(gradient_, uint32_t(width), uint32_t(height)),
               SizePush{width, height});
}

void ImageOps::warp(gpu::CommandList& cmd, Interp interp, const gpu::Buffer& src, const gpu::Buffer& u,
                    const gpu::Buffer& v, const gpu::Buffer& dst, int width, int height) const {
  const auto& k = warp_[static_cast<int>(interp)];
  cmd.dispatch(k, {src, u, v, dst}, gpu::CommandList::cover(k, uint32_t(width), uint32_t(height)),
               SizePush{width, height});
}

double resize_sigma(double shrink) { return ref::zoom_sigma(1.0 / shrink); }

namespace {

// Decimating 2x steps along an axis of n samples towards `target`: while it is at least twice the target.
int halvings(int n, int target) {
  int k = 0;
  for (; n >= 2 * target; n = (n + 1) / 2) ++k;
  return k;
}

int halved(int n, int k) {
  for (int i = 0; i < k; ++i) n = (n + 1) / 2;
  return n;
}

}  // namespace

Downsize::Downsize(gpu::Context& ctx, int src_width, int src_height, int dst_width, int dst_height)
    : src_w_(src_width), src_h_(src_height), dst_w_(dst_width), dst_h_(dst_height),
      steps_x_(halvings(src_width, dst_width)), steps_y_(halvings(src_height, dst_height)),
      mid_w_(halved(src_width, steps_x_)), mid_h_(halved(src_height, steps_y_)), half_(ctx, ref::zoom_sigma(0.5)) {
  if (src_width < 1 || src_height < 1 || dst_width < 1 || dst_height < 1)
    throw InputError(fmt::format("downsize: {}x{} to {}x{}", src_width, src_height, dst_width, dst_height));
  // The shrink left after the steps (the resample's scale), on the axis that shrinks more.
  const double shrink = std::max(double(src_width) / dst_width / double(1 << steps_x_),
                                 double(src_height) / dst_height / double(1 << steps_y_));
  if (shrink > 1.0) final_ = std::make_unique<GaussianTaps>(ctx, resize_sigma(shrink));
  // The largest image after the source: the first step's output, or the source when there is none.
  const int first_w = steps_x_ > 0 ? (src_width + 1) / 2 : src_width;
  const int first_h = steps_x_ > 0 || steps_y_ == 0 ? src_height : (src_height + 1) / 2;
  const vk::DeviceSize bytes = float_bytes(first_w, first_h);
  a_ = gpu::Buffer(ctx, bytes);
  b_ = gpu::Buffer(ctx, bytes);
  tmp_ = gpu::Buffer(ctx, bytes);
}

void Downsize::record(gpu::CommandList& cmd, const ImageOps& ops, const gpu::Buffer& src, const gpu::Buffer& dst) const {
  const gpu::Buffer* cur = &src;
  const gpu::Buffer* bufs[2] = {&a_, &b_};
  int next = 0, w = src_w_, h = src_h_;
  for (int axis = 0; axis < 2; ++axis) {
    for (int k = 0; k < (axis == 0 ? steps_x_ : steps_y_); ++k) {
      // the source (the caller's writes) or the previous step's output, read by this step
      cmd.barrier(gpu::Hazard::ComputeToCompute);
      ops.blur_1d(cmd, axis, half_, *cur, *bufs[next], w, h, true);
      (axis == 0 ? w : h) = ((axis == 0 ? w : h) + 1) / 2;
      cur = bufs[next];
      next ^= 1;
    }
  }
  if (final_) {
    // the last step's output (or the source), read by the blur
    cmd.barrier(gpu::Hazard::ComputeToCompute);
    ops.gaussian(cmd, *final_, *cur, tmp_, *bufs[next], w, h);
    cur = bufs[next];
  }
  // the blur's (or the steps') output, read by the resample
  cmd.barrier(gpu::Hazard::ComputeToCompute);
  const float sx = float(double(src_w_) / dst_w_ / double(1 << steps_x_));
  const float sy = float(double(src_h_) / dst_h_ / double(1 << steps_y_));
  ops.resample(cmd, Interp::Bicubic, *cur, w, h, dst, dst_w_, dst_h_, sx, sy);
}

ImageF ref_downsize(const ImageF& src, int dst_width, int dst_height) {
  const auto half = ref::gaussian_taps(ref::zoom_sigma(0.5));
  ImageF cur = src;
  const int steps[2] = {halvings(src.width(), dst_width), halvings(src.height(), dst_height)};
  for (int axis = 0; axis < 2; ++axis) {
    for (int k = 0; k < steps[axis]; ++k) {
      const ImageF blurred = ref::blur_1d(cur, half, axis);
      ImageF out(axis == 0 ? (cur.width() + 1) / 2 : cur.width(), axis == 1 ? (cur.height() + 1) / 2 : cur.height());
      for (int y = 0; y < out.height(); ++y)
        for (int x = 0; x < out.width(); ++x) out(x, y) = blurred(axis == 0 ? 2 * x : x, axis == 1 ? 2 * y : y);
      cur = out;
    }
  }
  const double sx = double(src.width()) / dst_width / double(1 << steps[0]);
  const double sy = double(src.height()) / dst_height / double(1 << steps[1]);
  const double shrink = std::max(sx, sy);
  if (shrink > 1.0) cur = ref::gaussian(cur, resize_sigma(shrink));
  return ref::resample(cur, dst_width, dst_height, float(sx), float(sy), 1.0, Interp::Bicubic);
}

}  // namespace mrnav::vision
