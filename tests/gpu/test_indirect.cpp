// Indirect dispatches (CommandList::dispatch_indirect) with group counts written by the CPU and by a
// shader (Hazard::ComputeToIndirect), including counts zeroed on the GPU so that the work is skipped.
#include <numeric>

#include <gtest/gtest.h>

#include "mrnav/core/error.hpp"
#include "mrnav/gpu/buffer.hpp"
#include "mrnav/gpu/commands.hpp"
#include "mrnav/gpu/kernel.hpp"
#include "test_support.hpp"

using namespace mrnav;
using gpu::Buffer;

namespace {

// Two registered shaders serve as subjects: tvl1_unpack (dst u[i], v[i] = src[2i], src[2i+1] for
// i < count) is the indirectly dispatched work, tvl1_gate (its mode 0 writes dispatch arguments, mode 1
// zeroes them when a sum is under a threshold) the shader that writes the arguments. Push blocks mirror
// the shaders (vision::Tvl1CountPush, vision::Tvl1GatePush).
struct CountPush {
  int32_t count;
};
struct GatePush {
  int32_t mode, count;
  float threshold;
  uint32_t args_offset, groups_x, groups_y, counter, steps;
};

class Indirect : public test::GpuTest {
 protected:
  static constexpr uint32_t kLocal = 64;
  static constexpr int kCount = 1000;
  void SetUp() override {
    GpuTest::SetUp();
    unpack_ = gpu::Kernel(ctx(), gpu::KernelDesc{.shader = gpu::ShaderId::tvl1_unpack, .buffers = 3,
                                                 .push_bytes = sizeof(CountPush), .local_size = {kLocal, 1, 1}});
    gate_ = gpu::Kernel(ctx(), gpu::KernelDesc{.shader = gpu::ShaderId::tvl1_gate, .buffers = 3,
                                               .push_bytes = sizeof(GatePush), .local_size = {kLocal, 1, 1}});
    std::vector<float> src(2 * kCount);
    std::iota(src.begin(), src.end(), 1.0f);
    src_ = Buffer(ctx(), src.size() * 4);
    gpu::upload(ctx(), src_, std::span<const float>(src));
    u_ = Buffer(ctx(), kCount * 4);
    v_ = Buffer(ctx(), kCount * 4);
    args_ = Buffer(ctx(), 8 * 4);
    counters_ = Buffer(ctx(), 4);
    partials_ = Buffer(ctx(), 4 * 4);
    std::vector<float> sums{0.25f, 0.25f, 0.0f, 0.0f};  // sum 0.5
    gpu::upload(ctx(), partials_, std::span<const float>(sums));
  }
  // How many of u's entries the work wrote (the rest keep the fill value -1).
  int written() {
    std::vector<float> u(kCount);
    gpu::download(ctx(), u_, std::span<float>(u));
    int n = 0;
    for (int i = 0; i < kCount; ++i) {
      if (u[size_t(i)] == -1.0f) continue;
      EXPECT_EQ(u[size_t(i)], float(2 * i + 1)) << "at " << i;
      ++n;
    }
    return n;
  }
  void clear_outputs(gpu::CommandList& cmd) {
    cmd.fill(u_, std::bit_cast<uint32_t>(-1.0f));
    cmd.fill(v_, std::bit_cast<uint32_t>(-1.0f));
    // outputs filled, written by the work below
    cmd.barrier(gpu::Hazard::TransferToCompute);
  }
  gpu::Kernel unpack_, gate_;
  Buffer src_, u_, v_, args_, counters_, partials_;
};

TEST_F(Indirect, GroupCountsWrittenByTheCpu) {
  const uint32_t args[8] = {0, 0, 0, 0, 3, 1, 1, 0};  // second command at byte 16: 3 groups
  gpu::upload(ctx(), args_, args, sizeof(args));
  ctx().submit_and_wait([&](gpu::CommandList& cmd) {
    clear_outputs(cmd);
    cmd.dispatch_indirect(unpack_, {src_, u_, v_}, args_, 16, CountPush{kCount});
  });
  EXPECT_EQ(written(), 3 * int(kLocal));
}

TEST_F(Indirect, GroupCountsWrittenByAShader) {
  gpu::upload(ctx(), args_, std::vector<uint32_t>(8, 0).data(), 32);
  ctx().submit_and_wait([&](gpu::CommandList& cmd) {
    clear_outputs(cmd);
    // mode 0 (arm): args[4..6] = {5, 1, 1}
    cmd.dispatch(gate_, {partials_, args_, counters_}, {1, 1, 1},
                 GatePush{.mode = 0, .count = 4, .threshold = 0, .args_offset = 4, .groups_x = 5, .groups_y = 1,
                          .counter = 0, .steps = 0});
    // dispatch arguments written by the shader, read by the indirect dispatch
    cmd.barrier(gpu::Hazard::ComputeToIndirect);
    cmd.dispatch_indirect(unpack_, {src_, u_, v_}, args_, 16, CountPush{kCount});
  });
  EXPECT_EQ(written(), 5 * int(kLocal));
}

TEST_F(Indirect, CountsZeroedOnTheGpuSkipTheWork) {
  for (float threshold : {0.4f, 0.6f}) {  // the partial sums add up to 0.5
    SCOPED_TRACE(testing::Message() << "threshold " << threshold);
    ctx().submit_and_wait([&](gpu::CommandList& cmd) {
      clear_outputs(cmd);
      GatePush push{.mode = 0, .count = 4, .threshold = threshold, .args_offset = 0, .groups_x = 2, .groups_y = 1,
                    .counter = 0, .steps = 7};
      cmd.dispatch(gate_, {partials_, args_, counters_}, {1, 1, 1}, push);
      // dispatch arguments armed, read by the next gate
      cmd.barrier(gpu::Hazard::ComputeToIndirect);
      push.mode = 1;  // check: zero the arguments when the sum is <= threshold
      cmd.dispatch(gate_, {partials_, args_, counters_}, {1, 1, 1}, push);
      // dispatch arguments maybe zeroed, read by the indirect dispatch
      cmd.barrier(gpu::Hazard::ComputeToIndirect);
      cmd.dispatch_indirect(unpack_, {src_, u_, v_}, args_, 0, CountPush{kCount});
    });
    EXPECT_EQ(written(), threshold > 0.5f ? 0 : 2 * int(kLocal));
    uint32_t counter = 0;
    gpu::download(ctx(), counters_, &counter, 4);
    EXPECT_EQ(counter, 7u);  // the check counts the steps of the chunk that ran before it
  }
}

}  // namespace

// A dry CommandList (KernelPlan) notes what a recording dispatches and records nothing; build_kernels
// with the plan builds those kernels only, and a real recording of a declared kernel that was never
// built throws instead of binding a null pipeline.
TEST_F(Indirect, PlanBuildsOnlyTheDispatchedKernels) {
  auto declare = [&](gpu::ShaderId id, uint32_t push) {
    return gpu::Kernel::declare(ctx(), gpu::KernelDesc{.shader = id, .buffers = 3, .push_bytes = push,
                                                       .local_size = {kLocal, 1, 1}});
  };
  gpu::Kernel unpack = declare(gpu::ShaderId::tvl1_unpack, sizeof(CountPush));
  gpu::Kernel gate = declare(gpu::ShaderId::tvl1_gate, sizeof(GatePush));
  EXPECT_TRUE(unpack.declared());
  EXPECT_FALSE(unpack.built());
  EXPECT_EQ(unpack.local_size()[0], kLocal);  // what recording needs is there before the pipeline

  ctx().submit_and_wait([&](gpu::CommandList& cmd) { clear_outputs(cmd); });
  gpu::KernelPlan plan;
  gpu::CommandList dry(plan);
  EXPECT_TRUE(dry.dry());
  dry.fill(u_, 0);
  dry.dispatch(unpack, {src_, u_, v_}, gpu::CommandList::cover(unpack, kCount), CountPush{kCount});
  dry.dispatch_indirect(unpack, {src_, u_, v_}, args_, 0, CountPush{kCount});
  EXPECT_EQ(plan.dispatches, 2u);
  EXPECT_EQ(dry.dispatches(), 2u);
  ASSERT_EQ(plan.kernels.size(), 1u);
  EXPECT_TRUE(plan.has(unpack));
  EXPECT_FALSE(plan.has(gate));
  EXPECT_EQ(written(), 0);  // nothing ran: u still holds the -1 of the fill before, not 0 or 2i + 1

  std::vector<gpu::Kernel*> both{&unpack, &gate};
  EXPECT_EQ(gpu::build_kernels(ctx(), both, &plan), 1u);
  EXPECT_TRUE(unpack.built());
  EXPECT_FALSE(gate.built());
  EXPECT_EQ(gpu::built_count(both), 1u);
  EXPECT_EQ(gpu::build_kernels(ctx(), both, &plan), 0u);  // already built

  ctx().submit_and_wait([&](gpu::CommandList& cmd) {
    clear_outputs(cmd);
    cmd.dispatch(unpack, {src_, u_, v_}, gpu::CommandList::cover(unpack, kCount), CountPush{kCount});
  });
  EXPECT_EQ(written(), kCount);
  EXPECT_THROW(ctx().submit_and_wait([&](gpu::CommandList& cmd) {
    cmd.dispatch(gate, {partials_, args_, counters_}, {1, 1, 1}, GatePush{});
  }), Error);
}
