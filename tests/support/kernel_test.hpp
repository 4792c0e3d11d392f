#pragma once
// The kernel test harness, in the spirit of ncnn's test_layer: a parameterised suite runs a kernel and
// its CPU twin on a list of cases (an image size in a memory mode) and compares them within a stated
// tolerance; each case is its own test entry ("Sizes/GaussianKernel.MatchesTwin/13x7_staged"), so a
// failure names its size and mode and one case can be run alone (--gtest_filter). docs/testing.md.
//
//   class GradientKernel : public test::KernelTest {};
//   TEST_P(GradientKernel, MatchesTwin) {
//     const ImageF img = test::random_image(width(), height(), seed());
//     EXPECT_TRUE(compare([&] { ...record the kernel, return its output... }, [&] { return ref(img); }, {1e-5, 1e-6}));
//   }
//   MRNAV_KERNEL_CASES(GradientKernel, test::kAwkwardSizes);
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "mrnav/core/image.hpp"
#include "mrnav/gpu/buffer.hpp"
#include "mrnav/gpu/context.hpp"
#include "test_support.hpp"

namespace mrnav::test {

// An image into a new device buffer of ctx (at least one word), and back (through staging where the
// context has it).
gpu::Buffer to_gpu(gpu::Context& ctx, const ImageF& img);
ImageF from_gpu(gpu::Context& ctx, const gpu::Buffer& b, int w, int h);

// Device: the device's own memory (mapped device buffers where it has unified memory, as lavapipe
// does). Staged: device buffers unmapped and every transfer through staging, the discrete-GPU path
// (a second Context made with MRNAV_UNIFIED_MEMORY=0).
enum class Memory { Device, Staged };

struct KernelCase {
  int width = 0, height = 0;
  Memory memory = Memory::Device;
};
// "13x7_device", "641x479_staged": the test entry's name.
std::string case_name(const ::testing::TestParamInfo<KernelCase>& info);
// Every size in both memory modes.
std::vector<KernelCase> kernel_cases(const std::vector<std::pair<int, int>>& sizes);

// The process-wide Context of a memory mode (validation as context()).
gpu::Context& context(Memory memory);

class KernelTest : public ::testing::TestWithParam<KernelCase> {
 protected:
  void SetUp() override;
  void TearDown() override;
  gpu::Context& ctx() { return context(GetParam().memory); }
  int width() const { return GetParam().width; }
  int height() const { return GetParam().height; }
  // A seed that differs between sizes (the same in both memory modes).
  uint32_t seed() const { return uint32_t(3 * width() + height()); }

  // An image into a new device buffer, and back (through staging where the mode has it).
  gpu::Buffer to_gpu(const ImageF& img) { return test::to_gpu(ctx(), img); }
  ImageF from_gpu(const gpu::Buffer& b, int w, int h) { return test::from_gpu(ctx(), b, w, h); }

  // The kernel's output against its twin's: images_near within tol. Either may be empty (an
  // ASSERT failed inside it).
  ::testing::AssertionResult compare(const std::function<ImageF()>& kernel, const std::function<ImageF()>& twin,
                                     Tolerance tol);

 private:
  uint64_t errors_before_ = 0;
};

}  // namespace mrnav::test

// One test entry per case of `sizes` (a vector of {width, height}) in each memory mode.
#define MRNAV_KERNEL_CASES(suite, sizes)                                                                \
  INSTANTIATE_TEST_SUITE_P(Sizes, suite, ::testing::ValuesIn(::mrnav::test::kernel_cases(sizes)), \
                           ::mrnav::test::case_name)
