# Warnings and sanitizers are INTERFACE targets linked PRIVATE, never global flags.
add_library(mrnav_warnings INTERFACE)
target_compile_options(mrnav_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wcast-align -Woverloaded-virtual
  -Wimplicit-fallthrough -Wno-missing-field-initializers
  $<$<CXX_COMPILER_ID:GNU>:-Wno-psabi>)

add_library(mrnav_sanitizers INTERFACE)
if(MRNAV_SANITIZE)
  target_compile_options(mrnav_sanitizers INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer)
  target_link_options(mrnav_sanitizers INTERFACE -fsanitize=address,undefined)
endif()
if(MRNAV_TSAN)
  if(MRNAV_SANITIZE)
    message(FATAL_ERROR "MRNAV_TSAN and MRNAV_SANITIZE cannot be combined (ThreadSanitizer excludes ASan)")
  endif()
  target_compile_options(mrnav_sanitizers INTERFACE -fsanitize=thread -fno-omit-frame-pointer)
  target_link_options(mrnav_sanitizers INTERFACE -fsanitize=thread)
endif()

# Shorthand for an area library: mrnav_add_library(name SOURCES ... DEPS ...)
function(mrnav_add_library name)
  cmake_parse_arguments(arg "" "" "SOURCES;PUBLIC;PRIVATE" ${ARGN})
  add_library(${name} STATIC ${arg_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR}/include)
  target_link_libraries(${name} PUBLIC ${arg_PUBLIC} PRIVATE ${arg_PRIVATE} mrnav_warnings mrnav_sanitizers)
  set_target_properties(${name} PROPERTIES POSITION_INDEPENDENT_CODE ON)
endfunction()

# clang older than 16 cannot use libstdc++ 12's <expected> (it needs conditionally trivial special
# members, P0848); mrnav's stand-in is force-included there so that the clang build (fuzzing) compiles.
# Everything that links mrnav_warnings gets it.
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 16)
  target_compile_options(mrnav_warnings INTERFACE "SHELL:-include ${CMAKE_CURRENT_LIST_DIR}/clang14_expected.hpp")
endif()
