mrnav_add_test(test_arcos SOURCES test_arcos.cpp LIBS mrnav_robot LABELS robot)

# The in-process fake ARCOS server shared by the driver and daemon tests, and a standalone copy of it on a
# pty for trying mrnavd by hand before the simulator is available (build/tests/fake_pioneer), and the step-by-step scripted robot.
add_library(mrnav_fake_pioneer STATIC fake_pioneer.cpp scripted_robot.cpp)
target_include_directories(mrnav_fake_pioneer PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(mrnav_fake_pioneer PUBLIC mrnav_robot GTest::gtest PRIVATE mrnav_warnings mrnav_sanitizers)
add_executable(fake_pioneer fake_pioneer_main.cpp)
target_link_libraries(fake_pioneer PRIVATE mrnav_fake_pioneer mrnav_warnings)
set_target_properties(fake_pioneer PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)

mrnav_add_test(test_pioneer SOURCES test_stream.cpp test_pioneer.cpp test_driver_reliability.cpp test_sonar.cpp
               LIBS mrnav_robot mrnav_fake_pioneer LABELS robot)
