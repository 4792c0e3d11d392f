# Tests: one directory per area; every GoogleTest case is its own ctest entry (gtest_discover_tests).
find_package(GTest REQUIRED)
include(GoogleTest)

add_library(mrnav_test_support STATIC support/test_support.cpp support/kernel_test.cpp)
target_include_directories(mrnav_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_compile_definitions(mrnav_test_support PUBLIC MRNAV_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                           MRNAV_BINARY_DIR="${PROJECT_BINARY_DIR}")
target_link_libraries(mrnav_test_support PUBLIC mrnav_vision GTest::gtest GTest::gmock PRIVATE mrnav_warnings)

# mrnav_add_test(<name> SOURCES ... LIBS ... [LABELS ...])
function(mrnav_add_test name)
  # SERIAL: the tests measure real-time behaviour (deadlines in ms), so ctest runs them alone, not beside
  # other tests competing for the two cores.
  cmake_parse_arguments(arg "SERIAL" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${arg_SOURCES})
  target_link_libraries(${name} PRIVATE ${arg_LIBS} mrnav_test_support GTest::gtest_main mrnav_warnings mrnav_sanitizers)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_LIST ${name}_TESTS PROPERTIES TIMEOUT 600)
  # Labels go on after discovery (PROPERTIES cannot carry a list): ctest -L shader, -L sim, ...
  set(label_script ${CMAKE_CURRENT_BINARY_DIR}/${name}_labels.cmake)
  file(WRITE ${label_script}
       "if(${name}_TESTS)\n  set_tests_properties(\${${name}_TESTS} PROPERTIES LABELS \"${arg_LABELS}\" RUN_SERIAL ${arg_SERIAL})\nendif()\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${label_script})
endfunction()

file(GLOB test_areas LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(area ${test_areas})
  if(IS_DIRECTORY ${area} AND EXISTS ${area}/CMakeLists.txt)
    add_subdirectory(${area})
  endif()
endforeach()

# The discrete-GPU memory path on lavapipe: with MRNAV_UNIFIED_MEMORY=0 device buffers are unmapped and
# every upload, download and hand-off goes through staging copies, as on a discrete GPU, where these
# branches would otherwise run first; with MRNAV_POISON_BUFFERS=1 new mapped buffers start as 0xff bytes
# (NaN), as a GPU's garbage, not lavapipe's usually zero pages. The GPU tests again that way
# (test_nav_closed_loop left out: 2 minutes); Core.MemoryOverridesTakeEffect fails if either did not take.
foreach(binary test_gpu test_image_ops test_tvl1_flow test_gpu_stage test_egomotion test_ego_depth test_ego_sequence
        test_ego_sim_sequence test_flf test_nav_flow_grid test_mrnavd test_profile_cli)
  add_test(NAME gpu.discrete_path.${binary} COMMAND ${binary})
  set_tests_properties(gpu.discrete_path.${binary} PROPERTIES
                       ENVIRONMENT "MRNAV_UNIFIED_MEMORY=0;MRNAV_POISON_BUFFERS=1;MRNAV_EXPECT_DISCRETE_PATH=1;MRNAV_SCRATCH_TAG=-dp"
                       LABELS "gpu;discrete_path")
endforeach()
# The daemon's tests measure real-time behaviour: alone, as their own entries are.
set_tests_properties(gpu.discrete_path.test_mrnavd PROPERTIES RUN_SERIAL TRUE)

# The library layers (tools/check-layers): an area that uses one listed after it in src/CMakeLists.txt's
# mrnav_areas fails `layers`; `layers.detects_an_upward_edge` checks against an order with pathways
# below nav (the pathways match against nav's goal and feed its tracker), which must fail.
add_test(NAME layers COMMAND ${PROJECT_SOURCE_DIR}/tools/check-layers)
add_test(NAME layers.detects_an_upward_edge COMMAND ${PROJECT_SOURCE_DIR}/tools/check-layers)
set_tests_properties(layers.detects_an_upward_edge PROPERTIES PASS_REGULAR_EXPRESSION "pathways uses nav, which is above it"
                     ENVIRONMENT "MRNAV_LAYERS=core gpu vision ego match robot sim pipeline pathways nav harness daemon")
set_tests_properties(layers layers.detects_an_upward_edge PROPERTIES LABELS "layout")
