#pragma once
// CommandList: records dispatches, copies, barriers and timestamp marks into one command buffer (a whole
// frame goes in one, since a submit costs several dispatches; `mrnav profile` reports both per frame).
//
// Descriptors: with VK_KHR_push_descriptor the buffers of a dispatch are pushed inline; otherwise a set
// is taken from the command list's pool (a frame slot's, reset when the slot is reused). Either way no
// memory is allocated while recording.
//
// Timestamps: mark("stage") writes a timestamp that ends `stage`; the first mark after begin ends the
// first stage, so stage times add up to the frame's GPU time exactly. With a trace (FrameRing::set_trace)
// every dispatch, copy and fill also ends with a timestamp named after its kernel ("copy", "fill"): the
// stage times stay what they are (each the sum of its entries) and the entries come out beside them,
// per dispatch, for `mrnav profile --trace`. Each timestamp is a wait for the work before it, so a trace
// costs time of its own (the profiler measures it).
#include <cstdint>
#include <initializer_list>
#include <string_view>
#include <vector>

#include "mrnav/gpu/buffer.hpp"
#include "mrnav/gpu/kernel.hpp"

namespace mrnav::gpu {

struct BufferRef {
  const Buffer* buffer;
  vk::DeviceSize offset = 0;
  vk::DeviceSize range = VK_WHOLE_SIZE;
  BufferRef(const Buffer& b) : buffer(&b) {}  // NOLINT(google-explicit-constructor): the common case
  BufferRef(const Buffer& b, vk::DeviceSize off, vk::DeviceSize len) : buffer(&b), offset(off), range(len) {}
};

struct Groups {
  uint32_t x = 1, y = 1, z = 1;
};

// What a barrier protects. Each call site says which buffers, in a one-line comment.
enum class Hazard {
  ComputeToCompute,   // shader writes, later shader reads or writes
  TransferToCompute,  // copy or fill, later shader access
  ComputeToTransfer,  // shader writes, later copy reads
  TransferToTransfer, // copy writes, later copy reads or writes
  ComputeToHost,      // shader writes, CPU reads after the fence
  TransferToHost,     // copy writes, CPU reads after the fence
  ComputeToIndirect,  // shader writes dispatch arguments (and data), later indirect dispatches and shaders read
};

// Timestamps recorded by one command buffer; read after its fence signals.
struct TimestampLog {
  vk::QueryPool pool{};
  uint32_t capacity = 0;
  uint32_t used = 0;
  bool trace = false;              // a timestamp after every dispatch, copy and fill
  std::vector<const char*> names;  // names[i] is what query i+1 ends; reserved, never grown
  std::vector<uint8_t> traced;     // traced[i]: query i+1 ends one dispatch (else a stage); reserved
  std::vector<uint64_t> ticks;     // read back; reserved to capacity
};

struct StageTime {
  const char* name;
  double gpu_ms;
};

class CommandList {
 public:
  CommandList(const Context& ctx, vk::CommandBuffer cmd, vk::DescriptorPool fallback_pool, TimestampLog* log);
  // A dry run: dispatches are noted in `plan` (gpu/kernel.hpp), nothing is recorded and no buffer is
  // touched; barriers, copies, fills and marks do nothing. Dispatching a kernel that is declared but not
  // built throws in a real recording (its owner's plan left it out: a programming error).
  explicit CommandList(KernelPlan& plan) : plan_(&plan) {}
  bool dry() const { return plan_ != nullptr; }

  vk::CommandBuffer handle() const { return cmd_; }

  void dispatch(const Kernel& kernel, std::initializer_list<BufferRef> buffers, Groups groups,
                const void* push = nullptr, uint32_t push_bytes = 0);
  template <class Push>
  void dispatch(const Kernel& kernel, std::initializer_list<BufferRef> buffers, Groups groups, const Push& push) {
    dispatch(kernel, buffers, groups, &push, static_cast<uint32_t>(sizeof(Push)));
  }
  // The same with the group counts read by the GPU from `args` at `offset` (a VkDispatchIndirectCommand,
  // three uint32, 4-byte aligned): a shader may zero them to skip work without a host round trip.
  void dispatch_indirect(const Kernel& kernel, std::initializer_list<BufferRef> buffers, const Buffer& args,
                         vk::DeviceSize offset, const void* push = nullptr, uint32_t push_bytes = 0);
  template <class Push>
  void dispatch_indirect(const Kernel& kernel, std::initializer_list<BufferRef> buffers, const Buffer& args,
                         vk::DeviceSize offset, const Push& push) {
    dispatch_indirect(kernel, buffers, args, offset, &push, static_cast<uint32_t>(sizeof(Push)));
  }
  // Workgroups covering width x height x depth invocations with the kernel's local size.
  static Groups cover(const Kernel& kernel, uint32_t width, uint32_t height = 1, uint32_t depth = 1);

  void barrier(Hazard hazard);
  void copy(const Buffer& src, const Buffer& dst, vk::DeviceSize bytes, vk::DeviceSize src_offset = 0,
            vk::DeviceSize dst_offset = 0);
  void fill(const Buffer& dst, uint32_t word = 0);

  // Images live in GENERAL layout: one transition when created, then any access.
  void to_general(const Image2D& image);
  // Image transfers (Image2D is kept in GENERAL layout).
  void copy(const Buffer& src, const Image2D& dst);
  void copy(const Image2D& src, const Buffer& dst);

  // Ends the stage `name` (a string literal: its pointer is kept). No-op without timestamps.
  void mark(const char* name);
  // Stages marked so far in this recording (0 without timestamps).
  uint32_t marks() const { return log_ && log_->used > 0 ? log_->used - 1 : 0; }
  // Writes the first timestamp of a frame; FrameRing calls it when a slot begins.
  void begin_timing();
  // Dispatches (direct and indirect) recorded since the last reset (FrameRing resets when a slot
  // begins): on a CPU device each costs a thread hand-off, the figure to watch for small frames.
  uint32_t dispatches() const { return dispatches_; }
  void reset_dispatches() { dispatches_ = 0; }

 private:
  // A timestamp ending one dispatch, copy or fill, when tracing.
  void trace(const char* name) {
    if (log_ && log_->trace) write_mark(name, true);
  }
  void write_mark(const char* name, bool traced);
  // Binds the pipeline, its buffers (pushed or from the pool) and push constants.
  void bind(const Kernel& kernel, std::initializer_list<BufferRef> buffers, const void* push, uint32_t push_bytes);

  const Context* ctx_ = nullptr;
  vk::CommandBuffer cmd_;
  vk::DescriptorPool pool_;
  TimestampLog* log_ = nullptr;
  KernelPlan* plan_ = nullptr;
  uint32_t dispatches_ = 0;
};

// Reads a finished command buffer's marks as per-stage GPU times (ms), and with a trace its dispatches'
// (those after the last stage mark belong to no stage and are left out). Empty without timestamps.
void read_timestamps(const Context& ctx, TimestampLog& log, std::vector<StageTime>& stages,
                     std::vector<StageTime>* dispatches = nullptr);

}  // namespace mrnav::gpu
