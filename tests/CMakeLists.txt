# Tests: one directory per area; every GoogleTest case is its own ctest entry (gtest_discover_tests).
find_package(GTest REQUIRED)
include(GoogleTest)

add_library(mrnav_test_support STATIC support/test_support.cpp)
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
