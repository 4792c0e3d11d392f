// The Vulkan compute core: device choice, buffers and images, every registered shader as a pipeline,
// frame slots with timestamps, the descriptor-set fallback.
#include <cmath>
#include <cstdlib>
#include <numeric>
#include <string>

#include <gtest/gtest.h>

#include "mrnav/core/error.hpp"
#include "mrnav/gpu/buffer.hpp"
#include "mrnav/gpu/commands.hpp"
#include "mrnav/gpu/frame_ring.hpp"
#include "mrnav/gpu/kernel.hpp"
#include "mrnav/gpu/shader_registry.hpp"
#include "test_support.hpp"

using namespace mrnav;
using gpu::Buffer;

namespace {

class Core : public test::GpuTest {};

TEST_F(Core, ChoosesADeviceAndNamesIt) {
  EXPECT_FALSE(ctx().device_name().empty());
  const char* wanted = std::getenv("MRNAV_DEVICE");
  if (!wanted || !*wanted) {
    // With no override the choice prefers a GPU; on a machine without one it is lavapipe.
    bool any_gpu = false;
    for (const auto& d : gpu::Context::list_devices()) any_gpu |= d.type == "discrete" || d.type == "integrated";
    if (!any_gpu) {
      EXPECT_NE(ctx().device_name().find("llvmpipe"), std::string::npos) << ctx().device_name();
    }
  }
}

TEST(CoreNoFixture, UnknownDeviceNameIsAnInputError) {
  try {
    gpu::Context bad(gpu::ContextOptions{.device_name = "no-such-device-xyz", .validation = false, .quiet = true});
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("no Vulkan device matches 'no-such-device-xyz'"), std::string::npos) << e.what();
    EXPECT_EQ(e.exit_status(), 2);
  }
}

TEST_F(Core, BufferUploadDownloadRoundTrip) {
  std::vector<uint32_t> in(1000);
  std::iota(in.begin(), in.end(), 7u);
  for (auto use : {gpu::MemoryUse::Device, gpu::MemoryUse::Upload, gpu::MemoryUse::Readback}) {
    Buffer b(ctx(), in.size() * 4, use);
    gpu::upload(ctx(), b, std::span<const uint32_t>(in));
    std::vector<uint32_t> out(in.size());
    gpu::download(ctx(), b, std::span<uint32_t>(out));
    EXPECT_EQ(out, in);
  }
}

// Device buffers are mapped on unified memory (lavapipe, integrated GPUs) and stay unmapped VRAM, written
// through staging copies, on a discrete GPU; MRNAV_UNIFIED_MEMORY=0 takes the discrete path anywhere.
// MRNAV_POISON_BUFFERS=1 fills new mapped buffers with 0xff bytes, the garbage a GPU may hand out. The
// ctest entries gpu.discrete_path.* rerun the GPU tests with both and say so in
// MRNAV_EXPECT_DISCRETE_PATH=1: this test fails if an override did not take.
TEST_F(Core, MemoryOverridesTakeEffect) {
  const auto env_is = [](const char* name, const char* value) {
    const char* v = std::getenv(name);
    return v && std::string(v) == value;
  };
  const bool discrete = env_is("MRNAV_UNIFIED_MEMORY", "0"), poison = env_is("MRNAV_POISON_BUFFERS", "1");
  if (env_is("MRNAV_EXPECT_DISCRETE_PATH", "1")) {
    EXPECT_TRUE(discrete) << "MRNAV_UNIFIED_MEMORY is not 0";
    EXPECT_TRUE(poison) << "MRNAV_POISON_BUFFERS is not 1";
  }
  const bool unified_device = ctx().device_type() == "cpu" || ctx().device_type() == "integrated";
  if (discrete || !unified_device) {
    EXPECT_FALSE(ctx().unified_memory()) << ctx().device_name();
  }
  if (ctx().is_cpu() && !discrete) {
    EXPECT_TRUE(ctx().unified_memory()) << ctx().device_name();
  }
  EXPECT_EQ(ctx().poison_buffers(), poison);
  const Buffer device(ctx(), 64, gpu::MemoryUse::Device);
  EXPECT_EQ(device.mapped() != nullptr, ctx().unified_memory());
  for (auto use : {gpu::MemoryUse::Upload, gpu::MemoryUse::Readback}) {
    const Buffer b(ctx(), 64, use);
    ASSERT_NE(b.mapped(), nullptr);
    if (poison) {
      for (uint8_t byte : b.view<const uint8_t>()) ASSERT_EQ(byte, 0xff);
      EXPECT_TRUE(std::isnan(b.view<const float>()[0]));
    }
  }
}

TEST_F(Core, CopyFillAndImageRoundTrip) {
  const uint32_t w = 13, h = 7;
  std::vector<float> in(w * h);
  for (size_t i = 0; i < in.size(); ++i) in[i] = float(i) * 0.5f - 3.0f;
  Buffer src(ctx(), in.size() * 4), dst(ctx(), in.size() * 4), filled(ctx(), 64);
  gpu::upload(ctx(), src, std::span<const float>(in));
  gpu::Image2D img(ctx(), w, h, vk::Format::eR32Sfloat);
  ctx().submit_and_wait([&](gpu::CommandList& cmd) {
    cmd.copy(src, img);
    // image written by the copy, read by the next copy
    cmd.barrier(gpu::Hazard::TransferToTransfer);
    cmd.copy(img, dst);
    cmd.fill(filled, 0xdeadbeef);
  });
  std::vector<float> out(in.size());
  gpu::download(ctx(), dst, std::span<float>(out));
  EXPECT_EQ(out, in);
  std::vector<uint32_t> f(16);
  gpu::download(ctx(), filled, std::span<uint32_t>(f));
  for (auto x : f) EXPECT_EQ(x, 0xdeadbeefu);
}

// The generated registry lets one test build every shader as a pipeline (a superset layout: 16 storage
// buffers and the largest push-constant block the device allows is valid for every kernel).
TEST_F(Core, EveryRegisteredShaderBuildsAPipeline) {
  ASSERT_GT(gpu::kShaderCount, 0u);
  const uint32_t push = std::min<uint32_t>(128, ctx().limits().maxPushConstantsSize);
  for (uint32_t i = 0; i < gpu::kShaderCount; ++i) {
    const auto id = static_cast<gpu::ShaderId>(i);
    SCOPED_TRACE(gpu::shader_code(id).name);
    EXPECT_NO_THROW(gpu::Kernel(ctx(), gpu::KernelDesc{.shader = id, .buffers = 16, .push_bytes = push}));
  }
  EXPECT_EQ(gpu::all_shaders().size(), gpu::kShaderCount);
}

TEST(ShaderBindings, ReadFromTheSpirv) {
  using F = vk::Format;
  // tvl1_dual.comp: u (rg32f) and p (rgba32f) read as texel buffers, p written as a storage buffer.
  EXPECT_EQ(gpu::shader_bindings(gpu::shader_code(gpu::ShaderId::tvl1_dual)),
            (std::vector<F>{F::eR32G32Sfloat, F::eR32G32B32A32Sfloat, F::eUndefined}));
  // tvl1_primal.comp: u, p, terms as texel buffers, the partial sums a storage buffer.
  EXPECT_EQ(gpu::shader_bindings(gpu::shader_code(gpu::ShaderId::tvl1_primal)),
            (std::vector<F>{F::eR32G32Sfloat, F::eR32G32B32A32Sfloat, F::eR32G32B32A32Sfloat, F::eUndefined}));
  EXPECT_EQ(gpu::shader_bindings(gpu::shader_code(gpu::ShaderId::gradient)),
            (std::vector<F>{F::eR32Sfloat, F::eR32Sfloat, F::eR32Sfloat}));
  // convert_u8.comp: 32-bit words of bytes in (r32ui), floats out.
  EXPECT_EQ(gpu::shader_bindings(gpu::shader_code(gpu::ShaderId::convert_u8)),
            (std::vector<F>{F::eR32Uint, F::eR32Sfloat}));
  // tvl1_gate.comp: storage buffers only.
  EXPECT_EQ(gpu::shader_bindings(gpu::shader_code(gpu::ShaderId::tvl1_gate)),
            (std::vector<F>{F::eUndefined, F::eUndefined, F::eUndefined}));
  const uint32_t not_spirv[6] = {1, 2, 3, 4, 5, 6};
  EXPECT_THROW(gpu::shader_bindings(gpu::ShaderCode{"bad", not_spirv, 6}), Error);
}

// Hand-made SPIR-V modules of one binding, to reach the refusals no shader of ours can: an image type,
// a pointer to it, a variable of that pointer with its binding and set decorations. Only the words
// shader_bindings reads are filled (ids: 2 the image, 3 the pointer, 4 the variable).
std::vector<uint32_t> one_binding(uint32_t storage_class, uint32_t dim, uint32_t sampled, uint32_t format,
                                  uint32_t set = 0, uint32_t binding = 7) {
  constexpr uint32_t kOpTypeImage = 25, kOpTypePointer = 32, kOpVariable = 59, kOpDecorate = 71;
  auto op = [](uint32_t count, uint32_t code) { return (count << 16) | code; };
  return {0x07230203u, 0x00010000u, 0u, 5u, 0u,                       // header, id bound 5
          op(4, kOpDecorate), 4, 33, binding,                          // Binding
          op(4, kOpDecorate), 4, 34, set,                              // DescriptorSet
          op(9, kOpTypeImage), 2, 1, dim, 0, 0, 0, sampled, format,    // %2 = OpTypeImage %1 dim ... format
          op(4, kOpTypePointer), 3, storage_class, 2,                  // %3 = pointer to %2
          op(4, kOpVariable), 3, 4, storage_class};                    // %4 = variable of %3
}

void expect_refusal(const std::vector<uint32_t>& words, const std::string& says) {
  try {
    (void)gpu::shader_bindings(gpu::ShaderCode{"handmade", words.data(), words.size()});
    ADD_FAILURE() << "accepted; expected: " << says;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("handmade"), std::string::npos) << e.what();
  }
}

// What a kernel cannot bind is refused when the shader is read, naming the shader and the binding.
TEST(ShaderBindings, RefusesWhatKernelsCannotBind) {
  using F = vk::Format;
  constexpr uint32_t kUniformConstant = 0, kUniform = 2, kBuffer = 5, k2D = 1, kStorage = 2, kSampled = 1;
  constexpr uint32_t kR32f = 3, kRgba8 = 4;
  // The module itself is sound: as a storage texel buffer (r32f) at binding 7 it reads.
  const auto good = one_binding(kUniformConstant, kBuffer, kStorage, kR32f);
  const std::vector<F> want{F::eUndefined, F::eUndefined, F::eUndefined, F::eUndefined,
                            F::eUndefined, F::eUndefined, F::eUndefined, F::eR32Sfloat};
  EXPECT_EQ(gpu::shader_bindings(gpu::ShaderCode{"handmade", good.data(), good.size()}), want);
  expect_refusal(one_binding(kUniform, kBuffer, kStorage, kR32f), "binding 7 is not a storage buffer");
  expect_refusal(one_binding(kUniformConstant, k2D, kStorage, kR32f), "binding 7 is a sampler or image");
  expect_refusal(one_binding(kUniformConstant, kBuffer, kSampled, kR32f), "binding 7 is a sampler or image");
  expect_refusal(one_binding(kUniformConstant, kBuffer, kStorage, kRgba8), "binding 7 has texel format 4");
  expect_refusal(one_binding(kUniformConstant, kBuffer, kStorage, kR32f, 1), "binding 7 is in set 1");
  auto truncated = good;
  truncated.pop_back();
  expect_refusal(truncated, "truncated instruction");
  auto past = good;
  past[3] = 4;  // the variable's id 4 is past a bound of 4
  expect_refusal(past, "id 4 past the bound");
}

TEST_F(Core, KernelRejectsTooFewBindingsForItsShader) {
  EXPECT_THROW(gpu::Kernel(ctx(), gpu::KernelDesc{.shader = gpu::ShaderId::gradient, .buffers = 2, .push_bytes = 8}),
               Error);
}

TEST_F(Core, TexelBindingsTakeWholeBuffersAndReadWhatWasWritten) {
  // gradient.comp: three r32f texel buffers. A 4x1 ramp in, central differences out.
  gpu::Kernel k(ctx(), gpu::KernelDesc{.shader = gpu::ShaderId::gradient, .buffers = 3, .push_bytes = 8});
  EXPECT_EQ(k.texel_format(0), vk::Format::eR32Sfloat);
  Buffer src(ctx(), 16), gx(ctx(), 16), gy(ctx(), 16);
  const float ramp[4] = {0.0f, 1.0f, 4.0f, 9.0f};
  gpu::upload(ctx(), src, ramp, sizeof(ramp));
  const int32_t size[2] = {4, 1};
  ctx().submit_and_wait([&](gpu::CommandList& cmd) {
    cmd.dispatch(k, {src, gx, gy}, gpu::CommandList::cover(k, 4, 1), size, sizeof(size));
    // gx, gy written by the kernel, read by the CPU after the fence
    cmd.barrier(gpu::Hazard::ComputeToHost);
  });
  float out[4];
  gpu::download(ctx(), gx, out, sizeof(out));
  EXPECT_FLOAT_EQ(out[0], 0.5f);  // one-sided half difference at the border
  EXPECT_FLOAT_EQ(out[1], 2.0f);
  EXPECT_FLOAT_EQ(out[2], 4.0f);
  EXPECT_FLOAT_EQ(out[3], 2.5f);
  // A texel binding views the whole buffer: a sub-range is refused.
  EXPECT_THROW(ctx().submit_and_wait([&](gpu::CommandList& cmd) {
    cmd.dispatch(k, {gpu::BufferRef(src, 0, 8), gx, gy}, gpu::CommandList::cover(k, 2, 1), size, sizeof(size));
  }),
               Error);
}

TEST_F(Core, KernelRejectsAnOversizedWorkgroup) {
  EXPECT_THROW(gpu::Kernel(ctx(), gpu::KernelDesc{.shader = gpu::ShaderId::gradient, .buffers = 3, .push_bytes = 8,
                                                  .local_size = {4096, 4096, 1}}),
               Error);
}

// Kernels built side by side: every declared kernel is built once, in place; a kernel that cannot be
// declared (oversized workgroup) is the error before any pipeline is made.
TEST_F(Core, BuildKernelsBuildsEveryDeclaredKernel) {
  const uint32_t push = std::min<uint32_t>(128, ctx().limits().maxPushConstantsSize);
  std::vector<gpu::Kernel> kernels;
  for (uint32_t i = 0; i < gpu::kShaderCount; ++i)
    kernels.push_back(gpu::Kernel::declare(
        ctx(), gpu::KernelDesc{.shader = static_cast<gpu::ShaderId>(i), .buffers = 16, .push_bytes = push}));
  std::vector<gpu::Kernel*> all;
  for (auto& k : kernels) all.push_back(&k);
  EXPECT_EQ(gpu::built_count(all), 0u);
  EXPECT_EQ(gpu::build_kernels(ctx(), all, nullptr, 2), size_t(gpu::kShaderCount));
  for (uint32_t i = 0; i < gpu::kShaderCount; ++i) {
    EXPECT_NE(kernels[i].pipeline(), vk::Pipeline{}) << gpu::shader_code(static_cast<gpu::ShaderId>(i)).name;
    EXPECT_STREQ(kernels[i].name(), gpu::shader_code(static_cast<gpu::ShaderId>(i)).name);
    EXPECT_EQ(kernels[i].shader(), static_cast<gpu::ShaderId>(i));
  }
  EXPECT_EQ(gpu::build_kernels(ctx(), all, nullptr, 2), 0u);  // nothing left to build
  EXPECT_THROW(gpu::Kernel::declare(ctx(), gpu::KernelDesc{.shader = gpu::ShaderId::gradient, .buffers = 3,
                                                           .push_bytes = 8, .local_size = {4096, 4096, 1}}),
               Error);
}

TEST_F(Core, FrameRingReusesSlotsAndReportsStageTimes) {
  gpu::FrameRing ring(ctx(), 2);
  Buffer a(ctx(), 4096), b(ctx(), 4096);
  for (int frame = 0; frame < 5; ++frame) {
    auto slot = ring.begin();
    ASSERT_TRUE(slot) << slot.error().what;
    EXPECT_EQ((*slot)->frame(), uint64_t(frame));
    EXPECT_EQ((*slot)->index(), uint32_t(frame % 2));
    auto& cmd = (*slot)->cmd();
    cmd.fill(a, uint32_t(frame));
    cmd.mark("fill");
    // a written by the fill, read by the copy
    cmd.barrier(gpu::Hazard::TransferToTransfer);
    cmd.copy(a, b, 4096);
    cmd.mark("copy");
    ASSERT_TRUE(ring.submit(**slot));
  }
  ring.wait_idle();
  std::vector<uint32_t> out(1024);
  gpu::download(ctx(), b, std::span<uint32_t>(out));
  EXPECT_EQ(out[0], 4u);
  if (!ctx().has_timestamps()) GTEST_SKIP() << "device has no compute timestamps";
}

// The dispatch count of a recording (what a small frame costs on a CPU device): direct and indirect
// dispatches count, copies and fills do not, and a slot starts again from 0.
TEST_F(Core, CommandListCountsDispatchesPerFrame) {
  gpu::Kernel k(ctx(), gpu::KernelDesc{.shader = gpu::ShaderId::gradient, .buffers = 3, .push_bytes = 8});
  gpu::FrameRing ring(ctx(), 1);
  Buffer src(ctx(), 64), gx(ctx(), 64), gy(ctx(), 64), args(ctx(), 16);
  const uint32_t groups[4] = {1, 1, 1, 0};
  gpu::upload(ctx(), args, groups, sizeof(groups));
  const int32_t size[2] = {16, 1};
  for (uint32_t n : {3u, 1u}) {
    auto slot = ring.begin();
    ASSERT_TRUE(slot);
    auto& cmd = (*slot)->cmd();
    EXPECT_EQ(cmd.dispatches(), 0u);
    cmd.fill(gx, 0);
    // gx written by the fill, written by the kernel
    cmd.barrier(gpu::Hazard::TransferToCompute);
    for (uint32_t i = 0; i + 1 < n; ++i) cmd.dispatch(k, {src, gx, gy}, {1, 1, 1}, size, sizeof(size));
    cmd.dispatch_indirect(k, {src, gx, gy}, args, 0, size, sizeof(size));
    EXPECT_EQ(cmd.dispatches(), n);
    ASSERT_TRUE(ring.submit(**slot));
    ASSERT_TRUE(ring.wait(**slot));
  }
}

TEST_F(Core, TimestampsNameEveryStage) {
  if (!ctx().has_timestamps()) GTEST_SKIP() << "device has no compute timestamps";
  gpu::FrameRing ring(ctx(), 1);
  Buffer a(ctx(), 1 << 20);
  auto slot = ring.begin();
  ASSERT_TRUE(slot);
  (*slot)->cmd().fill(a, 1);
  (*slot)->cmd().mark("first");
  // a written by the first fill, written again by the second
  (*slot)->cmd().barrier(gpu::Hazard::TransferToTransfer);
  (*slot)->cmd().fill(a, 2);
  (*slot)->cmd().mark("second");
  ASSERT_TRUE(ring.submit(**slot));
  ASSERT_TRUE(ring.wait(**slot));
  const auto& t = (*slot)->timings();
  ASSERT_EQ(t.size(), 2u);
  EXPECT_STREQ(t[0].name, "first");
  EXPECT_STREQ(t[1].name, "second");
  for (const auto& s : t) EXPECT_GE(s.gpu_ms, 0.0);
}

// A trace: one entry per dispatch, copy and fill, named after its kernel, in order; the stages keep their
// times (each the sum of its entries, to the tick); entries after the last stage mark belong to no stage
// and are left out; off again, no entries.
TEST_F(Core, TraceTimesEveryDispatchInsideTheStages) {
  if (!ctx().has_timestamps()) GTEST_SKIP() << "device has no compute timestamps";
  gpu::Kernel k(ctx(), gpu::KernelDesc{.shader = gpu::ShaderId::gradient, .buffers = 3, .push_bytes = 8});
  gpu::FrameRing ring(ctx(), 1, 4, 8);  // fewer marks than the frame's entries: the trace makes room
  ring.set_trace(true);
  Buffer src(ctx(), 64 * 64 * 4), gx(ctx(), 64 * 64 * 4), gy(ctx(), 64 * 64 * 4);
  const int32_t size[2] = {64, 64};
  for (bool on : {true, false}) {
    ring.set_trace(on);
    auto slot = ring.begin();
    ASSERT_TRUE(slot);
    auto& cmd = (*slot)->cmd();
    cmd.fill(src, 0);
    // src zeroed by the fill, read by the kernel
    cmd.barrier(gpu::Hazard::TransferToCompute);
    for (int i = 0; i < 5; ++i) {
      cmd.dispatch(k, {src, gx, gy}, {4, 4, 1}, size, sizeof(size));
      cmd.barrier(gpu::Hazard::ComputeToCompute);
    }
    cmd.mark("first");
    cmd.barrier(gpu::Hazard::ComputeToTransfer);
    cmd.copy(gx, gy, 1024);
    cmd.mark("second");
    // gx read by the copy, written by the fill
    cmd.barrier(gpu::Hazard::TransferToTransfer);
    cmd.fill(gx, 1);  // after the last mark: in no stage
    ASSERT_TRUE(ring.submit(**slot));
    ASSERT_TRUE(ring.wait(**slot));
    const auto& stages = (*slot)->timings();
    ASSERT_EQ(stages.size(), 2u);
    EXPECT_STREQ(stages[0].name, "first");
    EXPECT_STREQ(stages[1].name, "second");
    const auto& d = (*slot)->dispatch_timings();
    if (!on) {
      EXPECT_TRUE(d.empty());
      continue;
    }
    ASSERT_EQ(d.size(), 7u);
    EXPECT_STREQ(d[0].name, "fill");
    for (int i = 1; i <= 5; ++i) EXPECT_STREQ(d[size_t(i)].name, "gradient");
    EXPECT_STREQ(d[6].name, "copy");
    double first = 0.0;
    for (int i = 0; i <= 5; ++i) {
      EXPECT_GE(d[size_t(i)].gpu_ms, 0.0);
      first += d[size_t(i)].gpu_ms;
    }
    EXPECT_LE(first, stages[0].gpu_ms + 1e-9);
    EXPECT_LE(d[6].gpu_ms, stages[1].gpu_ms + 1e-9);
    EXPECT_GT(first, 0.0);
  }
}

}  // namespace

namespace {
// The net under every GPU test: a validation error is counted (and GpuTest fails on a non-zero count).
// Synchronization validation is on with validation: a kernel that reads what the previous dispatch
// wrote, with no barrier between them, computes the right values on lavapipe (one command at a time)
// and races on a GPU; the layer reports the hazard, and the same pair with its barrier is clean.
TEST(CoreNoFixture, MissingBarrierIsAValidationError) {
  gpu::Context ctx(gpu::ContextOptions{.validation = true, .quiet = true});
  gpu::Kernel k(ctx, gpu::KernelDesc{.shader = gpu::ShaderId::gradient, .buffers = 3, .push_bytes = 8});
  Buffer a(ctx, 64 * 64 * 4), b(ctx, 64 * 64 * 4), c(ctx, 64 * 64 * 4), d(ctx, 64 * 64 * 4);
  const int32_t size[2] = {64, 64};
  for (bool barrier : {true, false}) {
    const uint64_t before = ctx.validation_errors();
    ctx.submit_and_wait([&](gpu::CommandList& cmd) {
      cmd.dispatch(k, {a, b, c}, {4, 4, 1}, size, sizeof(size));  // writes b (the x gradient of a)
      // b written by the first gradient, read by the second
      if (barrier) cmd.barrier(gpu::Hazard::ComputeToCompute);
      cmd.dispatch(k, {b, c, d}, {4, 4, 1}, size, sizeof(size));  // reads b, writes c and d
    });
    if (barrier) {
      EXPECT_EQ(ctx.validation_errors(), before);
    } else {
      EXPECT_GE(ctx.validation_errors(), before + 1) << "synchronization validation is off";
    }
  }
}

TEST(CoreNoFixture, ValidationErrorsAreCounted) {
  gpu::Context ctx(gpu::ContextOptions{.validation = true, .quiet = true});
  ASSERT_EQ(ctx.validation_errors(), 0u);
  VkBufferCreateInfo bad{.sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO, .pNext = nullptr, .flags = 0,
                         .size = 0,  // VUID-VkBufferCreateInfo-size-00912: size must be greater than 0
                         .usage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, .sharingMode = VK_SHARING_MODE_EXCLUSIVE,
                         .queueFamilyIndexCount = 0, .pQueueFamilyIndices = nullptr};
  const auto* d = ctx.device().getDispatcher();
  VkBuffer buffer = VK_NULL_HANDLE;
  const VkResult r = d->vkCreateBuffer(static_cast<VkDevice>(*ctx.device()), &bad, nullptr, &buffer);
  if (r == VK_SUCCESS && buffer != VK_NULL_HANDLE) d->vkDestroyBuffer(static_cast<VkDevice>(*ctx.device()), buffer, nullptr);
  EXPECT_GE(ctx.validation_errors(), 1u);
}
}  // namespace
