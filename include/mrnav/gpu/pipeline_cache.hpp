#pragma once
// The Vulkan pipeline cache kept on disk between runs, so that a program's start does not compile every
// kernel again. One file per device (named by its pipeline-cache UUID), written at exit through a
// temporary file and a rename (never half-written), and read back only when its header names this
// device, driver and cache version; anything else starts an empty cache that replaces the file.
//
// Where (the first that is set):
//   $MRNAV_PIPELINE_CACHE   a directory; "off" keeps no file (an in-memory cache only)
//   $CACHE_DIRECTORY        systemd's CacheDirectory= (mrnavd's unit): <it>/pipelines
//   $XDG_CACHE_HOME/mrnav, else $HOME/.cache/mrnav
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "mrnav/gpu/vk.hpp"

namespace mrnav::gpu {

// What became of the file when a Context started.
enum class CacheLoad {
  Off,       // no file is kept (MRNAV_PIPELINE_CACHE=off, or no home and no cache directory)
  Missing,   // no file yet: a cold start
  Loaded,    // the file matched the device and was loaded: a warm start
  Mismatch,  // written by another device, driver or cache version: rebuilt
  Corrupt,   // shorter than its header or not a pipeline cache: rebuilt
};
const char* to_string(CacheLoad c);

// The directory from the environment, as above; empty when no file is kept.
std::filesystem::path pipeline_cache_dir();

// The file for a device in `dir`: pipelines-<vendor>-<device>-<uuid>.bin.
std::filesystem::path pipeline_cache_file(const std::filesystem::path& dir, const vk::PhysicalDeviceProperties& props);

// Whether `data` is a pipeline cache this device will take (VkPipelineCacheHeaderVersionOne: header size,
// version one, vendor and device id, pipeline-cache UUID).
CacheLoad check_pipeline_cache(std::span<const uint8_t> data, const vk::PhysicalDeviceProperties& props);

// Writes `data` to `file` through a temporary file of this process and a rename; creates the directory. Throws core's Error
// naming the file on failure.
void write_pipeline_cache(const std::filesystem::path& file, std::span<const uint8_t> data);

}  // namespace mrnav::gpu
