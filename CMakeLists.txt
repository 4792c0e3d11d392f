cmake_minimum_required(VERSION 3.25)
project(mrnav VERSION 0.1.0 LANGUAGES CXX)

# mrnav: primate-inspired navigation (Arkin, Dellaert, Srinivasan, Kerwin, SPIE 2013) on Vulkan compute.
# One library per area under src/, thin executables under tools/, tests under tests/.

set(CMAKE_CXX_STANDARD 23)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

if(CMAKE_PROJECT_NAME STREQUAL PROJECT_NAME)
  set(mrnav_top_level ON)
else()
  set(mrnav_top_level OFF)
endif()
option(MRNAV_BUILD_TESTS "Build the test suite and benchmarks" ${mrnav_top_level})
option(MRNAV_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
option(MRNAV_TSAN "Build with ThreadSanitizer (tools/run tsan)" OFF)
option(MRNAV_FUZZ "Build libFuzzer targets (needs clang)" OFF)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(GNUInstallDirs)
include(MrnavDeps)
include(MrnavFlags)
include(MrnavShaders)

add_subdirectory(shaders)
add_subdirectory(src)
add_subdirectory(tools)
add_subdirectory(config)
include(MrnavPackage)

if(MRNAV_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
