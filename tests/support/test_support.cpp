#include "test_support.hpp"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include <sys/wait.h>
#include <random>

#include <fmt/core.h>

#include "mrnav/vision/ref.hpp"

namespace mrnav::test {

gpu::Context& context() {
  static gpu::Context* ctx = [] {
    const char* v = std::getenv("MRNAV_VALIDATION");
    const bool validation = !(v && std::string(v) == "0");
    return new gpu::Context(gpu::ContextOptions{.validation = validation, .quiet = true});
  }();
  return *ctx;
}

void GpuTest::SetUp() {
  // Device creation itself must not raise validation messages either.
  errors_before_ = ctx().validation_errors();
}

void GpuTest::TearDown() {
  EXPECT_EQ(ctx().validation_errors(), errors_before_)
      << "Vulkan validation layer reported errors (see the log above)";
}

ImageF random_image(int width, int height, uint32_t seed, float lo, float hi) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> d(lo, hi);
  ImageF img(width, height);
  for (auto& p : img.pixels()) p = d(rng);
  return img;
}

ImageF smooth_random_image(int width, int height, uint32_t seed, double sigma, float lo, float hi) {
  ImageF img = vision::ref::gaussian(random_image(width, height, seed, 0.0f, 1.0f), sigma);
  float mn = 1e30f, mx = -1e30f;
  for (float p : img.pixels()) mn = std::min(mn, p), mx = std::max(mx, p);
  const float span = mx > mn ? mx - mn : 1.0f;
  for (auto& p : img.pixels()) p = lo + (p - mn) / span * (hi - lo);
  return img;
}

::testing::AssertionResult images_near(const ImageF& gpu, const ImageF& ref, Tolerance tol) {
  if (!gpu.same_size(ref))
    return ::testing::AssertionFailure() << "size " << gpu.width() << "x" << gpu.height() << " vs reference "
                                         << ref.width() << "x" << ref.height();
  double max_abs = 0, max_rel = 0;
  size_t bad = 0;
  int first_x = -1, first_y = -1;
  double first_g = 0, first_r = 0;
  for (int y = 0; y < ref.height(); ++y)
    for (int x = 0; x < ref.width(); ++x) {
      const double g = gpu(x, y), r = ref(x, y);
      const double e = std::abs(g - r);
      const double rel = e / std::max(std::abs(r), 1e-12);
      const bool ok = std::isfinite(g) && e <= tol.abs + tol.rel * std::abs(r);
      if (std::isfinite(e)) max_abs = std::max(max_abs, e), max_rel = std::max(max_rel, rel);
      if (!ok) {
        if (bad == 0) first_x = x, first_y = y, first_g = g, first_r = r;
        ++bad;
      }
    }
  const std::string report = fmt::format("{}x{}: max abs error {:.3g}, max rel error {:.3g}, {} mismatches",
                                         ref.width(), ref.height(), max_abs, max_rel, bad);
  if (bad == 0) return ::testing::AssertionSuccess() << report;
  return ::testing::AssertionFailure() << report
                                       << fmt::format("; first bad pixel ({}, {}): shader {:.9g}, reference {:.9g} "
                                                      "(tolerance abs {:g} + rel {:g})",
                                                      first_x, first_y, first_g, first_r, tol.abs, tol.rel);
}

std::optional<std::filesystem::path> data_dir() {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (const char* env = std::getenv("MRNAV_DATA"); env && *env && fs::is_directory(env, ec)) return fs::path(env);
  fs::path p = fs::path(MRNAV_SOURCE_DIR) / ".." / "shared" / "data";
  if (fs::is_directory(p, ec)) return fs::weakly_canonical(p, ec);
  return std::nullopt;
}

std::optional<std::filesystem::path> data_file(const std::string& relative) {
  auto d = data_dir();
  if (!d) return std::nullopt;
  std::error_code ec;
  auto p = *d / relative;
  if (!std::filesystem::exists(p, ec)) return std::nullopt;
  return p;
}

std::filesystem::path scratch_dir() {
  namespace fs = std::filesystem;
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = info ? fmt::format("{}.{}", info->test_suite_name(), info->name()) : "mrnav-test";
  for (auto& c : name)
    if (c == '/') c = '_';
  // MRNAV_SCRATCH_TAG gives a second ctest entry of the same binary (gpu.discrete_path.*) its own
  // folders, so that the two can run side by side under ctest -j. Kept short: the daemon tests bind
  // Unix sockets in these folders (108 bytes at most).
  const char* tag = std::getenv("MRNAV_SCRATCH_TAG");
  fs::path dir = fs::temp_directory_path() / (std::string("mrnav-tests") + (tag ? tag : "")) / name;
  std::error_code ec;
  fs::remove_all(dir, ec);
  fs::create_directories(dir);
  return dir;
}

std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

CliResult run_mrnav(const std::filesystem::path& dir, const std::string& args) {
  const std::filesystem::path out = dir / "stdout.txt", err = dir / "stderr.txt";
  const std::string cmd = std::string(MRNAV_BINARY_DIR) + "/bin/mrnav --log-level warn " + args + " > " + out.string() +
                          " 2> " + err.string();
  const int raw = std::system(cmd.c_str());
  CliResult r;
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}

}  // namespace mrnav::test
