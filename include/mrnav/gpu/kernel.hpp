#pragma once
// A compute kernel: one shader from the registry as a pipeline with its layout. Bindings 0..buffers-1 in
// set 0 are storage buffers (GLSL: layout(set = 0, binding = i) buffer ...) or storage texel buffers
// (layout(set = 0, binding = i, rg32f) uniform imageBuffer ...), as the shader declares them (read from
// its SPIR-V), plus one push-constant block of push_bytes. Texel buffers exist for CPU devices: lavapipe
// reads a storage buffer at a per-invocation index one lane at a time, much slower than the same reads
// as imageLoad (`mrnav profile` times each TV-L1 dispatch); on a GPU both are plain loads.
// Every Buffer can be bound either way (Buffer::texel_view).
// Specialization constants: ids 0, 1, 2 are the workgroup size (layout(local_size_x_id = 0,
// local_size_y_id = 1, local_size_z_id = 2) in;), ids 3... are the kernel's own (spec values below, in
// order, as 32-bit words).
#include <array>
#include <bit>
#include <cstdint>
#include <span>
#include <vector>

#include "mrnav/gpu/context.hpp"
#include "mrnav/gpu/shader_registry.hpp"

namespace mrnav::gpu {

struct SpecValue {
  uint32_t bits;
  SpecValue(uint32_t v) : bits(v) {}
  SpecValue(int32_t v) : bits(static_cast<uint32_t>(v)) {}
  SpecValue(float v) : bits(std::bit_cast<uint32_t>(v)) {}
  SpecValue(bool v) : bits(v ? 1u : 0u) {}
};

struct KernelDesc {
  ShaderId shader;
  uint32_t buffers = 1;
  uint32_t push_bytes = 0;
  std::array<uint32_t, 3> local_size{16, 16, 1};
  std::vector<SpecValue> spec{};  // constant_id 3, 4, ...
};

// The set-0 bindings of a compute shader's SPIR-V: per binding, eUndefined for a storage buffer or the
// format of a storage texel buffer (imageBuffer with r32f, rg32f, rgba32f, r32ui or r32i). Throws on
// other descriptor kinds (uniform buffers, samplers, sampled or 2D images), other sets and texel formats
// outside that list.
std::vector<vk::Format> shader_bindings(const ShaderCode& code);

// How an owner of kernels (ImageOps, vision::TvL1Ops, ...) makes its pipelines at setup.
enum class Build {
  Now,       // every pipeline it may dispatch, side by side (build_kernels)
  Deferred,  // declared only: the caller builds those its recording dispatches (KernelPlan, build_kernels)
};

class Kernel {
 public:
  Kernel() = default;
  // Declared and built.
  Kernel(const Context& ctx, const KernelDesc& desc);
  Kernel(Kernel&&) noexcept = default;
  Kernel& operator=(Kernel&&) noexcept = default;
  // Declared only: what recording needs (name, bindings, push bytes, workgroup size) is read from the
  // shader and checked against the device, and build() makes the pipeline later. Creating a pipeline
  // is most of a program's start on a CPU device, so owners make only those their configuration
  // dispatches (KernelPlan).
  static Kernel declare(const Context& ctx, const KernelDesc& desc);
  // Makes the pipeline of a declared kernel (a no-op once built).
  void build(const Context& ctx);
  bool declared() const { return name_[0] != '\0'; }
  bool built() const { return static_cast<bool>(*pipeline_); }
  ShaderId shader() const { return desc_.shader; }

  vk::Pipeline pipeline() const { return *pipeline_; }
  vk::PipelineLayout layout() const { return *layout_; }
  vk::DescriptorSetLayout set_layout() const { return *set_layout_; }
  uint32_t buffers() const { return buffers_; }
  // eUndefined for a storage-buffer binding, else the texel buffer's format (from the shader).
  vk::Format texel_format(uint32_t binding) const {
    return binding < texel_.size() ? texel_[binding] : vk::Format::eUndefined;
  }
  uint32_t push_bytes() const { return push_bytes_; }
  const std::array<uint32_t, 3>& local_size() const { return local_size_; }
  const char* name() const { return name_; }

 private:
  // Creation order: set layout, pipeline layout, module, pipeline.
  vk::raii::DescriptorSetLayout set_layout_{nullptr};
  vk::raii::PipelineLayout layout_{nullptr};
  vk::raii::ShaderModule module_{nullptr};
  vk::raii::Pipeline pipeline_{nullptr};
  uint32_t buffers_ = 0;
  std::vector<vk::Format> texel_;
  uint32_t push_bytes_ = 0;
  std::array<uint32_t, 3> local_size_{1, 1, 1};
  const char* name_ = "";
  KernelDesc desc_{};
};

// The kernels a recording dispatches: record it into a CommandList made from a plan (CommandList(KernelPlan&)
// records nothing and touches no buffer), then build only those (build_kernels). The recording code is
// the one list of what a configuration uses, so the plan cannot drift from it.
struct KernelPlan {
  std::vector<const Kernel*> kernels;  // distinct, in the order of their first dispatch
  uint32_t dispatches = 0;             // dispatches recorded (direct and indirect)
  bool has(const Kernel& k) const;
  void note(const Kernel& k);
};

// Builds the declared, not yet built kernels among `kernels` (with a plan, only those it dispatched) side
// by side on up to `threads` threads (0: one per hardware thread): drivers compile independent pipelines
// in parallel. Returns how many it built; when any fails, the first error is rethrown after all have ended.
size_t build_kernels(const Context& ctx, std::span<Kernel* const> kernels, const KernelPlan* plan = nullptr,
                     unsigned threads = 0);
// How many of `kernels` are built.
size_t built_count(std::span<Kernel* const> kernels);

}  // namespace mrnav::gpu
