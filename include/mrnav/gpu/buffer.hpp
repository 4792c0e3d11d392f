#pragma once
// Buffers and images. Allocated at setup, never per frame. A Buffer borrows its Context.
#include <cstring>
#include <memory>
#include <mutex>
#include <span>
#include <vector>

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

  // The whole buffer as a storage texel buffer of `format` (GLSL imageBuffer), for kernels that bind it
  // so (KernelDesc::texel). Made the first time a format is asked for and kept while the buffer lives;
  // the first such dispatch of a buffer is usually recorded at setup or in the first frame.
  vk::BufferView texel_view(vk::Format format) const;

 private:
  struct TexelViews {
    std::mutex mutex;
    std::vector<std::pair<vk::Format, vk::raii::BufferView>> views;
  };
  // Declared in creation order: memory is bound to the buffer, so the buffer dies first; views last.
  vk::raii::DeviceMemory memory_{nullptr};
  vk::raii::Buffer buffer_{nullptr};
  vk::DeviceSize bytes_ = 0;
  void* mapped_ = nullptr;
  const Context* ctx_ = nullptr;
  std::unique_ptr<TexelViews> texel_views_;
};

// Bytes per texel of the texel-buffer formats kernels use (R32 float/uint/int, RG32 and RGBA32 float).
vk::DeviceSize texel_bytes(vk::Format format);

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
