#include "mrnav/gpu/commands.hpp"

#include <array>
#include <cassert>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"

namespace mrnav::gpu {

CommandList::CommandList(const Context& ctx, vk::CommandBuffer cmd, vk::DescriptorPool fallback_pool, TimestampLog* log)
    : ctx_(&ctx), cmd_(cmd), pool_(fallback_pool), log_(log) {}

Groups CommandList::cover(const Kernel& kernel, uint32_t width, uint32_t height, uint32_t depth) {
  const auto& l = kernel.local_size();
  auto div = [](uint32_t n, uint32_t d) { return n == 0 ? 1u : (n + d - 1) / d; };
  return {div(width, l[0]), div(height, l[1]), div(depth, l[2])};
}

void CommandList::dispatch(const Kernel& kernel, std::initializer_list<BufferRef> buffers, Groups groups,
                           const void* push, uint32_t push_bytes) {
  ++dispatches_;
  if (plan_) {
    plan_->note(kernel);
    return;
  }
  bind(kernel, buffers, push, push_bytes);
  cmd_.dispatch(groups.x, groups.y, groups.z, *ctx_->device().getDispatcher());
  trace(kernel.name());
}

void CommandList::dispatch_indirect(const Kernel& kernel, std::initializer_list<BufferRef> buffers, const Buffer& args,
                                    vk::DeviceSize offset, const void* push, uint32_t push_bytes) {
  assert(offset % 4 == 0 && offset + 12 <= args.bytes() && "indirect arguments: three aligned uint32 in the buffer");
  ++dispatches_;
  if (plan_) {
    plan_->note(kernel);
    return;
  }
  bind(kernel, buffers, push, push_bytes);
  cmd_.dispatchIndirect(args.handle(), offset, *ctx_->device().getDispatcher());
  trace(kernel.name());
}

void CommandList::bind(const Kernel& kernel, std::initializer_list<BufferRef> buffers, const void* push,
                       uint32_t push_bytes) {
  assert(buffers.size() == kernel.buffers() && "buffer count must match the kernel's layout");
  assert(push_bytes == kernel.push_bytes() && "push-constant size must match the kernel's layout");
  if (!kernel.built())
    throw Error(fmt::format("kernel {}: dispatched but never built (its owner's KernelPlan left it out)", kernel.name()));
  constexpr size_t kMaxBuffers = 16;
  std::array<vk::DescriptorBufferInfo, kMaxBuffers> infos{};
  std::array<vk::BufferView, kMaxBuffers> views{};
  std::array<vk::WriteDescriptorSet, kMaxBuffers> writes{};
  uint32_t n = 0;
  for (const BufferRef& b : buffers) {
    const vk::Format f = kernel.texel_format(n);
    if (f == vk::Format::eUndefined) {
      infos[n] = vk::DescriptorBufferInfo{.buffer = b.buffer->handle(), .offset = b.offset, .range = b.range};
      writes[n] = vk::WriteDescriptorSet{.dstBinding = n, .descriptorCount = 1,
                                         .descriptorType = vk::DescriptorType::eStorageBuffer, .pBufferInfo = &infos[n]};
    } else {
      if (b.offset != 0 || b.range != VK_WHOLE_SIZE)
        throw Error(fmt::format("kernel {}: binding {} is a texel buffer and takes a whole buffer", kernel.name(), n));
      views[n] = b.buffer->texel_view(f);
      writes[n] = vk::WriteDescriptorSet{.dstBinding = n, .descriptorCount = 1,
                                         .descriptorType = vk::DescriptorType::eStorageTexelBuffer,
                                         .pTexelBufferView = &views[n]};
    }
    ++n;
  }
  const auto* d = ctx_->device().getDispatcher();
  cmd_.bindPipeline(vk::PipelineBindPoint::eCompute, kernel.pipeline(), *d);
  if (n > 0) {
    if (ctx_->has_push_descriptors()) {
      cmd_.pushDescriptorSetKHR(vk::PipelineBindPoint::eCompute, kernel.layout(), 0, n, writes.data(), *d);
    } else {
      // Fallback: a set from this list's pool (reset with the frame slot), written and bound.
      vk::DescriptorSetLayout layout = kernel.set_layout();
      vk::DescriptorSetAllocateInfo ai{.descriptorPool = pool_, .descriptorSetCount = 1, .pSetLayouts = &layout};
      VkDescriptorSet set = VK_NULL_HANDLE;
      const VkResult r = d->vkAllocateDescriptorSets(static_cast<VkDevice>(*ctx_->device()),
                                                     reinterpret_cast<const VkDescriptorSetAllocateInfo*>(&ai), &set);
      if (r != VK_SUCCESS) {
        // The frame's descriptor budget is fixed at FrameRing creation; running out is a programming error.
        throw Error(fmt::format("kernel {}: descriptor pool exhausted ({})", kernel.name(),
                                vk::to_string(static_cast<vk::Result>(r))));
      }
      for (uint32_t i = 0; i < n; ++i) writes[i].dstSet = set;
      d->vkUpdateDescriptorSets(static_cast<VkDevice>(*ctx_->device()), n,
                                reinterpret_cast<const VkWriteDescriptorSet*>(writes.data()), 0, nullptr);
      vk::DescriptorSet s(set);
      cmd_.bindDescriptorSets(vk::PipelineBindPoint::eCompute, kernel.layout(), 0, 1, &s, 0, nullptr, *d);
    }
  }
  if (push_bytes > 0)
    cmd_.pushConstants(kernel.layout(), vk::ShaderStageFlagBits::eCompute, 0, push_bytes, push, *d);
}

void CommandList::barrier(Hazard hazard) {
  if (plan_) return;
  using S = vk::PipelineStageFlagBits;
  using A = vk::AccessFlagBits;
  vk::PipelineStageFlags src{}, dst{};
  vk::AccessFlags sa{}, da{};
  switch (hazard) {
    case Hazard::ComputeToCompute:
      src = S::eComputeShader, dst = S::eComputeShader, sa = A::eShaderWrite, da = A::eShaderRead | A::eShaderWrite;
      break;
    case Hazard::TransferToCompute:
      src = S::eTransfer, dst = S::eComputeShader, sa = A::eTransferWrite, da = A::eShaderRead | A::eShaderWrite;
      break;
    case Hazard::ComputeToTransfer:
      src = S::eComputeShader, dst = S::eTransfer, sa = A::eShaderWrite, da = A::eTransferRead | A::eTransferWrite;
      break;
    case Hazard::TransferToTransfer:
      src = S::eTransfer, dst = S::eTransfer, sa = A::eTransferWrite, da = A::eTransferRead | A::eTransferWrite;
      break;
    case Hazard::ComputeToHost:
      src = S::eComputeShader, dst = S::eHost, sa = A::eShaderWrite, da = A::eHostRead;
      break;
    case Hazard::TransferToHost:
      src = S::eTransfer, dst = S::eHost, sa = A::eTransferWrite, da = A::eHostRead;
      break;
    case Hazard::ComputeToIndirect:
      src = S::eComputeShader, dst = S::eDrawIndirect | S::eComputeShader, sa = A::eShaderWrite,
      da = A::eIndirectCommandRead | A::eShaderRead | A::eShaderWrite;
      break;
  }
  vk::MemoryBarrier b{.srcAccessMask = sa, .dstAccessMask = da};
  cmd_.pipelineBarrier(src, dst, {}, 1, &b, 0, nullptr, 0, nullptr, *ctx_->device().getDispatcher());
}

void CommandList::copy(const Buffer& src, const Buffer& dst, vk::DeviceSize bytes, vk::DeviceSize src_offset,
                       vk::DeviceSize dst_offset) {
  if (plan_) return;
  vk::BufferCopy region{.srcOffset = src_offset, .dstOffset = dst_offset, .size = bytes};
  cmd_.copyBuffer(src.handle(), dst.handle(), 1, &region, *ctx_->device().getDispatcher());
  trace("copy");
}

void CommandList::fill(const Buffer& dst, uint32_t word) {
  if (plan_) return;
  cmd_.fillBuffer(dst.handle(), 0, VK_WHOLE_SIZE, word, *ctx_->device().getDispatcher());
  trace("fill");
}

void CommandList::to_general(const Image2D& image) {
  if (plan_) return;
  vk::ImageMemoryBarrier b{.srcAccessMask = {},
                           .dstAccessMask = vk::AccessFlagBits::eShaderRead | vk::AccessFlagBits::eShaderWrite |
                                            vk::AccessFlagBits::eTransferRead | vk::AccessFlagBits::eTransferWrite,
                           .oldLayout = vk::ImageLayout::eUndefined,
                           .newLayout = vk::ImageLayout::eGeneral,
                           .srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
                           .dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED,
                           .image = image.handle(),
                           .subresourceRange = {vk::ImageAspectFlagBits::eColor, 0, 1, 0, 1}};
  cmd_.pipelineBarrier(vk::PipelineStageFlagBits::eTopOfPipe,
                       vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eTransfer, {}, 0, nullptr,
                       0, nullptr, 1, &b, *ctx_->device().getDispatcher());
}

void CommandList::copy(const Buffer& src, const Image2D& dst) {
  if (plan_) return;
  vk::BufferImageCopy region{.bufferOffset = 0, .bufferRowLength = 0, .bufferImageHeight = 0,
                             .imageSubresource = {vk::ImageAspectFlagBits::eColor, 0, 0, 1},
                             .imageOffset = {0, 0, 0}, .imageExtent = {dst.width(), dst.height(), 1}};
  cmd_.copyBufferToImage(src.handle(), dst.handle(), vk::ImageLayout::eGeneral, 1, &region,
                         *ctx_->device().getDispatcher());
  trace("copy");
}

void CommandList::copy(const Image2D& src, const Buffer& dst) {
  if (plan_) return;
  vk::BufferImageCopy region{.bufferOffset = 0, .bufferRowLength = 0, .bufferImageHeight = 0,
                             .imageSubresource = {vk::ImageAspectFlagBits::eColor, 0, 0, 1},
                             .imageOffset = {0, 0, 0}, .imageExtent = {src.width(), src.height(), 1}};
  cmd_.copyImageToBuffer(src.handle(), vk::ImageLayout::eGeneral, dst.handle(), 1, &region,
                         *ctx_->device().getDispatcher());
  trace("copy");
}

void CommandList::begin_timing() {
  if (!log_ || !log_->pool || !ctx_->timing()) return;
  cmd_.writeTimestamp(vk::PipelineStageFlagBits::eBottomOfPipe, log_->pool, 0, *ctx_->device().getDispatcher());
  log_->used = 1;
}

void CommandList::mark(const char* name) { write_mark(name, false); }

void CommandList::write_mark(const char* name, bool traced) {
  if (!log_ || !log_->pool || log_->used == 0 || log_->used >= log_->capacity) return;
  cmd_.writeTimestamp(vk::PipelineStageFlagBits::eBottomOfPipe, log_->pool, log_->used, *ctx_->device().getDispatcher());
  log_->names.push_back(name);
  log_->traced.push_back(traced ? 1 : 0);
  ++log_->used;
}

void read_timestamps(const Context& ctx, TimestampLog& log, std::vector<StageTime>& stages,
                     std::vector<StageTime>* dispatches) {
  stages.clear();
  if (dispatches) dispatches->clear();
  if (!log.pool || log.used < 2) return;
  const uint32_t n = log.used;
  log.ticks.resize(n);  // reserved to capacity >= used: no allocation
  const auto* d = ctx.device().getDispatcher();
  const VkResult r = d->vkGetQueryPoolResults(static_cast<VkDevice>(*ctx.device()), static_cast<VkQueryPool>(log.pool),
                                              0, n, n * sizeof(uint64_t), log.ticks.data(), sizeof(uint64_t),
                                              VK_QUERY_RESULT_64_BIT);
  if (r != VK_SUCCESS) return;
  const double ms_per_tick = ctx.timestamp_period_ns() * 1e-6;
  // A stage is the time from the previous stage mark to its own: the dispatches traced in between are
  // its parts, reported once the stage closes.
  double stage_ms = 0.0;
  size_t open = dispatches ? dispatches->size() : 0;
  for (uint32_t i = 1; i < n; ++i) {
    const double ms = static_cast<double>(log.ticks[i] - log.ticks[i - 1]) * ms_per_tick;
    stage_ms += ms;
    if (log.traced[i - 1]) {
      if (dispatches) dispatches->push_back({log.names[i - 1], ms});
      continue;
    }
    stages.push_back({log.names[i - 1], stage_ms});
    stage_ms = 0.0;
    if (dispatches) open = dispatches->size();
  }
  if (dispatches) dispatches->resize(open);
}

}  // namespace mrnav::gpu
