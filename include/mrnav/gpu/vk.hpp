#pragma once
// Vulkan-Hpp with RAII wrappers, and the checked-call macro for the per-frame path (which never throws).
#define VULKAN_HPP_NO_CONSTRUCTORS
#include <vulkan/vulkan_raii.hpp>

#include <string>

#include "mrnav/core/error.hpp"

namespace mrnav::gpu {

// The frame path's one error type under the names the gpu code uses: a GpuError is a mrnav::Failure
// ("<call> failed: <VkResult> at <file>:<line>") and a Result<T> a mrnav::Expected<T>.
using GpuError = Failure;
template <class T = void>
using Result = Expected<T>;

std::string describe_failure(const char* call, VkResult result, const char* file, int line);

}  // namespace mrnav::gpu

// For C-API calls on the frame path: names the call, the VkResult and the place, and returns the error.
#define MRNAV_VK_CHECK(call)                                                                          \
  do {                                                                                                \
    const VkResult mrnav_vk_result_ = (call);                                                         \
    if (mrnav_vk_result_ != VK_SUCCESS)                                                               \
      return ::mrnav::fail(                                                                           \
          ::mrnav::gpu::describe_failure(#call, mrnav_vk_result_, __FILE__, __LINE__));               \
  } while (0)
