#include "mrnav/gpu/pipeline_cache.hpp"

#include <cstdlib>
#include <cstring>
#include <fstream>
#include <system_error>

#include <unistd.h>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"

namespace mrnav::gpu {

namespace fs = std::filesystem;

const char* to_string(CacheLoad c) {
  switch (c) {
    case CacheLoad::Off: return "off";
    case CacheLoad::Missing: return "cold (no cache file yet)";
    case CacheLoad::Loaded: return "warm";
    case CacheLoad::Mismatch: return "rebuilt (the file was another device's or driver's)";
    case CacheLoad::Corrupt: return "rebuilt (the file was not a pipeline cache)";
  }
  return "?";
}

fs::path pipeline_cache_dir() {
  auto env = [](const char* name) -> std::string {
    const char* v = std::getenv(name);
    return v ? v : "";
  };
  if (const std::string own = env("MRNAV_PIPELINE_CACHE"); !own.empty()) return own == "off" ? fs::path{} : fs::path(own);
  if (const std::string systemd = env("CACHE_DIRECTORY"); !systemd.empty()) {
    // CacheDirectory= may list several, separated by colons: the first is the service's own.
    return fs::path(systemd.substr(0, systemd.find(':'))) / "pipelines";
  }
  if (const std::string xdg = env("XDG_CACHE_HOME"); !xdg.empty()) return fs::path(xdg) / "mrnav";
  if (const std::string home = env("HOME"); !home.empty()) return fs::path(home) / ".cache" / "mrnav";
  return {};
}

fs::path pipeline_cache_file(const fs::path& dir, const vk::PhysicalDeviceProperties& props) {
  std::string uuid;
  for (uint8_t b : props.pipelineCacheUUID) uuid += fmt::format("{:02x}", b);
  return dir / fmt::format("pipelines-{:04x}-{:04x}-{}.bin", props.vendorID, props.deviceID, uuid);
}

CacheLoad check_pipeline_cache(std::span<const uint8_t> data, const vk::PhysicalDeviceProperties& props) {
  constexpr size_t kHeaderBytes = 16 + VK_UUID_SIZE;
  if (data.size() < kHeaderBytes) return CacheLoad::Corrupt;
  auto word = [&](size_t i) {
    uint32_t w;
    std::memcpy(&w, data.data() + 4 * i, 4);
    return w;
  };
  if (word(0) < kHeaderBytes || word(0) > data.size() || word(1) != VK_PIPELINE_CACHE_HEADER_VERSION_ONE)
    return CacheLoad::Corrupt;
  if (word(2) != props.vendorID || word(3) != props.deviceID ||
      std::memcmp(data.data() + 16, props.pipelineCacheUUID.data(), VK_UUID_SIZE) != 0)
    return CacheLoad::Mismatch;
  return CacheLoad::Loaded;
}

void write_pipeline_cache(const fs::path& file, std::span<const uint8_t> data) {
  std::error_code ec;
  fs::create_directories(file.parent_path(), ec);
  if (ec) throw Error(fmt::format("{}: cannot create the pipeline cache directory: {}", file.parent_path().string(), ec.message()));
  // A name of this process's own: two programs saving at once must not write into one file.
  const fs::path tmp = fmt::format("{}.tmp.{}", file.string(), ::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data.data()), std::streamsize(data.size()));
    out.flush();
    if (!out) {
      fs::remove(tmp, ec);
      throw Error(fmt::format("{}: cannot write the pipeline cache", tmp.string()));
    }
  }
  fs::rename(tmp, file, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw Error(fmt::format("{}: cannot replace the pipeline cache: {}", file.string(), ec.message()));
  }
}

}  // namespace mrnav::gpu
