#pragma once
// Shared test support: the GPU fixture (one Context per test process, validation layers on, a
// validation message fails the test), the shader-vs-reference comparison with its report, fixed-seed
// images at awkward sizes, and the path to the shared real data.
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "mrnav/core/image.hpp"
#include "mrnav/gpu/context.hpp"

namespace mrnav::test {

// The process-wide test Context (validation on unless MRNAV_VALIDATION=0).
gpu::Context& context();

class GpuTest : public ::testing::Test {
 protected:
  void SetUp() override;
  void TearDown() override;
  gpu::Context& ctx() { return context(); }

 private:
  uint64_t errors_before_ = 0;
};

// Sizes that hit workgroup tails and borders.
inline const std::vector<std::pair<int, int>> kAwkwardSizes = {{1, 1}, {13, 7}, {127, 129}, {641, 479}};

ImageF random_image(int width, int height, uint32_t seed, float lo = 0.0f, float hi = 255.0f);
// A smooth random image (random image blurred), for warps and gradients that need texture, not noise.
ImageF smooth_random_image(int width, int height, uint32_t seed, double sigma = 2.0, float lo = 0.0f, float hi = 255.0f);

// |gpu - ref| <= abs + rel * |ref| at every pixel. On failure the message gives the max abs and rel
// error, the number of mismatches and the first bad pixel.
struct Tolerance {
  double abs = 1e-5;
  double rel = 1e-5;
};
::testing::AssertionResult images_near(const ImageF& gpu, const ImageF& ref, Tolerance tol);

// The shared data folder: $MRNAV_DATA, else <source>/../shared/data. Empty when neither exists.
std::optional<std::filesystem::path> data_dir();
// Full path of a file under the data folder; fails the test (saying which file) when it is missing:
// the real-data checks are part of the suite, not optional.
#define MRNAV_REQUIRE_DATA(var, relative)                                                    \
  auto var##_opt = ::mrnav::test::data_file(relative);                                       \
  if (!var##_opt) GTEST_FAIL() << "shared data not found: " << (relative)                    \
                               << " (set MRNAV_DATA to the shared data folder)";             \
  const std::filesystem::path var = *var##_opt
std::optional<std::filesystem::path> data_file(const std::string& relative);

// A scratch directory unique to the running test, removed at the start of each use.
std::filesystem::path scratch_dir();

// A file's whole contents ("" when it cannot be read).
std::string slurp(const std::filesystem::path& p);

// Runs the built `mrnav --log-level warn ARGS` through the shell; stdout and stderr go through files
// in dir.
struct CliResult {
  int status = -1;  // exit status, -1 when it did not exit normally
  std::string out, err;
};
CliResult run_mrnav(const std::filesystem::path& dir, const std::string& args);

}  // namespace mrnav::test
