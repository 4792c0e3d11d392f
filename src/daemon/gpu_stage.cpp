#include "mrnav/daemon/gpu_stage.hpp"

#include <algorithm>
#include <cstring>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include "mrnav/core/error.hpp"

namespace mrnav::daemon {

using gpu::Hazard;
using vision::Interp;

std::vector<LevelSize> pyramid_sizes(const PyramidShape& shape) {
  std::vector<LevelSize> sizes{{shape.width, shape.height}};
  for (int k = 1; k < shape.levels; ++k) {
    const LevelSize& prev = sizes.back();
    sizes.push_back({vision::ref::zoom_size(prev.width, shape.zoom), vision::ref::zoom_size(prev.height, shape.zoom)});
  }
  return sizes;
}

namespace {
size_t round4(size_t n) { return (n + 3) & ~size_t{3}; }
// Anti-alias blur before shrinking by `shrink` (> 1): the IPOL zoom sigma of the equivalent zoom factor.
double resize_sigma(double shrink) { return vision::ref::zoom_sigma(1.0 / shrink); }
}  // namespace

GpuStage::GpuStage(gpu::Context& ctx, const PyramidShape& shape, const Intrinsics& camera,
                   std::vector<std::unique_ptr<GpuExtension>> extensions)
    : ctx_(ctx), shape_(shape), camera_(camera), sizes_(pyramid_sizes(shape)), ops_(ctx), ring_(ctx, 2),
      extensions_(std::move(extensions)) {
  if (shape_.width < 8 || shape_.height < 8 || shape_.levels < 1 || !(shape_.zoom > 0.0 && shape_.zoom < 1.0))
    throw InputError(fmt::format("pipeline size {}x{}, {} levels, zoom {}: out of range", shape_.width, shape_.height,
                                 shape_.levels, shape_.zoom));
  const double sigma = vision::ref::zoom_sigma(shape_.zoom);
  for (int k = 1; k < shape_.levels; ++k) level_taps_.push_back(std::make_unique<vision::GaussianTaps>(ctx, sigma));
  const vk::DeviceSize working = vision::float_bytes(shape_.width, shape_.height);
  tmp_ = gpu::Buffer(ctx, working);
  smooth_ = gpu::Buffer(ctx, working);
  for (auto& p : pyramids_) {
    p.sizes = sizes_;
    for (const auto& s : sizes_) p.levels.emplace_back(ctx, vision::float_bytes(s.width, s.height));
  }
  slots_.resize(ring_.size());
  for (auto& e : extensions_) e->setup(ctx, sizes_, ring_.size());
}

GpuStage::~GpuStage() { ring_.wait_idle(); }

Intrinsics GpuStage::working_intrinsics(int input_width, int input_height) const {
  Intrinsics k = camera_;
  // The configured intrinsics belong to the camera's own size; a source at another size is the same camera
  // scaled (pixel-centre convention), then the working resize follows the resample convention.
  if (k.width > 0 && k.height > 0 && (k.width != input_width || k.height != input_height))
    k = k.scaled(input_width, input_height);
  const double sx = double(input_width) / shape_.width, sy = double(input_height) / shape_.height;
  k.fx /= sx, k.cx /= sx, k.fy /= sy, k.cy /= sy;
  k.width = shape_.width, k.height = shape_.height;
  return k;
}

bool GpuStage::ensure_input(uint32_t slot, size_t bytes, int width, int height) {
  SlotBuffers& s = slots_[slot];
  const size_t need = round4(bytes);
  if (s.input_bytes < need) {
    // Rare: the first frame, or a larger image than any before. The slot's last use has finished.
    s.input = gpu::Buffer(ctx_, need, gpu::MemoryUse::Device);
    s.staging = s.input.mapped() ? gpu::Buffer() : gpu::Buffer(ctx_, need, gpu::MemoryUse::Upload);
    s.input_bytes = need;
  }
  const size_t pixels = size_t(width) * size_t(height);
  const bool resize = width != shape_.width || height != shape_.height;
  if (resize && full_pixels_ < pixels) {
    ring_.wait_idle();  // the scratch is shared by the slots
    full_ = gpu::Buffer(ctx_, pixels * sizeof(float));
    full_tmp_ = gpu::Buffer(ctx_, pixels * sizeof(float));
    full_smooth_ = gpu::Buffer(ctx_, pixels * sizeof(float));
    full_pixels_ = pixels;
  }
  if (resize && (resize_for_width_ != width || resize_for_height_ != height)) {
    const double shrink = std::max(double(width) / shape_.width, double(height) / shape_.height);
    resize_taps_ = shrink > 1.0 ? std::make_unique<vision::GaussianTaps>(ctx_, resize_sigma(shrink)) : nullptr;
    resize_for_width_ = width, resize_for_height_ = height;
    spdlog::debug("gpu stage: input {}x{} resized to {}x{}", width, height, shape_.width, shape_.height);
  }
  return true;
}

std::expected<void, std::string> GpuStage::process(const Frame& frame, GpuOutput& out, const robot::RobotState* robot) {
  if (frame.width <= 0 || frame.height <= 0 || frame.pixels.size() < frame.bytes() ||
      frame.row_bytes < frame.width * vision::bytes_per_pixel(frame.format))
    return std::unexpected(fmt::format("frame {}: {}x{} with {} bytes per row is not a valid image", frame.stamp.id,
                                       frame.width, frame.height, frame.row_bytes));
  auto begun = ring_.begin();
  if (!begun) return std::unexpected(begun.error().what);
  gpu::FrameSlot& slot = **begun;
  try {
    ensure_input(slot.index(), frame.bytes(), frame.width, frame.height);
  } catch (const std::exception& e) {
    return std::unexpected(fmt::format("frame {}: cannot allocate GPU buffers for {}x{}: {}", frame.stamp.id,
                                       frame.width, frame.height, e.what()));
  }
  SlotBuffers& sb = slots_[slot.index()];
  gpu::CommandList& cmd = slot.cmd();
  const int w = frame.width, h = frame.height;
  const bool resize = w != shape_.width || h != shape_.height;
  Pyramid& pyr = pyramids_[current_];

  if (sb.input.mapped()) {
    std::memcpy(sb.input.mapped(), frame.pixels.data(), frame.bytes());
  } else {
    std::memcpy(sb.staging.mapped(), frame.pixels.data(), frame.bytes());
    cmd.copy(sb.staging, sb.input, round4(frame.bytes()));
    // input written by the copy, read by the convert shader
    cmd.barrier(Hazard::TransferToCompute);
  }
  const gpu::Buffer& grey = resize ? full_ : pyr.levels[0];
  ops_.to_float(cmd, frame.format, sb.input, frame.row_bytes, grey, w, h);
  cmd.mark("convert");

  if (resize) {
    const float sx = float(double(w) / shape_.width), sy = float(double(h) / shape_.height);
    const gpu::Buffer* src = &full_;
    if (resize_taps_) {
      // full_ written by convert, read by the blur
      cmd.barrier(Hazard::ComputeToCompute);
      ops_.gaussian(cmd, *resize_taps_, full_, full_tmp_, full_smooth_, w, h);
      src = &full_smooth_;
    }
    // the resample reads what convert or the blur wrote
    cmd.barrier(Hazard::ComputeToCompute);
    ops_.resample(cmd, Interp::Bicubic, *src, w, h, pyr.levels[0], shape_.width, shape_.height, sx, sy);
    cmd.mark("resize");
  }

  for (size_t k = 1; k < sizes_.size(); ++k) {
    const LevelSize& a = sizes_[k - 1];
    const LevelSize& b = sizes_[k];
    // level k-1 written by the previous step, read by the blur
    cmd.barrier(Hazard::ComputeToCompute);
    ops_.gaussian(cmd, *level_taps_[k - 1], pyr.levels[k - 1], tmp_, smooth_, a.width, a.height);
    // smooth_ written by the blur, read by the resample
    cmd.barrier(Hazard::ComputeToCompute);
    const float s = float(1.0 / shape_.zoom);
    ops_.resample(cmd, Interp::Bicubic, smooth_, a.width, a.height, pyr.levels[k], b.width, b.height, s, s);
  }
  if (sizes_.size() > 1) cmd.mark("pyramid");

  const Intrinsics intrinsics = working_intrinsics(w, h);
  GpuFrame gf{frame.stamp, slot.index(), &pyr, have_previous_ ? &pyramids_[1 - current_] : nullptr, &frame, &intrinsics,
              robot};
  if (!extensions_.empty()) {
    // the pyramid written above, read by the extensions' shaders
    cmd.barrier(Hazard::ComputeToCompute);
    for (auto& e : extensions_) e->record(cmd, gf);
  }
  if (auto r = ring_.submit(slot); !r) return std::unexpected(r.error().what);
  // A frame is far under a second even on lavapipe; 10 s means the device is gone, not busy (a CPU
  // driver on a loaded machine can take seconds for the first frame). The motor thread has stopped
  // the robot long before: its commands went stale.
  if (auto r = ring_.wait(slot, 10'000'000'000); !r) return std::unexpected(fmt::format("GPU stalled: {}", r.error().what));

  out.stamp = frame.stamp;
  out.width = shape_.width;
  out.height = shape_.height;
  out.intrinsics = intrinsics;
  out.dropped_before = frame.dropped_before;
  if (frame.depth_m.empty()) {
    if (!out.sensor_depth_m.empty()) out.sensor_depth_m = ImageF();
  } else {
    out.sensor_depth_m = frame.depth_m;
  }
  out.sensor_depth_t_ns = frame.depth_t_ns;
  out.gpu_stages.assign(slot.timings().begin(), slot.timings().end());
  out.gpu_ms = 0.0;
  for (const auto& t : out.gpu_stages) out.gpu_ms += t.gpu_ms;
  for (auto& e : extensions_) e->collect(gf, out);

  current_ = 1 - current_;
  have_previous_ = true;
  return {};
}

std::vector<ImageF> GpuStage::download_pyramid() const {
  const Pyramid& p = pyramids_[1 - current_];  // the last processed frame
  std::vector<ImageF> out;
  for (size_t k = 0; k < p.levels.size(); ++k) {
    ImageF img(p.sizes[k].width, p.sizes[k].height);
    gpu::download(ctx_, p.levels[k], img.data(), img.bytes());
    out.push_back(std::move(img));
  }
  return out;
}

std::vector<ImageF> reference_pyramid(const Frame& frame, const PyramidShape& shape) {
  using namespace vision::ref;
  ImageF grey = u8_to_float(std::span<const uint8_t>(frame.pixels.data(), frame.bytes()), frame.width, frame.height,
                            frame.row_bytes, frame.format);
  if (frame.width != shape.width || frame.height != shape.height) {
    const double sx = double(frame.width) / shape.width, sy = double(frame.height) / shape.height;
    const double shrink = std::max(sx, sy);
    if (shrink > 1.0) grey = gaussian(grey, resize_sigma(shrink));
    grey = resample(grey, shape.width, shape.height, float(sx), float(sy), 1.0, Interp::Bicubic);
  }
  std::vector<ImageF> levels{grey};
  for (int k = 1; k < shape.levels; ++k) levels.push_back(zoom_out(levels.back(), shape.zoom));
  return levels;
}

}  // namespace mrnav::daemon
