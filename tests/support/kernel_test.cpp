#include "kernel_test.hpp"

#include <cstdlib>
#include <optional>

#include <fmt/core.h>

namespace mrnav::test {

std::string case_name(const ::testing::TestParamInfo<KernelCase>& info) {
  const KernelCase& c = info.param;
  return fmt::format("{}x{}_{}", c.width, c.height, c.memory == Memory::Staged ? "staged" : "device");
}

std::vector<KernelCase> kernel_cases(const std::vector<std::pair<int, int>>& sizes) {
  std::vector<KernelCase> out;
  for (auto [w, h] : sizes)
    for (Memory m : {Memory::Device, Memory::Staged}) out.push_back({w, h, m});
  return out;
}

gpu::Context& context(Memory memory) {
  if (memory == Memory::Device) return context();
  static gpu::Context* staged = [] {
    // The Context reads MRNAV_UNIFIED_MEMORY once, when it is made (gpu/context.hpp); the process's own
    // setting is back in place for everything after.
    const char* old = std::getenv("MRNAV_UNIFIED_MEMORY");
    const std::optional<std::string> saved = old ? std::optional<std::string>(old) : std::nullopt;
    setenv("MRNAV_UNIFIED_MEMORY", "0", 1);
    const char* v = std::getenv("MRNAV_VALIDATION");
    auto* ctx = new gpu::Context(gpu::ContextOptions{.validation = !(v && std::string(v) == "0"), .quiet = true});
    if (saved) setenv("MRNAV_UNIFIED_MEMORY", saved->c_str(), 1);
    else unsetenv("MRNAV_UNIFIED_MEMORY");
    return ctx;
  }();
  return *staged;
}

void KernelTest::SetUp() {
  errors_before_ = ctx().validation_errors();
  if (GetParam().memory == Memory::Staged) ASSERT_FALSE(ctx().unified_memory()) << "the staged Context maps device memory";
}

void KernelTest::TearDown() {
  EXPECT_EQ(ctx().validation_errors(), errors_before_) << "Vulkan validation layer reported errors (see the log above)";
}

gpu::Buffer to_gpu(gpu::Context& ctx, const ImageF& img) {
  gpu::Buffer b(ctx, std::max<size_t>(img.bytes(), 4));
  gpu::upload(ctx, b, img.data(), img.bytes());
  return b;
}

ImageF from_gpu(gpu::Context& ctx, const gpu::Buffer& b, int w, int h) {
  ImageF img(w, h);
  gpu::download(ctx, b, img.data(), img.bytes());
  return img;
}

::testing::AssertionResult KernelTest::compare(const std::function<ImageF()>& kernel,
                                               const std::function<ImageF()>& twin, Tolerance tol) {
  const ImageF k = kernel();
  const ImageF t = twin();
  if (k.size() == 0 || t.size() == 0) return ::testing::AssertionFailure() << "no output to compare";
  return images_near(k, t, tol);
}

}  // namespace mrnav::test
