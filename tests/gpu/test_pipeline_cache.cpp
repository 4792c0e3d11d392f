// The pipeline cache on disk: saved at exit, loaded at the next start when it is this device's, rebuilt
// when it is another device's or not a cache at all, never kept with MRNAV_PIPELINE_CACHE=off.
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <unistd.h>

#include "mrnav/core/error.hpp"
#include "mrnav/gpu/context.hpp"
#include "mrnav/gpu/kernel.hpp"
#include "mrnav/gpu/pipeline_cache.hpp"
#include "mrnav/gpu/shader_registry.hpp"

using namespace mrnav;
namespace fs = std::filesystem;

namespace {

std::vector<uint8_t> read_all(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_all(const fs::path& p, const std::vector<uint8_t>& data) {
  fs::create_directories(p.parent_path());
  std::ofstream out(p, std::ios::binary);
  out.write(reinterpret_cast<const char*>(data.data()), std::streamsize(data.size()));
}

// A pipeline cache of `bytes` bytes whose header (VkPipelineCacheHeaderVersionOne) says the given
// version and device id, with this device's vendor and UUID, then `fill` bytes.
std::vector<uint8_t> cache_with_header(const vk::PhysicalDeviceProperties& props, size_t bytes, uint32_t version,
                                       uint32_t device_id, uint8_t fill = 0) {
  std::vector<uint8_t> data(bytes, fill);
  const uint32_t header[4] = {32, version, props.vendorID, device_id};
  std::memcpy(data.data(), header, sizeof header);
  std::memcpy(data.data() + 16, props.pipelineCacheUUID.data(), VK_UUID_SIZE);
  return data;
}

// A fresh cache directory per test, named in MRNAV_PIPELINE_CACHE for the Contexts the test makes.
class PipelineCache : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("mrnav-pipeline-cache-" + std::to_string(::getpid()) + "-" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    ::setenv("MRNAV_PIPELINE_CACHE", dir_.c_str(), 1);
  }
  void TearDown() override {
    ::unsetenv("MRNAV_PIPELINE_CACHE");
    fs::remove_all(dir_);
  }
  static gpu::Context make() { return gpu::Context(gpu::ContextOptions{.quiet = true}); }
  // Builds one kernel, so that the cache has a pipeline to keep.
  static void build_a_kernel(const gpu::Context& ctx) {
    gpu::Kernel k(ctx, gpu::KernelDesc{.shader = static_cast<gpu::ShaderId>(0), .buffers = 16,
                                       .push_bytes = std::min<uint32_t>(128, ctx.limits().maxPushConstantsSize)});
    EXPECT_NE(k.pipeline(), vk::Pipeline{});
  }
  fs::path dir_;
};

TEST_F(PipelineCache, TheSecondStartLoadsWhatTheFirstSaved) {
  fs::path file;
  {
    gpu::Context a = make();
    EXPECT_EQ(a.pipeline_cache_load(), gpu::CacheLoad::Missing);
    file = a.pipeline_cache_file();
    EXPECT_EQ(file.parent_path(), dir_);
    build_a_kernel(a);
  }
  ASSERT_TRUE(fs::exists(file)) << file;
  gpu::Context b = make();
  EXPECT_EQ(gpu::check_pipeline_cache(read_all(file), b.physical_device().getProperties()), gpu::CacheLoad::Loaded);
  EXPECT_EQ(b.pipeline_cache_load(), gpu::CacheLoad::Loaded);
  build_a_kernel(b);
  // No file left half-written beside it.
  size_t entries = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir_)) ++entries;
  EXPECT_EQ(entries, 1u);
}

TEST_F(PipelineCache, AnotherDevicesFileIsRebuiltForThisOne) {
  fs::path file;
  vk::PhysicalDeviceProperties props;
  {
    gpu::Context a = make();
    props = a.physical_device().getProperties();
    file = a.pipeline_cache_file();
  }
  // Version-one header of another device id with this device's UUID, then some bytes.
  const std::vector<uint8_t> other = cache_with_header(props, 64, VK_PIPELINE_CACHE_HEADER_VERSION_ONE, props.deviceID + 1, 0xab);
  write_all(file, other);
  EXPECT_EQ(gpu::check_pipeline_cache(other, props), gpu::CacheLoad::Mismatch);
  {
    gpu::Context b = make();
    EXPECT_EQ(b.pipeline_cache_load(), gpu::CacheLoad::Mismatch);
    build_a_kernel(b);
  }
  EXPECT_EQ(gpu::check_pipeline_cache(read_all(file), props), gpu::CacheLoad::Loaded);
  // Another UUID (another driver build) is a mismatch too.
  std::vector<uint8_t> uuid = read_all(file);
  uuid[16] ^= 0xff;
  EXPECT_EQ(gpu::check_pipeline_cache(uuid, props), gpu::CacheLoad::Mismatch);
}

TEST_F(PipelineCache, WhatIsNotACacheIsRebuilt) {
  vk::PhysicalDeviceProperties props;
  fs::path file;
  {
    gpu::Context a = make();
    props = a.physical_device().getProperties();
    file = a.pipeline_cache_file();
  }
  const std::vector<uint8_t> short_file(10, 0);
  EXPECT_EQ(gpu::check_pipeline_cache(short_file, props), gpu::CacheLoad::Corrupt);
  const std::vector<uint8_t> version_two = cache_with_header(props, 48, 2, props.deviceID);
  EXPECT_EQ(gpu::check_pipeline_cache(version_two, props), gpu::CacheLoad::Corrupt);
  std::vector<uint8_t> long_header = version_two;
  const uint32_t too_long[2] = {4096, VK_PIPELINE_CACHE_HEADER_VERSION_ONE};
  std::memcpy(long_header.data(), too_long, sizeof too_long);
  EXPECT_EQ(gpu::check_pipeline_cache(long_header, props), gpu::CacheLoad::Corrupt);

  write_all(file, short_file);
  {
    gpu::Context b = make();
    EXPECT_EQ(b.pipeline_cache_load(), gpu::CacheLoad::Corrupt);
    build_a_kernel(b);
  }
  EXPECT_EQ(gpu::check_pipeline_cache(read_all(file), props), gpu::CacheLoad::Loaded);
}

TEST_F(PipelineCache, OffKeepsNoFile) {
  ::setenv("MRNAV_PIPELINE_CACHE", "off", 1);
  {
    gpu::Context a = make();
    EXPECT_EQ(a.pipeline_cache_load(), gpu::CacheLoad::Off);
    EXPECT_TRUE(a.pipeline_cache_file().empty());
    build_a_kernel(a);
  }
  EXPECT_FALSE(fs::exists(dir_));
}

TEST(PipelineCacheDir, FollowsTheEnvironmentInOrder) {
  ::setenv("MRNAV_PIPELINE_CACHE", "/x/own", 1);
  ::setenv("CACHE_DIRECTORY", "/var/cache/mrnavd:/var/cache/other", 1);
  ::setenv("XDG_CACHE_HOME", "/x/xdg", 1);
  EXPECT_EQ(gpu::pipeline_cache_dir(), fs::path("/x/own"));
  ::unsetenv("MRNAV_PIPELINE_CACHE");
  EXPECT_EQ(gpu::pipeline_cache_dir(), fs::path("/var/cache/mrnavd/pipelines"));
  ::unsetenv("CACHE_DIRECTORY");
  EXPECT_EQ(gpu::pipeline_cache_dir(), fs::path("/x/xdg/mrnav"));
  ::unsetenv("XDG_CACHE_HOME");
  const char* home = std::getenv("HOME");
  if (home && *home) {
    EXPECT_EQ(gpu::pipeline_cache_dir(), fs::path(home) / ".cache" / "mrnav");
  }
}

TEST(PipelineCacheDir, AnUnwritableDirectoryIsAnErrorNamingIt) {
  const fs::path blocker = fs::temp_directory_path() / ("mrnav-cache-blocker-" + std::to_string(::getpid()));
  { std::ofstream(blocker) << "a file where the directory would go"; }
  try {
    gpu::write_pipeline_cache(blocker / "pipelines.bin", std::vector<uint8_t>(40, 0));
    ADD_FAILURE() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(blocker.string()), std::string::npos) << e.what();
  }
  fs::remove(blocker);
}

}  // namespace
