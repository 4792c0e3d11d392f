#include "mrnav/vision/image_ops.hpp"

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

ImageOps::ImageOps(gpu::Context& ctx) {
  for (int f = 0; f < 4; ++f)
    for (int quad = 0; quad < 2; ++quad)
      convert_[quad][f] =
          gpu::Kernel(ctx, KernelDesc{.shader = quad ? ShaderId::convert_u8_quad : ShaderId::convert_u8, .buffers = 2,
                                      .push_bytes = sizeof(ConvertPush), .spec = {int32_t{f}}});
  for (int a = 0; a < 2; ++a)
    for (int d = 0; d < 2; ++d)
      blur_[a][d] = gpu::Kernel(ctx, KernelDesc{.shader = ShaderId::blur_1d, .buffers = 4, .push_bytes = sizeof(BlurPush),
                                                .spec = {int32_t{a}, false, d == 1}});
  for (int c = 0; c < 2; ++c) {
    resample_[c] = gpu::Kernel(ctx, KernelDesc{.shader = ShaderId::resample, .buffers = 2,
                                               .push_bytes = sizeof(ResamplePush), .spec = {c == 1}});
    warp_[c] = gpu::Kernel(ctx, KernelDesc{.shader = ShaderId::warp, .buffers = 4,
                                           .push_bytes = sizeof(SizePush), .spec = {c == 1}});
  }
  gradient_ = gpu::Kernel(ctx, KernelDesc{.shader = ShaderId::gradient, .buffers = 3, .push_bytes = sizeof(SizePush)});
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

}  // namespace mrnav::vision
