#pragma once
// Buffers and images. Allocated at setup, never per frame. A Buffer borrows its Context.
#include <array>
#include <cstring>
#include <span>

#include "mrnav/gpu/context.hpp"

namespace mrnav::gpu {

enum class MemoryUse {
  Device,    // read and written by shaders; mapped too when the device has unified memory
  Upload,    // host-visible staging, written by the CPU, read by transfers
  Readback,  // host-visible (cached where possible), written by transfers, read by the CPU
};

class Buffer {
 public:
  Buffer() = default;
  Buffer(const Context& ctx, vk::DeviceSize bytes, MemoryUse use = MemoryUse::Device);
  Buffer(Buffer&&) noexcept = default;
  Buffer& operator=(Buffer&&) noexcept = default;

  vk::Buffer handle() const { return *buffer_; }
  vk::DeviceSize bytes() const { return bytes_; }
  bool valid() const { return bytes_ > 0; }
  // Non-null when the CPU may read and write it directly (host-visible, coherent).
  void* mapped() const { return mapped_; }

  template <class T>
  std::span<T> view() const {
    return {static_cast<T*>(mapped_), static_cast<size_t>(bytes_ / sizeof(T))};
  }

  // The whole buffer as a storage texel buffer of `format` (GLSL imageBuffer), for kernels whose shader
  // binds it so (Kernel::texel_format). Made with the buffer for every kTexelFormats entry the device
  // supports, the buffer holds at least one texel of and the device's texel limit allows; any other
  // request throws.
  vk::BufferView texel_view(vk::Format format) const;

 private:
  // Declared in creation order: memory is bound to the buffer and views view it, so views die first,
  // then the buffer, then the memory.
  vk::raii::DeviceMemory memory_{nullptr};
  vk::raii::Buffer buffer_{nullptr};
  vk::DeviceSize bytes_ = 0;
  void* mapped_ = nullptr;
  std::array<vk::raii::BufferView, kTexelFormatCount> views_{nullptr, nullptr, nullptr, nullptr, nullptr};
};

// Setup-time transfers between CPU memory and any Buffer (direct when mapped, else through a staging
// buffer and a one-shot submit). Not for the frame path: record CommandList::copy into staging instead.
void upload(Context& ctx, Buffer& dst, const void* src, size_t bytes, size_t dst_offset = 0);
void download(Context& ctx, const Buffer& src, void* dst, size_t bytes, size_t src_offset = 0);

template <class T>
void upload(Context& ctx, Buffer& dst, std::span<const T> src) {
  upload(ctx, dst, src.data(), src.size_bytes());
}
template <class T>
void download(Context& ctx, const Buffer& src, std::span<T> dst) {
  download(ctx, src, dst.data(), dst.size_bytes());
}

// A 2D storage image in GENERAL layout (e.g. R32Sfloat), with buffer copies in and out.
class Image2D {
 public:
  Image2D() = default;
  Image2D(Context& ctx, uint32_t width, uint32_t height, vk::Format format);
  vk::Image handle() const { return *image_; }
  vk::ImageView view() const { return *view_; }
  uint32_t width() const { return width_; }
  uint32_t height() const { return height_; }
  vk::Format format() const { return format_; }

 private:
  vk::raii::DeviceMemory memory_{nullptr};
  vk::raii::Image image_{nullptr};
  vk::raii::ImageView view_{nullptr};
  uint32_t width_ = 0;
  uint32_t height_ = 0;
  vk::Format format_ = vk::Format::eUndefined;
};

}  // namespace mrnav::gpu
