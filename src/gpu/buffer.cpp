#include "mrnav/gpu/buffer.hpp"

#include <cstring>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"
#include "mrnav/gpu/commands.hpp"

namespace mrnav::gpu {

Buffer::Buffer(const Context& ctx, vk::DeviceSize bytes, MemoryUse use) : bytes_(bytes) {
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
  if (mapped_ && ctx.poison_buffers()) std::memset(mapped_, 0xff, bytes);
  for (size_t i = 0; i < kTexelFormatCount; ++i) {
    const TexelFormat& t = kTexelFormats[i];
    if (!ctx.has_storage_texel_format(t.format) || bytes < t.bytes || bytes / t.bytes > ctx.limits().maxTexelBufferElements)
      continue;
    views_[i] = vk::raii::BufferView(ctx.device(), {.buffer = *buffer_, .format = t.format, .offset = 0,
                                                    .range = bytes - bytes % t.bytes});
  }
}

vk::BufferView Buffer::texel_view(vk::Format format) const {
  for (size_t i = 0; i < kTexelFormatCount; ++i)
    if (kTexelFormats[i].format == format) {
      if (!*views_[i])
        throw Error(fmt::format("gpu::Buffer: no {} view of a {}-byte buffer (unsupported by the device, under one "
                                "texel, or over its texel limit)",
                                vk::to_string(format), bytes_));
      return *views_[i];
    }
  throw Error(fmt::format("gpu::Buffer: texel buffers of {} are not supported", vk::to_string(format)));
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
