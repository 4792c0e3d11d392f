#include "mrnav/gpu/kernel.hpp"

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/time.hpp"

namespace mrnav::gpu {

std::vector<vk::Format> shader_bindings(const ShaderCode& code) {
  // SPIR-V: a 5-word header, then instructions whose first word is (word count << 16) | opcode.
  constexpr uint32_t kOpTypeImage = 25, kOpTypePointer = 32, kOpVariable = 59, kOpDecorate = 71;
  constexpr uint32_t kDecorationBinding = 33, kDecorationDescriptorSet = 34;
  constexpr uint32_t kOpTypeSampler = 26, kOpTypeSampledImage = 27;
  constexpr uint32_t kDimBuffer = 5, kStorageImage = 2;  // OpTypeImage "Sampled" operand 2: read/write
  constexpr uint32_t kStorageClassStorageBuffer = 12, kStorageClassUniformConstant = 0;
  struct Id {
    uint32_t op = 0;
    uint32_t type = 0;  // pointee (OpTypePointer) or pointer type (OpVariable)
    uint32_t dim = 0, format = 0, sampled = 0, storage_class = 0;
    int binding = -1, set = 0;
  };
  const uint32_t* w = code.words;
  const size_t n = code.word_count;
  if (n < 5 || w[0] != 0x07230203u) throw Error(fmt::format("shader {}: not SPIR-V", code.name));
  std::vector<Id> ids(w[3]);  // the id bound
  auto at = [&](uint32_t id) -> Id& {
    if (id >= ids.size()) throw Error(fmt::format("shader {}: id {} past the bound", code.name, id));
    return ids[id];
  };
  for (size_t i = 5; i < n;) {
    const uint32_t count = w[i] >> 16, op = w[i] & 0xffffu;
    if (count == 0 || i + count > n) throw Error(fmt::format("shader {}: truncated instruction", code.name));
    const uint32_t* a = w + i + 1;
    if (op == kOpTypeImage && count >= 9) {
      Id& t = at(a[0]);
      t = {.op = op, .dim = a[2], .format = a[7], .sampled = a[6]};
    } else if ((op == kOpTypeSampler || op == kOpTypeSampledImage) && count >= 2) {
      at(a[0]).op = op;
    } else if (op == kOpTypePointer && count >= 4) {
      at(a[0]).op = op;
      at(a[0]).type = a[2];
    } else if (op == kOpVariable && count >= 4) {
      at(a[1]).op = op;
      at(a[1]).type = a[0];
      at(a[1]).storage_class = a[2];
    } else if (op == kOpDecorate && count >= 4) {
      if (a[1] == kDecorationBinding) at(a[0]).binding = int(a[2]);
      if (a[1] == kDecorationDescriptorSet) at(a[0]).set = int(a[2]);
    }
    i += count;
  }
  std::vector<vk::Format> out;
  for (const Id& v : ids) {
    if (v.op != kOpVariable || v.binding < 0) continue;
    if (v.set != 0) throw Error(fmt::format("shader {}: binding {} is in set {}, kernels use set 0", code.name, v.binding, v.set));
    const Id& pointee = at(at(v.type).type);
    vk::Format f = vk::Format::eUndefined;
    if (v.storage_class == kStorageClassUniformConstant) {
      if (pointee.op != kOpTypeImage || pointee.dim != kDimBuffer || pointee.sampled != kStorageImage)
        throw Error(fmt::format("shader {}: binding {} is a sampler or image, kernels bind storage (texel) buffers",
                                code.name, v.binding));
      for (const TexelFormat& t : kTexelFormats)
        if (t.spirv == pointee.format) f = t.format;
      if (f == vk::Format::eUndefined)
        throw Error(fmt::format("shader {}: binding {} has texel format {} (SPIR-V ImageFormat)", code.name,
                                v.binding, pointee.format));
    } else if (v.storage_class != kStorageClassStorageBuffer) {
      throw Error(fmt::format("shader {}: binding {} is not a storage buffer (storage class {})", code.name, v.binding,
                              v.storage_class));
    }
    if (out.size() <= size_t(v.binding)) out.resize(size_t(v.binding) + 1, vk::Format::eUndefined);
    out[size_t(v.binding)] = f;
  }
  return out;
}

Kernel Kernel::declare(const Context& ctx, const KernelDesc& desc) {
  Kernel k;
  k.desc_ = desc;
  k.buffers_ = desc.buffers, k.push_bytes_ = desc.push_bytes, k.local_size_ = desc.local_size;
  const ShaderCode& code = shader_code(desc.shader);
  k.name_ = code.name;
  const char* name = k.name_;
  const auto& lim = ctx.limits();
  const uint64_t invocations = uint64_t{desc.local_size[0]} * desc.local_size[1] * desc.local_size[2];
  if (invocations == 0 || invocations > lim.maxComputeWorkGroupInvocations ||
      desc.local_size[0] > lim.maxComputeWorkGroupSize[0] || desc.local_size[1] > lim.maxComputeWorkGroupSize[1] ||
      desc.local_size[2] > lim.maxComputeWorkGroupSize[2])
    throw Error(fmt::format("kernel {}: workgroup {}x{}x{} exceeds the device's limits", name, desc.local_size[0],
                            desc.local_size[1], desc.local_size[2]));
  if (desc.push_bytes > lim.maxPushConstantsSize)
    throw Error(fmt::format("kernel {}: {} push-constant bytes exceed the device's {}", name, desc.push_bytes,
                            lim.maxPushConstantsSize));

  k.texel_ = shader_bindings(code);
  if (k.texel_.size() > desc.buffers)
    throw Error(fmt::format("kernel {}: the shader declares binding {}, the kernel {} bindings", name,
                            k.texel_.size() - 1, desc.buffers));
  for (uint32_t i = 0; i < desc.buffers; ++i) {
    const vk::Format f = k.texel_format(i);
    if (f == vk::Format::eUndefined) continue;
    if (f == vk::Format::eR32G32Sfloat && !ctx.has_extended_storage_formats())
      throw Error(fmt::format("kernel {}: {} lacks shaderStorageImageExtendedFormats (rg32f texel buffers)", name,
                              ctx.device_name()));
    if (!ctx.has_storage_texel_format(f))
      throw Error(fmt::format("kernel {}: {} has no storage texel buffers of {}", name, ctx.device_name(),
                              vk::to_string(f)));
  }
  return k;
}

Kernel::Kernel(const Context& ctx, const KernelDesc& desc) : Kernel(declare(ctx, desc)) { build(ctx); }

void Kernel::build(const Context& ctx) {
  if (built()) return;
  if (!declared()) throw Error("Kernel::build: the kernel was never declared");
  const KernelDesc& desc = desc_;
  const ShaderCode& code = shader_code(desc.shader);
  std::vector<vk::DescriptorSetLayoutBinding> bindings;
  for (uint32_t i = 0; i < desc.buffers; ++i) {
    const vk::Format f = texel_format(i);
    bindings.push_back({.binding = i,
                        .descriptorType = f == vk::Format::eUndefined ? vk::DescriptorType::eStorageBuffer
                                                                      : vk::DescriptorType::eStorageTexelBuffer,
                        .descriptorCount = 1,
                        .stageFlags = vk::ShaderStageFlagBits::eCompute});
  }
  vk::DescriptorSetLayoutCreateFlags flags{};
  if (ctx.has_push_descriptors()) flags |= vk::DescriptorSetLayoutCreateFlagBits::ePushDescriptorKHR;
  set_layout_ = vk::raii::DescriptorSetLayout(
      ctx.device(), {.flags = flags, .bindingCount = static_cast<uint32_t>(bindings.size()), .pBindings = bindings.data()});

  vk::PushConstantRange push{.stageFlags = vk::ShaderStageFlagBits::eCompute, .offset = 0, .size = desc.push_bytes};
  vk::DescriptorSetLayout set_layout = *set_layout_;
  layout_ = vk::raii::PipelineLayout(ctx.device(), {.setLayoutCount = 1,
                                                    .pSetLayouts = &set_layout,
                                                    .pushConstantRangeCount = desc.push_bytes ? 1u : 0u,
                                                    .pPushConstantRanges = desc.push_bytes ? &push : nullptr});
  module_ = vk::raii::ShaderModule(ctx.device(), {.codeSize = code.word_count * sizeof(uint32_t), .pCode = code.words});

  std::vector<uint32_t> values{desc.local_size[0], desc.local_size[1], desc.local_size[2]};
  for (const auto& s : desc.spec) values.push_back(s.bits);
  std::vector<vk::SpecializationMapEntry> entries;
  for (uint32_t i = 0; i < values.size(); ++i)
    entries.push_back({.constantID = i, .offset = i * 4u, .size = 4});
  vk::SpecializationInfo spec{.mapEntryCount = static_cast<uint32_t>(entries.size()),
                              .pMapEntries = entries.data(),
                              .dataSize = values.size() * 4,
                              .pData = values.data()};
  vk::ComputePipelineCreateInfo info{
      .stage = {.stage = vk::ShaderStageFlagBits::eCompute, .module = *module_, .pName = "main", .pSpecializationInfo = &spec},
      .layout = *layout_};
  pipeline_ = vk::raii::Pipeline(ctx.device(), ctx.pipeline_cache(), info);
}

bool KernelPlan::has(const Kernel& k) const { return std::find(kernels.begin(), kernels.end(), &k) != kernels.end(); }

void KernelPlan::note(const Kernel& k) {
  ++dispatches;
  if (!has(k)) kernels.push_back(&k);
}

size_t built_count(std::span<Kernel* const> kernels) {
  return size_t(std::count_if(kernels.begin(), kernels.end(), [](const Kernel* k) { return k->built(); }));
}

size_t build_kernels(const Context& ctx, std::span<Kernel* const> kernels, const KernelPlan* plan, unsigned threads) {
  const int64_t t0 = monotonic_ns();
  std::vector<Kernel*> todo;
  for (Kernel* k : kernels)
    if (k->declared() && !k->built() && (!plan || plan->has(*k))) todo.push_back(k);
  if (todo.empty()) return 0;
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  threads = std::min<unsigned>(threads, unsigned(todo.size()));
  std::atomic<size_t> next{0};
  std::exception_ptr first_error;
  std::mutex error_mutex;
  auto work = [&] {
    for (size_t i; (i = next.fetch_add(1)) < todo.size();) {
      try {
        todo[i]->build(ctx);
      } catch (...) {
        std::lock_guard lock(error_mutex);
        if (!first_error) first_error = std::current_exception();
      }
    }
  };
  {
    std::vector<std::jthread> pool;
    for (unsigned t = 1; t < threads; ++t) pool.emplace_back(work);
    work();
  }
  if (first_error) std::rethrow_exception(first_error);
  spdlog::debug("{} of {} pipelines built in {:.1f} ms on {} threads", todo.size(), kernels.size(),
                ns_to_ms(monotonic_ns() - t0), threads);
  return todo.size();
}

}  // namespace mrnav::gpu
