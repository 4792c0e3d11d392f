#pragma once
// A ring of frame slots, each with its command buffer, fence, timestamp query pool and descriptor pool.
// Nothing is allocated per frame: begin() waits for the slot's previous submission, collects its
// timestamps, resets its pools and starts recording; submit() ends and submits it.
//
// Thread contract: one thread (the GPU thread) calls begin/submit/wait. Resources a frame uses (its
// buffers) are indexed by FrameSlot::index() and owned by the caller.
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "mrnav/gpu/commands.hpp"

namespace mrnav::gpu {

class FrameSlot {
 public:
  uint32_t index() const { return index_; }
  uint64_t frame() const { return frame_; }
  CommandList& cmd() { return *cmd_; }
  // GPU stage times of this slot's last completed frame (valid after wait()).
  const std::vector<StageTime>& timings() const { return timings_; }
  // With a trace (FrameRing::set_trace): the GPU time of every dispatch, copy and fill of that frame
  // that a stage mark closed, by kernel name, in order. Empty otherwise.
  const std::vector<StageTime>& dispatch_timings() const { return dispatch_timings_; }

 private:
  friend class FrameRing;
  uint32_t index_ = 0;
  uint64_t frame_ = 0;
  bool in_flight_ = false;
  // Creation order; destroyed in reverse.
  vk::raii::Fence fence_{nullptr};
  vk::raii::QueryPool queries_{nullptr};
  vk::raii::DescriptorPool descriptors_{nullptr};
  vk::raii::CommandBuffer command_buffer_{nullptr};
  TimestampLog log_;
  std::optional<CommandList> cmd_;
  std::vector<StageTime> timings_;
  std::vector<StageTime> dispatch_timings_;
};

class FrameRing {
 public:
  FrameRing(Context& ctx, uint32_t slots = 2, uint32_t max_marks = 64, uint32_t max_dispatches = 4096);
  FrameRing(const FrameRing&) = delete;
  FrameRing& operator=(const FrameRing&) = delete;
  ~FrameRing();

  uint32_t size() const { return static_cast<uint32_t>(slots_.size()); }
  // Waits for the next slot (if it is still in flight), then begins recording into it.
  Result<FrameSlot*> begin();
  Result<> submit(FrameSlot& slot);
  // Waits for a submitted slot and reads its timestamps; timeout is an error (the GPU stalled).
  Result<> wait(FrameSlot& slot, uint64_t timeout_ns = 5'000'000'000);
  void wait_idle();
  // A timestamp after every dispatch, copy and fill from the next begin() on (FrameSlot::dispatch_timings).
  // Turning it on waits for the slots and makes room for a timestamp per dispatch (max_dispatches).
  void set_trace(bool on);

 private:
  void make_queries(FrameSlot& slot, uint32_t capacity);

  Context& ctx_;
  vk::raii::CommandPool pool_{nullptr};
  std::vector<std::unique_ptr<FrameSlot>> slots_;
  uint64_t next_frame_ = 0;
  uint32_t max_marks_ = 0, max_dispatches_ = 0;
  bool trace_ = false;
};

}  // namespace mrnav::gpu
