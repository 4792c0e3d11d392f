#pragma once
// The GPU image kernels that every pipeline stage is built from: 8-bit to float, separable Gaussian,
// pyramid resampling (any factor in (0, 1)), central-difference gradients, bilinear/bicubic warping.
// Each records into a CommandList; buffers are float images of width*height (row-major) unless noted.
// The CPU twins are in vision/ref.hpp; tests/vision/test_image_ops.cpp compares them.
//
// Contract: an ImageOps is built once per Context at setup (it compiles its pipelines) and then only
// records; it owns no per-frame state, so one instance serves every pipeline on that Context.
#include <memory>

#include "mrnav/gpu/commands.hpp"
#include "mrnav/vision/ref.hpp"

namespace mrnav::vision {

// Gaussian taps on the device, for blur passes. Setup-time object.
class GaussianTaps {
 public:
  GaussianTaps(gpu::Context& ctx, double sigma, int radius = -1);
  double sigma() const { return sigma_; }
  int radius() const { return static_cast<int>(taps_.size()) - 1; }
  const std::vector<double>& taps() const { return taps_; }
  const gpu::Buffer& buffer() const { return buffer_; }

 private:
  double sigma_;
  std::vector<double> taps_;
  gpu::Buffer buffer_;
};

// Push-constant blocks, mirrored from the shaders.
struct ConvertPush {
  int32_t width, height, row_bytes;
  float scale;
};
static_assert(sizeof(ConvertPush) == 16);
struct BlurPush {
  int32_t width, height, radius;
};
static_assert(sizeof(BlurPush) == 12);
struct ResamplePush {
  int32_t src_width, src_height, dst_width, dst_height;
  float scale_x, scale_y, gain;
};
static_assert(sizeof(ResamplePush) == 28);
struct SizePush {
  int32_t width, height;
};
static_assert(sizeof(SizePush) == 8);

class ImageOps {
 public:
  // Build::Now makes every pipeline (side by side); Build::Deferred only declares them, and the owner
  // builds those its recording dispatches (kernels(), gpu::build_kernels with a gpu::KernelPlan).
  explicit ImageOps(gpu::Context& ctx, gpu::Build build = gpu::Build::Now);
  // Every kernel, built or declared.
  std::vector<gpu::Kernel*> kernels();

  // src: height rows of row_bytes bytes (buffer size rounded up to 4 bytes).
  void to_float(gpu::CommandList& cmd, PixelFormat format, const gpu::Buffer& src, int row_bytes,
                const gpu::Buffer& dst, int width, int height, float scale = 1.0f) const;
  // One pass of the separable blur (blur_1d.comp; axis 0 = x, 1 = y) over a width x height source; with
  // `decimate`, only every other sample along the axis (the output is then (n + 1) / 2 long on it).
  // Each invocation writes kBlurOutputs consecutive outputs along the axis (blur_1d.comp's kOut).
  static constexpr uint32_t kBlurOutputs = 4;
  // The workgroups of a blur_1d.comp pass of kernel k (any workgroup size) over a width x height source.
  static gpu::Groups blur_groups(const gpu::Kernel& k, int axis, int width, int height, bool decimate);
  void blur_1d(gpu::CommandList& cmd, int axis, const GaussianTaps& taps, const gpu::Buffer& src,
               const gpu::Buffer& dst, int width, int height, bool decimate = false) const;
  // Both passes with a barrier between; `tmp` holds the horizontal pass. Ends without a barrier.
  void gaussian(gpu::CommandList& cmd, const GaussianTaps& taps, const gpu::Buffer& src, const gpu::Buffer& tmp,
                const gpu::Buffer& dst, int width, int height) const;
  // A pyramid step at zoom 1/2: both passes decimating, dst (width + 1) / 2 x (height + 1) / 2, tmp holding
  // the (width + 1) / 2 x height x pass; with the taps of ref::zoom_sigma(0.5), ref::zoom_out(src, 0.5)
  // (the Gaussian, then bicubic sampling at integer positions: the samples themselves). Ends without a
  // barrier.
  void zoom_half(gpu::CommandList& cmd, const GaussianTaps& taps, const gpu::Buffer& src, const gpu::Buffer& tmp,
                 const gpu::Buffer& dst, int width, int height) const;
  // A pyramid step at any zoom (ref::zoom_out with the taps of ref::zoom_sigma(zoom)): zoom_half at 1/2,
  // else the Gaussian into `smooth` (tmp holding its x pass) and bicubic resampling into dst_width x
  // dst_height. tmp and smooth hold width x height. Ends without a barrier.
  void zoom_out(gpu::CommandList& cmd, const GaussianTaps& taps, const gpu::Buffer& src, const gpu::Buffer& tmp,
                const gpu::Buffer& smooth, const gpu::Buffer& dst, int width, int height, int dst_width,
                int dst_height, double zoom) const;
  void resample(gpu::CommandList& cmd, Interp interp, const gpu::Buffer& src, int src_width, int src_height,
                const gpu::Buffer& dst, int dst_width, int dst_height, float scale_x, float scale_y,
                float gain = 1.0f) const;
  void gradient(gpu::CommandList& cmd, const gpu::Buffer& src, const gpu::Buffer& gx, const gpu::Buffer& gy,
                int width, int height) const;
  void warp(gpu::CommandList& cmd, Interp interp, const gpu::Buffer& src, const gpu::Buffer& u,
            const gpu::Buffer& v, const gpu::Buffer& dst, int width, int height) const;

 private:
  gpu::Kernel convert_[2][4];  // [one pixel, four pixels][format]
  gpu::Kernel blur_[2][2];  // [axis][decimate]
  gpu::Kernel resample_[2];
  gpu::Kernel gradient_;
  gpu::Kernel warp_[2];
};

// A camera frame brought down to a working size without a full-size blur: along each axis, while the
// image is at least twice the target there, a decimating 2x step (the zoom-1/2 Gaussian, every other
// sample: blur_1d with decimate); then one Gaussian for the shrink that remains (the larger of the two
// axes', resize_sigma) and a bicubic resample to the target. Sample i of a decimated axis is sample 2i
// before it, so the whole map stays x_target -> x_source = x * (source / target), the resample
// convention. CPU twin: ref_downsize. Setup-time object (taps and scratch for one pair of sizes).
class Downsize {
 public:
  Downsize(gpu::Context& ctx, int src_width, int src_height, int dst_width, int dst_height);
  int steps_x() const { return steps_x_; }
  int steps_y() const { return steps_y_; }
  // src: src_width x src_height float; dst: dst_width x dst_height. Ends without a barrier.
  void record(gpu::CommandList& cmd, const ImageOps& ops, const gpu::Buffer& src, const gpu::Buffer& dst) const;

 private:
  int src_w_, src_h_, dst_w_, dst_h_;
  int steps_x_ = 0, steps_y_ = 0;
  int mid_w_, mid_h_;  // after the decimating steps
  GaussianTaps half_;
  std::unique_ptr<GaussianTaps> final_;  // none when nothing shrinks after the steps
  gpu::Buffer a_, b_, tmp_;              // ping-pong for the steps (the source size at most), the final blur
};
// The anti-alias sigma before shrinking by `shrink` (> 1): the IPOL zoom sigma of zoom 1 / shrink.
double resize_sigma(double shrink);
// Downsize's CPU twin.
ImageF ref_downsize(const ImageF& src, int dst_width, int dst_height);

// Bytes of a float image buffer.
inline vk::DeviceSize float_bytes(int width, int height) {
  return static_cast<vk::DeviceSize>(width) * static_cast<vk::DeviceSize>(height) * sizeof(float);
}

}  // namespace mrnav::vision
