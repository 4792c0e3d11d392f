#include "mrnav/pipeline/gpu_stage.hpp"

#include <algorithm>
#include <cstring>
#include <string_view>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include "mrnav/core/error.hpp"

namespace mrnav::pipeline {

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
  built_levels_ = extensions_.empty() ? sizes_.size() : 1;
  for (const auto& e : extensions_) built_levels_ = std::max(built_levels_, size_t(std::max(e->pyramid_levels(), 1)));
  built_levels_ = std::min(built_levels_, sizes_.size());
  mark_owner_.assign(extensions_.size() + 1, 0);
  collected_.assign(extensions_.size(), 0);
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
  const size_t need = gpu::round4(bytes);
  if (s.input_bytes < need) {
    // Rare: the first frame, or a larger image than any before. The slot's last use has finished.
    s.input = gpu::StagedBuffer(ctx_, need, gpu::MemoryUse::Upload);
    s.input_bytes = need;
  }
  const size_t pixels = size_t(width) * size_t(height);
  const bool resize = width != shape_.width || height != shape_.height;
  if (resize && full_pixels_ < pixels) {
    ring_.wait_idle();  // the scratch is shared by the slots
    full_ = gpu::Buffer(ctx_, pixels * sizeof(float));
    full_pixels_ = pixels;
  }
  if (resize && (resize_for_width_ != width || resize_for_height_ != height)) {
    // Decimating steps, then one resize (vision::Downsize): no blur at the input's full size.
    ring_.wait_idle();  // the scratch is shared by the slots
    downsize_ = std::make_unique<vision::Downsize>(ctx_, width, height, shape_.width, shape_.height);
    resize_for_width_ = width, resize_for_height_ = height;
    spdlog::debug("gpu stage: input {}x{} resized to {}x{} ({} and {} decimating steps)", width, height, shape_.width,
                  shape_.height, downsize_->steps_x(), downsize_->steps_y());
  }
  return true;
}

Expected<> GpuStage::process(const Frame& frame, GpuOutput& out, const robot::RobotState* robot) {
  if (frame.width <= 0 || frame.height <= 0 || frame.pixels.size() < frame.bytes() ||
      frame.row_bytes < frame.width * vision::bytes_per_pixel(frame.format))
    return fail("frame {}: {}x{} with {} bytes per row is not a valid image", frame.stamp.id, frame.width, frame.height,
                frame.row_bytes);
  StageTimes& host = out.host_stages;
  host.clear();
  host.set_enabled(timing_);
  const int64_t t_record = host.begin();  // "record": the slot's begin, the buffers and the commands
  auto begun = ring_.begin();
  if (!begun) return std::unexpected(begun.error());
  gpu::FrameSlot& slot = **begun;
  try {
    ensure_input(slot.index(), frame.bytes(), frame.width, frame.height);
  } catch (const std::exception& e) {
    return fail("frame {}: cannot allocate GPU buffers for {}x{}: {}", frame.stamp.id, frame.width, frame.height,
                e.what());
  }
  SlotBuffers& sb = slots_[slot.index()];
  gpu::CommandList& cmd = slot.cmd();
  const int w = frame.width, h = frame.height;
  const bool resize = w != shape_.width || h != shape_.height;
  Pyramid& pyr = pyramids_[current_];

  const int64_t t_upload = host.begin();
  std::memcpy(sb.input.host(), frame.pixels.data(), frame.bytes());
  const double upload_ms = host.end("upload", t_upload);
  gpu::StagedBuffer::record_uploads(cmd, {{&sb.input, gpu::round4(frame.bytes())}});
  const gpu::Buffer& grey = resize ? full_ : pyr.levels[0];
  ops_.to_float(cmd, frame.format, sb.input.device(), frame.row_bytes, grey, w, h);
  cmd.mark("convert");

  if (resize) {
    downsize_->record(cmd, ops_, full_, pyr.levels[0]);  // its first barrier orders convert's writes
    cmd.mark("resize");
  }

  for (size_t k = 1; k < built_levels_; ++k) {
    const LevelSize& a = sizes_[k - 1];
    const LevelSize& b = sizes_[k];
    // level k-1 written by the previous step, read by the blur
    cmd.barrier(Hazard::ComputeToCompute);
    ops_.zoom_out(cmd, *level_taps_[k - 1], pyr.levels[k - 1], tmp_, smooth_, pyr.levels[k], a.width, a.height,
                  b.width, b.height, shape_.zoom);
  }
  if (built_levels_ > 1) cmd.mark("pyramid");

  const Intrinsics intrinsics = working_intrinsics(w, h);
  GpuFrame gf{frame.stamp, slot.index(), &pyr, have_previous_ ? &pyramids_[1 - current_] : nullptr, &frame, &intrinsics,
              robot};
  if (!extensions_.empty()) {
    // the pyramid written above, read by the extensions' shaders
    cmd.barrier(Hazard::ComputeToCompute);
    for (size_t i = 0; i < extensions_.size(); ++i) {
      mark_owner_[i] = cmd.marks();
      extensions_[i]->record(cmd, gf);
    }
  }
  mark_owner_[extensions_.size()] = cmd.marks();
  if (timing_) host.add("record", ns_to_ms(monotonic_ns() - t_record) - upload_ms);
  if (auto r = ring_.submit(slot); !r) return std::unexpected(r.error());
  // A frame is far under a second even on lavapipe; 10 s (the default stall limit) means the device is
  // gone, not busy (a CPU driver on a loaded machine can take seconds for the first frame). The motor
  // thread has stopped the robot long before: its commands went stale.
  if (auto r = ring_.wait(slot, stall_limit_ns_); !r) return fail("GPU stalled: {}", r.error().what);

  const int64_t t_collect = host.begin();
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
  out.gpu_dispatches.assign(slot.dispatch_timings().begin(), slot.dispatch_timings().end());
  out.gpu_ms = 0.0;
  for (const auto& t : out.gpu_stages) out.gpu_ms += t.gpu_ms;
  // Extensions may run more GPU work in collect() and append its stage times: that time is the GPU's,
  // not the host's, so it is taken out of "collect" as the parts are.
  double not_host_ms = 0.0;
  for (size_t i = 0; i < extensions_.size(); ++i) {
    GpuExtension& e = *extensions_[i];
    StageTimes& parts = e.parts();
    parts.clear();
    parts.set_enabled(timing_);
    const size_t before = out.gpu_stages.size();
    e.collect(gf, out);
    for (size_t j = before; j < out.gpu_stages.size(); ++j) not_host_ms += out.gpu_stages[j].gpu_ms;
    collected_[i] = out.gpu_stages.size() - before;
    for (const CpuTime& p : parts.items()) host.add(p.name, p.cpu_ms);
    not_host_ms += parts.total();
  }
  if (timing_) host.add("collect", std::max(0.0, ns_to_ms(monotonic_ns() - t_collect) - not_host_ms));
  out.gpu_ms = 0.0;
  for (const auto& st : out.gpu_stages) out.gpu_ms += st.gpu_ms;
  qualify_stage_names(out.gpu_stages);

  current_ = 1 - current_;
  have_previous_ = true;
  return {};
}

void GpuStage::qualify_stage_names(std::vector<gpu::StageTime>& stages) {
  // Owner of each entry: the GPU stage's own marks, then each extension's marks from its record(), then
  // in order the entries each extension appended in collect(). A name already used earlier in the frame
  // becomes "<extension> <name>" (e.g. TV-L1's own "pyramid" after the GPU stage's).
  const size_t n_ext = extensions_.size();
  const size_t recorded = std::min<size_t>(mark_owner_[n_ext], stages.size());
  auto owner_of = [&](size_t j) -> const GpuExtension* {
    if (j < recorded) {
      for (size_t i = 0; i < n_ext; ++i)
        if (j >= mark_owner_[i] && j < mark_owner_[i + 1]) return extensions_[i].get();
      return nullptr;  // the GPU stage's own
    }
    size_t end = recorded;
    for (size_t i = 0; i < n_ext; ++i) {
      end += collected_[i];
      if (j < end) return extensions_[i].get();
    }
    return nullptr;
  };
  for (size_t j = 1; j < stages.size(); ++j) {
    bool seen = false;
    for (size_t k = 0; k < j && !seen; ++k) seen = std::string_view(stages[k].name) == stages[j].name;
    if (!seen) continue;
    const GpuExtension* owner = owner_of(j);
    if (!owner) continue;
    auto it = std::find_if(qualified_.begin(), qualified_.end(),
                           [&](const QualifiedName& q) { return q.owner == owner && q.mark == stages[j].name; });
    if (it == qualified_.end()) {
      qualified_.push_back({owner, stages[j].name, fmt::format("{} {}", owner->name(), stages[j].name)});
      it = qualified_.end() - 1;
    }
    stages[j].name = it->name.c_str();
  }
}

void GpuStage::set_timing(bool on) {
  timing_ = on;
  ctx_.set_timing(on);
  ring_.set_trace(on && trace_);
}

void GpuStage::set_trace(bool on) {
  trace_ = on;
  ring_.set_trace(timing_ && trace_);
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
  if (frame.width != shape.width || frame.height != shape.height)
    grey = vision::ref_downsize(grey, shape.width, shape.height);
  std::vector<ImageF> levels{grey};
  for (int k = 1; k < shape.levels; ++k) levels.push_back(zoom_out(levels.back(), shape.zoom));
  return levels;
}

}  // namespace mrnav::pipeline
