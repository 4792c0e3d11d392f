#pragma once
// Fast Line Finder (Kahn, Kitchen & Riseman, PAMI 1990, after Burns, Hanson & Riseman 1986).
//
//  1. per pixel (shaders/flf_label.comp, CPU twin ref::flf_pixels): Sobel gradient, magnitude threshold,
//     orientation bucket labels in partition A (n_buckets over 360 degrees, so edge polarity is kept)
//     and, with overlap on, in partition B shifted by half a bucket; optional bias: the first bias
//     orientation sits at the centre of a bucket, and with a bias window only pixels whose edge
//     orientation is near a bias orientation are kept;
//  2. CPU (FlfGrouper): line-support regions = 8-connected components of equal label (union-find, one
//     raster pass per partition); with overlap on, Burns' voting: every pixel votes for the longer of
//     its two regions (bounding-box diagonal) and a region is kept when at least half of its pixels
//     voted for it, and it is then fitted to the pixels that voted for it;
//  3. fit: magnitude-weighted centroid and principal axis (or the normal of the mean gradient), endpoints
//     from the extreme projections of the region's pixels; attributes length, contrast (mean magnitude),
//     width and residual (weighted RMS distance to the line). Endpoints are ordered so polarity is +1.
#include <cstdint>
#include <expected>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "mrnav/core/error.hpp"
#include "mrnav/core/image.hpp"
#include "mrnav/match/lines.hpp"

namespace mrnav::gpu {
class Buffer;
class CommandList;
class Context;
}

namespace mrnav::match {

enum class FlfFit { PrincipalAxis, GradientNormal };

struct FlfParams {
  double mag_thresh = 10.0;  // gradient magnitude threshold, grey levels per pixel (|Sobel| / 8)
  int n_buckets = 8;         // orientation buckets over 360 degrees, 4..64
  bool overlap = true;       // Burns' second partition (shifted half a bucket) and voting
  // Line orientations to favour, image degrees (0 horizontal, 90 vertical, mod 180), at most 4. The
  // first is put at the centre of a bucket; with bias_window_deg > 0 only pixels whose edge orientation
  // is within the window of one of them are kept.
  std::vector<double> bias_deg{};
  double bias_window_deg = 0.0;
  int min_region_px = 10;      // smallest support region (pixels)
  double min_length_px = 10.0;  // shortest line kept (pixels)
  FlfFit fit = FlfFit::PrincipalAxis;

  // Throws InputError naming the parameter and its allowed range.
  void validate() const;
};

// Per-pixel stage output: one label word and one gradient per pixel, row-major.
inline constexpr uint32_t kFlfNoLabel = 0xFFu;
inline uint32_t flf_label_a(uint32_t word) { return word & 0xFFu; }
inline uint32_t flf_label_b(uint32_t word) { return (word >> 8) & 0xFFu; }

struct FlfPixelView {
  int width = 0;
  int height = 0;
  std::span<const uint32_t> label;  // bits 0-7 bucket in A, 8-15 bucket in B; kFlfNoLabel = not support
  std::span<const float> grad;      // gx, gy interleaved (grey levels per pixel)
};

struct FlfPixels {
  int width = 0;
  int height = 0;
  std::vector<uint32_t> label;
  std::vector<float> grad;
  FlfPixelView view() const { return {width, height, label, grad}; }
};

// Push constants of flf_label.comp (std430 push-constant block, vec4s at 16-byte offsets).
struct FlfPush {
  int32_t width, height;
  float mag_thresh_sq;  // threshold^2 on (gx^2 + gy^2)
  float offset;         // start angle of partition A's bucket 0 (radians)
  float inv_fine;       // fine bins per radian, 2 n_buckets / (2 pi)
  int32_t n_fine;       // 2 n_buckets
  int32_t overlap;
  int32_t n_bias;
  float bias_cos_min;   // keep when cos(2 (orientation - bias)) >= this (bias window on)
  float pad_[3];
  float bias_c2[4];     // cos and sin of twice each bias *gradient* direction
  float bias_s2[4];
};
static_assert(sizeof(FlfPush) == 80);
FlfPush flf_push(const FlfParams& params, int width, int height);

namespace ref {
// CPU twin of flf_label.comp, in double precision. `grey` holds grey levels (0..255).
FlfPixels flf_pixels(const ImageF& grey, const FlfParams& params);
}  // namespace ref

struct FlfStats {
  int support_px = 0;  // pixels above threshold (and inside the bias window)
  int regions = 0;     // connected regions over both partitions
  int kept = 0;        // regions that won the vote (or all, without overlap) and were large enough
};

// Grouping and fitting on the CPU. Keeps its work arrays between calls (no allocation once warmed up
// at a given size). Not thread-shared: one per thread.
class FlfGrouper {
 public:
  // Out of line: Region and Fit are defined in flf.cpp.
  FlfGrouper();
  ~FlfGrouper();
  FlfGrouper(FlfGrouper&&) noexcept;
  FlfGrouper& operator=(FlfGrouper&&) noexcept;
  void run(const FlfPixelView& pixels, const FlfParams& params, LineSet& out, FlfStats* stats = nullptr);

 private:
  struct Region;
  struct Fit;
  std::vector<int32_t> strong_;        // indices of support pixels, raster order
  std::vector<int16_t> sx_, sy_;       // their coordinates (images are at most 16384 on a side)
  std::vector<int32_t> parent_[2];     // union-find per partition (index = pixel)
  std::vector<int32_t> region_of_[2];  // per strong pixel (index into strong_): region id
  std::vector<Region> regions_[2];
  std::vector<int32_t> diag_[2];       // per region: squared bounding-box diagonal
  std::vector<uint8_t> to_b_;          // per strong pixel: voted for its partition-B region
  std::vector<int32_t> owner_;         // per strong pixel: the Fit it belongs to, -1 none
  std::vector<Fit> fits_;
};

// The whole detector on the CPU (ref::flf_pixels + FlfGrouper): the fallback without a GPU.
LineSet detect_lines_cpu(const ImageU8& image, const FlfParams& params, FlfStats* stats = nullptr);

// The per-pixel stage on the GPU: the flf_label kernel, its label and gradient buffers and their
// recording, for FlfDetector and for the line pathway's GPU extension (which records it into the
// frame's command list). The readback goes through staging where device memory is not host-visible.
//
// Contract: built at setup for images up to max_width x max_height (throws InputError outside
// [1, 16384]); record() puts the labelling of a float grey image (row-major, width x height within the
// maximum, grey levels 0..255; the caller puts the barrier after whatever wrote it) and its readback into
// a command list; once that list has run, pixels() and read() give the output, until the next record().
// Borrows the Context, which must outlive it.
class FlfGpu {
 public:
  FlfGpu(gpu::Context& ctx, int max_width, int max_height);
  ~FlfGpu();

  int max_width() const;
  int max_height() const;
  void record(gpu::CommandList& cmd, const gpu::Buffer& grey, int width, int height, const FlfParams& params);
  // The last recorded frame's output, in place (no copy) or copied into `out`.
  FlfPixelView pixels() const;
  void read(FlfPixels& out) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The detector with the per-pixel stage on the GPU (FlfGpu).
//
// Contract: built at setup for images up to max_width x max_height (it compiles its pipelines and
// allocates every buffer then); detect() is the per-frame call and never throws. One thread calls it;
// it owns its buffers, frame slot and grouper, and borrows the Context (which must outlive it).
class FlfDetector {
 public:
  FlfDetector(gpu::Context& ctx, const FlfParams& params, int max_width, int max_height);
  ~FlfDetector();
  FlfDetector(const FlfDetector&) = delete;
  FlfDetector& operator=(const FlfDetector&) = delete;

  const FlfParams& params() const { return params_; }
  // Upload, per-pixel stage on the GPU, wait, group and fit. Fails on an image larger than the
  // maximum or a device error.
  Expected<> detect(const ImageU8& image, LineSet& out, FlfStats* stats = nullptr);
  // The last frame's per-pixel output (valid until the next detect()).
  FlfPixelView pixels() const;
  // Wall time of the last detect() split into GPU (upload to readback) and CPU grouping, milliseconds.
  double last_gpu_ms() const { return gpu_ms_; }
  double last_group_ms() const { return group_ms_; }

 private:
  struct Impl;
  FlfParams params_;
  std::unique_ptr<Impl> impl_;
  FlfGrouper grouper_;
  double gpu_ms_ = 0.0;
  double group_ms_ = 0.0;
};

}  // namespace mrnav::match
