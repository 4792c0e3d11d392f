#pragma once
// gpu::Context owns the Vulkan instance, the chosen device, its compute queue and a command pool for
// one-shot work. Everything else in mrnav::gpu borrows a Context and must be destroyed before it.
//
// Thread contract: a Context is created and destroyed on one thread. queue submission goes through
// submit() / submit_and_wait(), which serialise on an internal mutex, so the GPU thread and a test may
// share it. Device choice (logged once at info level):
//   1. ContextOptions::device_name, else $MRNAV_DEVICE: case-insensitive substring of the device name
//      (or its index as printed by `mrnav devices`); no match is an InputError listing the devices;
//   2. otherwise the first discrete GPU, then integrated, then virtual, then a CPU device (lavapipe).
// Validation: ContextOptions::validation, else $MRNAV_VALIDATION=1 turns on VK_LAYER_KHRONOS_validation;
// every validation error is logged and counted (validation_errors()); tests fail on a non-zero count.
#include <atomic>
#include <cstdint>
#include <functional>
#include <iterator>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "mrnav/gpu/pipeline_cache.hpp"
#include "mrnav/gpu/vk.hpp"

namespace mrnav::gpu {

class CommandList;

// The texel formats kernels bind buffers as (GLSL imageBuffer r32f, r32ui, r32i, rg32f, rgba32f): the
// Vulkan format, its size in bytes and its SPIR-V ImageFormat code. Every Buffer holds a view of each
// that the device supports (Buffer::texel_view); gpu::shader_bindings reads shaders' formats from it.
struct TexelFormat {
  vk::Format format;
  uint32_t bytes;
  uint32_t spirv;
};
inline constexpr TexelFormat kTexelFormats[] = {{vk::Format::eR32Sfloat, 4, 3},
                                                {vk::Format::eR32Uint, 4, 33},
                                                {vk::Format::eR32Sint, 4, 24},
                                                {vk::Format::eR32G32Sfloat, 8, 6},
                                                {vk::Format::eR32G32B32A32Sfloat, 16, 1}};
inline constexpr size_t kTexelFormatCount = std::size(kTexelFormats);

struct ContextOptions {
  std::string device_name;          // empty: $MRNAV_DEVICE, then automatic choice
  std::optional<bool> validation;   // unset: $MRNAV_VALIDATION
  bool quiet = false;               // do not log the device choice
};

struct DeviceInfo {
  uint32_t index;
  std::string name;
  std::string type;  // "discrete", "integrated", "virtual", "cpu", "other"
  uint32_t api_version;
};

class Context {
 public:
  explicit Context(const ContextOptions& options = {});
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;
  ~Context();

  // Devices visible to the loader, without creating a Context.
  static std::vector<DeviceInfo> list_devices();

  const std::string& device_name() const { return device_name_; }
  const std::string& device_type() const { return device_type_; }
  bool is_cpu() const { return device_type_ == "cpu"; }
  bool validation_enabled() const { return validation_; }
  uint64_t validation_errors() const { return validation_errors_.load(); }
  uint64_t validation_warnings() const { return validation_warnings_.load(); }

  const vk::raii::Device& device() const { return device_; }
  const vk::raii::PhysicalDevice& physical_device() const { return physical_; }
  uint32_t queue_family() const { return queue_family_; }
  const vk::PhysicalDeviceLimits& limits() const { return limits_; }

  bool has_push_descriptors() const { return push_descriptors_; }
  // shaderStorageImageExtendedFormats enabled (rg32f and other two-channel storage texel buffers).
  bool has_extended_storage_formats() const { return extended_formats_; }
  // The device can use `format` for storage texel buffers (one of kTexelFormats; queried once).
  bool has_storage_texel_format(vk::Format format) const;
  bool has_timestamps() const { return timestamp_valid_bits_ > 0; }
  double timestamp_period_ns() const { return timestamp_period_ns_; }
  // Timestamp marks on (default) or off at run time, for measuring what the profiling costs: while off,
  // CommandList::mark() and the frame ring's query resets record nothing. Takes effect at the next
  // FrameRing::begin(); set it from the thread that records.
  void set_timing(bool on) { timing_.store(on, std::memory_order_relaxed); }
  bool timing() const { return timing_.load(std::memory_order_relaxed) && has_timestamps(); }

  // Memory type index for the given requirements; `want` must all be present, `prefer` are tried first.
  uint32_t memory_type(uint32_t type_bits, vk::MemoryPropertyFlags want,
                       vk::MemoryPropertyFlags prefer = {}) const;
  // True when device-local memory is also host-visible and coherent (lavapipe, integrated GPUs, ReBAR):
  // device buffers are then mapped and written directly, no staging copy. $MRNAV_UNIFIED_MEMORY=0 turns
  // it off (the discrete-GPU path, for testing it on lavapipe).
  bool unified_memory() const { return unified_memory_; }
  // $MRNAV_POISON_BUFFERS=1: new mapped buffers are filled with 0xff bytes (for tests; see gpu::Buffer).
  bool poison_buffers() const { return poison_buffers_; }

  // The pipeline cache every Kernel is created through, loaded from disk at start (gpu/pipeline_cache.hpp)
  // and written back by save_pipeline_cache() and at destruction when kernels were added to it.
  const vk::raii::PipelineCache& pipeline_cache() const { return pipeline_cache_; }
  CacheLoad pipeline_cache_load() const { return cache_load_; }
  const std::filesystem::path& pipeline_cache_file() const { return cache_file_; }
  // Writes the cache now if it grew since it was loaded or last saved (a daemon calls it after setup, so
  // that a later crash keeps it). Logs and carries on when the file cannot be written.
  void save_pipeline_cache();

  // Submits recorded command buffers; serialised across threads. Frame path: no throw.
  Result<> submit(const vk::SubmitInfo& info, vk::Fence fence);
  // Queue submissions and host waits on a fence since the Context was made (the profiler reports them
  // per frame). FrameRing::wait and submit_and_wait count their waits through note_host_wait().
  uint64_t submissions() const { return submissions_.load(std::memory_order_relaxed); }
  uint64_t host_waits() const { return host_waits_.load(std::memory_order_relaxed); }
  void note_host_wait() { host_waits_.fetch_add(1, std::memory_order_relaxed); }
  // Setup and tests: record, submit, wait. Allocates a command buffer per call; never on the frame path.
  void submit_and_wait(const std::function<void(CommandList&)>& record);

 private:
  static VKAPI_ATTR VkBool32 VKAPI_CALL debug_callback(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                                       VkDebugUtilsMessageTypeFlagsEXT types,
                                                       const VkDebugUtilsMessengerCallbackDataEXT* data,
                                                       void* user);

  // Declared in creation order; destroyed in reverse (pool, queue, device, messenger, instance).
  vk::raii::Context loader_;
  vk::raii::Instance instance_{nullptr};
  vk::raii::DebugUtilsMessengerEXT messenger_{nullptr};
  vk::raii::PhysicalDevice physical_{nullptr};
  vk::raii::Device device_{nullptr};
  vk::raii::Queue queue_{nullptr};
  vk::raii::CommandPool oneshot_pool_{nullptr};
  vk::raii::DescriptorPool oneshot_descriptors_{nullptr};
  vk::raii::PipelineCache pipeline_cache_{nullptr};
  std::filesystem::path cache_file_;
  CacheLoad cache_load_ = CacheLoad::Off;
  size_t cache_saved_bytes_ = 0;
  std::mutex cache_mutex_;  // guards cache_saved_bytes_ (save_pipeline_cache from any thread)

  std::mutex queue_mutex_;
  std::mutex oneshot_mutex_;  // guards oneshot_pool_ and oneshot_descriptors_
  std::string device_name_;
  std::string device_type_;
  uint32_t queue_family_ = 0;
  vk::PhysicalDeviceLimits limits_{};
  vk::PhysicalDeviceMemoryProperties memory_{};
  bool validation_ = false;
  bool push_descriptors_ = false;
  bool extended_formats_ = false;
  uint32_t texel_formats_ = 0;  // bit i: kTexelFormats[i] usable for storage texel buffers
  bool unified_memory_ = false;
  bool poison_buffers_ = false;
  uint32_t timestamp_valid_bits_ = 0;
  double timestamp_period_ns_ = 1.0;
  std::atomic<bool> timing_{true};
  std::atomic<uint64_t> validation_errors_{0};
  std::atomic<uint64_t> submissions_{0};
  std::atomic<uint64_t> host_waits_{0};
  std::atomic<uint64_t> validation_warnings_{0};
};

}  // namespace mrnav::gpu
