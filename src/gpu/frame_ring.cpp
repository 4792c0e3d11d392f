#include "mrnav/gpu/frame_ring.hpp"

#include <array>

#include <fmt/core.h>

namespace mrnav::gpu {

void FrameRing::make_queries(FrameSlot& s, uint32_t capacity) {
  if (ctx_.has_timestamps()) {
    s.queries_ = vk::raii::QueryPool(ctx_.device(), {.queryType = vk::QueryType::eTimestamp, .queryCount = capacity});
    s.log_.pool = *s.queries_;
    s.log_.capacity = capacity;
  }
  s.log_.names.reserve(capacity);
  s.log_.traced.reserve(capacity);
  s.log_.ticks.reserve(capacity);
  s.timings_.reserve(capacity);
  s.dispatch_timings_.reserve(capacity);
}

FrameRing::FrameRing(Context& ctx, uint32_t slots, uint32_t max_marks, uint32_t max_dispatches)
    : ctx_(ctx), max_marks_(max_marks), max_dispatches_(max_dispatches) {
  pool_ = vk::raii::CommandPool(ctx.device(), {.flags = vk::CommandPoolCreateFlagBits::eResetCommandBuffer,
                                               .queueFamilyIndex = ctx.queue_family()});
  vk::raii::CommandBuffers buffers(ctx.device(), {.commandPool = *pool_, .level = vk::CommandBufferLevel::ePrimary,
                                                  .commandBufferCount = slots});
  for (uint32_t i = 0; i < slots; ++i) {
    auto s = std::make_unique<FrameSlot>();
    s->index_ = i;
    s->fence_ = vk::raii::Fence(ctx.device(), vk::FenceCreateInfo{});
    make_queries(*s, max_marks + 1);
    if (!ctx.has_push_descriptors()) {
      const std::array<vk::DescriptorPoolSize, 2> sizes{
          vk::DescriptorPoolSize{.type = vk::DescriptorType::eStorageBuffer, .descriptorCount = max_dispatches * 8},
          vk::DescriptorPoolSize{.type = vk::DescriptorType::eStorageTexelBuffer, .descriptorCount = max_dispatches * 8}};
      s->descriptors_ = vk::raii::DescriptorPool(
          ctx.device(), {.maxSets = max_dispatches, .poolSizeCount = uint32_t(sizes.size()), .pPoolSizes = sizes.data()});
    }
    s->command_buffer_ = std::move(buffers[i]);
    s->cmd_.emplace(ctx, *s->command_buffer_, *s->descriptors_,
                    &s->log_);
    slots_.push_back(std::move(s));
  }
}

FrameRing::~FrameRing() { wait_idle(); }

void FrameRing::wait_idle() {
  for (auto& s : slots_)
    if (s->in_flight_) (void)wait(*s);
}

void FrameRing::set_trace(bool on) {
  if (on == trace_) return;
  wait_idle();
  // Room for the stage marks and one timestamp per dispatch, copy or fill (copies and fills are far
  // fewer than dispatches in every frame mrnav records).
  const uint32_t capacity = max_marks_ + 2 * max_dispatches_ + 1;
  for (auto& s : slots_) {
    if (on && s->log_.capacity < capacity) make_queries(*s, capacity);
    s->log_.trace = on;
  }
  trace_ = on;
}

Result<FrameSlot*> FrameRing::begin() {
  FrameSlot& s = *slots_[next_frame_ % slots_.size()];
  if (s.in_flight_) {
    if (auto r = wait(s); !r) return std::unexpected(r.error());
  }
  const auto* d = ctx_.device().getDispatcher();
  const VkDevice dev = static_cast<VkDevice>(*ctx_.device());
  if (*s.descriptors_) MRNAV_VK_CHECK(d->vkResetDescriptorPool(dev, static_cast<VkDescriptorPool>(*s.descriptors_), 0));
  MRNAV_VK_CHECK(d->vkResetCommandBuffer(static_cast<VkCommandBuffer>(*s.command_buffer_), 0));
  VkCommandBufferBeginInfo begin{.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO, .pNext = nullptr,
                                 .flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT, .pInheritanceInfo = nullptr};
  MRNAV_VK_CHECK(d->vkBeginCommandBuffer(static_cast<VkCommandBuffer>(*s.command_buffer_), &begin));
  if (s.log_.pool && ctx_.timing()) {
    d->vkCmdResetQueryPool(static_cast<VkCommandBuffer>(*s.command_buffer_), static_cast<VkQueryPool>(s.log_.pool), 0,
                           s.log_.capacity);
  }
  s.log_.names.clear();
  s.log_.traced.clear();
  s.log_.used = 0;
  s.cmd_->begin_timing();
  s.cmd_->reset_dispatches();
  s.frame_ = next_frame_++;
  return &s;
}

Result<> FrameRing::submit(FrameSlot& s) {
  // Everything the frame wrote may be read by the CPU once the fence signals.
  s.cmd_->barrier(Hazard::ComputeToHost);
  s.cmd_->barrier(Hazard::TransferToHost);
  const auto* d = ctx_.device().getDispatcher();
  MRNAV_VK_CHECK(d->vkEndCommandBuffer(static_cast<VkCommandBuffer>(*s.command_buffer_)));
  MRNAV_VK_CHECK(d->vkResetFences(static_cast<VkDevice>(*ctx_.device()), 1, reinterpret_cast<const VkFence*>(&*s.fence_)));
  vk::CommandBuffer cb = *s.command_buffer_;
  vk::SubmitInfo info{.commandBufferCount = 1, .pCommandBuffers = &cb};
  if (auto r = ctx_.submit(info, *s.fence_); !r) return r;
  s.in_flight_ = true;
  return {};
}

Result<> FrameRing::wait(FrameSlot& s, uint64_t timeout_ns) {
  if (!s.in_flight_) return {};
  const auto* d = ctx_.device().getDispatcher();
  const VkFence fence = static_cast<VkFence>(*s.fence_);
  ctx_.note_host_wait();
  const VkResult r = d->vkWaitForFences(static_cast<VkDevice>(*ctx_.device()), 1, &fence, VK_TRUE, timeout_ns);
  if (r == VK_TIMEOUT)
    return std::unexpected(GpuError{fmt::format("frame {} did not finish within {} ms", s.frame_, timeout_ns / 1'000'000)});
  MRNAV_VK_CHECK(r);
  s.in_flight_ = false;
  read_timestamps(ctx_, s.log_, s.timings_, &s.dispatch_timings_);
  return {};
}

}  // namespace mrnav::gpu
