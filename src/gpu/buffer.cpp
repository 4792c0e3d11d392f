#include "mrnav/gpu/buffer.hpp"

#include <fmt/core.h>

#include "mrnav/core/error.hpp"
#include "mrnav/gpu/commands.hpp"

namespace mrnav::gpu {

Buffer::Buffer(const Context& ctx, vk::DeviceSize bytes, MemoryUse use)
    : bytes_(bytes), ctx_(&ctx), texel_views_(std::make_unique<TexelViews>()) {
  if (bytes == 0) throw Error("gpu::Buffer: zero-sized buffer");
  using U = vk::BufferUsageFlagBits;
  using M = vk::MemoryPropertyFlagBits;
  // Indirect too: any buffer may hold dispatch arguments written by a shader (CommandList::dispatch_indirect).
  // Storage texel too: a kernel may read and write it as an imageBuffer (texel_view).
  vk::BufferUsageFlags usage =
      U::eStorageBuffer | U::eStorageTexelBuffer | U::eTransferSrc | U::eTransferDst | U::eIndirectBuffer;
  buffer_ = vk::raii::Buffer(ctx.device(), {.size = bytes, .usage = usage, .sharingMode = vk::SharingMode::eExclusive});
  const auto req = buffer_.getMemoryRequirements();
  uint32_t type = 0;
  bool map = false;
  switch (use) {
    case MemoryUse::Device:
      if (ctx.unified_memory()) {
        type = ctx.memory_type(req.memoryTypeBits, M::eDeviceLocal | M::eHostVisible | M::eHostCoherent);
        map = true;
      } else {
        type = ctx.memory_type(req.memoryTypeBits, M::eDeviceLocal);
      }
      break;
    case MemoryUse::Upload:
      type = ctx.memory_type(req.memoryTypeBits, M::eHostVisible | M::eHostCoherent);
      map = true;
      break;
    case MemoryUse::Readback:
      type = ctx.memory_type(req.memoryTypeBits, M::eHostVisible | M::eHostCoherent, M::eHostCached);
      map = true;
      break;
  }
  memory_ = vk::raii::DeviceMemory(ctx.device(), {.allocationSize = req.size, .memoryTypeIndex = type});
  buffer_.bindMemory(*memory_, 0);
  if (map) mapped_ = memory_.mapMemory(0, VK_WHOLE_SIZE);
}

vk::BufferView Buffer::texel_view(vk::Format format) const {
  if (!texel_views_) throw Error("gpu::Buffer: texel view of an empty buffer");
  std::lock_guard lock(texel_views_->mutex);
  for (const auto& [f, v] : texel_views_->views)
    if (f == format) return *v;
  const vk::DeviceSize texel = texel_bytes(format);
  if (bytes_ / texel > ctx_->limits().maxTexelBufferElements)
    throw Error(fmt::format("gpu::Buffer: {} texels of {} exceed the device's {} per texel buffer", bytes_ / texel,
                            vk::to_string(format), ctx_->limits().maxTexelBufferElements));
  texel_views_->views.emplace_back(
      format, vk::raii::BufferView(ctx_->device(), {.buffer = *buffer_, .format = format, .offset = 0,
                                                    .range = bytes_ - bytes_ % texel}));
  return *texel_views_->views.back().second;
}

vk::DeviceSize texel_bytes(vk::Format format) {
  switch (format) {
    case vk::Format::eR32Sfloat:
    case vk::Format::eR32Uint:
    case vk::Format::eR32Sint: return 4;
    case vk::Format::eR32G32Sfloat: return 8;
    case vk::Format::eR32G32B32A32Sfloat: return 16;
    default: throw Error(fmt::format("gpu: texel buffers of {} are not supported", vk::to_string(format)));
  }
}

void upload(Context& ctx, Buffer& dst, const void* src, size_t bytes, size_t dst_offset) {
  if (dst_offset + bytes > dst.bytes())
    throw Error(fmt::format("gpu::upload: {} bytes at {} overflow a {}-byte buffer", bytes, dst_offset, dst.bytes()));
  if (bytes == 0) return;
  if (dst.mapped()) {
    std::memcpy(static_cast<char*>(dst.mapped()) + dst_offset, src, bytes);
    return;
  }
  Buffer staging(ctx, bytes, MemoryUse::Upload);
  std::memcpy(staging.mapped(), src, bytes);
  ctx.submit_and_wait([&](CommandList& cmd) {
    cmd.copy(staging, dst, bytes, 0, dst_offset);
    // dst written by a transfer, read by later shaders (submission order + this barrier)
    cmd.barrier(Hazard::TransferToCompute);
  });
}

void download(Context& ctx, const Buffer& src, void* dst, size_t bytes, size_t src_offset) {
  if (src_offset + bytes > src.bytes())
    throw Error(fmt::format("gpu::download: {} bytes at {} overflow a {}-byte buffer", bytes, src_offset, src.bytes()));
  if (bytes == 0) return;
  if (src.mapped()) {
    std::memcpy(dst, static_cast<const char*>(src.mapped()) + src_offset, bytes);
    return;
  }
  Buffer staging(ctx, bytes, MemoryUse::Readback);
  ctx.submit_and_wait([&](CommandList& cmd) {
    // src written by earlier shaders, read by this copy
    cmd.barrier(Hazard::ComputeToTransfer);
    cmd.copy(src, staging, bytes, src_offset, 0);
    // staging written by the copy, read by the CPU after the fence
    cmd.barrier(Hazard::TransferToHost);
  });
  std::memcpy(dst, staging.mapped(), bytes);
}

Image2D::Image2D(Context& ctx, uint32_t width, uint32_t height, vk::Format format)
    : width_(width), height_(height), format_(format) {
  using U = vk::ImageUsageFlagBits;
  image_ = vk::raii::Image(ctx.device(), {.imageType = vk::ImageType::e2D,
                                          .format = format,
                                          .extent = {width, height, 1},
                                          .mipLevels = 1,
                                          .arrayLayers = 1,
                                          .samples = vk::SampleCountFlagBits::e1,
                                          .tiling = vk::ImageTiling::eOptimal,
                                          .usage = U::eStorage | U::eTransferSrc | U::eTransferDst,
                                          .sharingMode = vk::SharingMode::eExclusive,
                                          .initialLayout = vk::ImageLayout::eUndefined});
  const auto req = image_.getMemoryRequirements();
  memory_ = vk::raii::DeviceMemory(
      ctx.device(), {.allocationSize = req.size,
                     .memoryTypeIndex = ctx.memory_type(req.memoryTypeBits, vk::MemoryPropertyFlagBits::eDeviceLocal)});
  image_.bindMemory(*memory_, 0);
  view_ = vk::raii::ImageView(ctx.device(), {.image = *image_,
                                             .viewType = vk::ImageViewType::e2D,
                                             .format = format,
                                             .subresourceRange = {vk::ImageAspectFlagBits::eColor, 0, 1, 0, 1}});
  // Move to GENERAL once; every later use (storage, transfers) works in GENERAL.
  ctx.submit_and_wait([&](CommandList& cmd) {
    // layout transition before any use of the new image
    cmd.to_general(*this);
  });
}

}  // namespace mrnav::gpu
