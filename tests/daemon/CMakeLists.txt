mrnav_add_test(test_daemon_units
  SOURCES test_handoff.cpp test_config.cpp test_motor.cpp test_sources.cpp test_stats.cpp
  LIBS mrnav_pipeline mrnav_fake_pioneer LABELS daemon)
mrnav_add_test(test_gpu_stage SOURCES test_gpu_stage.cpp LIBS mrnav_pipeline LABELS daemon shader)
# The frame path's one error type: every stage's failure, GPU to robot packets, as mrnav::Expected.
mrnav_add_test(test_frame_errors SOURCES test_frame_errors.cpp LIBS mrnav_pipeline LABELS daemon)

# The Kinect source under Debian's fakenect: the probe runs in a child process with fakenect's
# libfreenect in place of the real one.
add_executable(kinect_probe kinect_probe.cpp)
target_link_libraries(kinect_probe PRIVATE mrnav_pipeline mrnav_warnings)
set_target_properties(kinect_probe PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
mrnav_add_test(test_kinect SOURCES test_kinect.cpp LIBS mrnav_core LABELS daemon)
target_compile_definitions(test_kinect PRIVATE KINECT_PROBE="$<TARGET_FILE:kinect_probe>")
add_dependencies(test_kinect kinect_probe)

# mrnavd end to end (the binary, spawned) and the daemon core in process.
mrnav_add_test(test_mrnavd SOURCES test_mrnavd.cpp LIBS mrnav_daemon mrnav_fake_pioneer LABELS daemon SERIAL)
# The ThreadSanitizer run (tools/run tsan) runs only the in-process tests: it need not build mrnavd and
# every library it links.
if(NOT MRNAV_TSAN)
  add_dependencies(test_mrnavd mrnavd mrnavd-stop-robot)
endif()

# The shipped systemd unit passes `systemd-analyze verify` (with ExecStart pointing at this build's
# mrnavd, since the unit's /usr/local/bin/mrnavd exists only once installed).
find_program(SYSTEMD_ANALYZE systemd-analyze)
if(SYSTEMD_ANALYZE)
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/config/mrnavd.service)
  file(READ ${PROJECT_SOURCE_DIR}/config/mrnavd.service unit)
  string(REPLACE "/usr/local/bin/mrnavd" "${CMAKE_BINARY_DIR}/bin/mrnavd" unit "${unit}")  # and mrnavd-stop-robot
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/verify/mrnavd.service "${unit}")
  add_test(NAME mrnavd.service.verify COMMAND ${SYSTEMD_ANALYZE} verify ${CMAKE_CURRENT_BINARY_DIR}/verify/mrnavd.service)
  set_tests_properties(mrnavd.service.verify PROPERTIES LABELS daemon FAIL_REGULAR_EXPRESSION "mrnavd|rror|arning")
endif()

# The motor thread's sonar guard against the simulated Pioneer (driver, motor loop, ARCOS server).
mrnav_add_test(test_sonar_guard SOURCES test_sonar_guard.cpp LIBS mrnav_pipeline mrnav_sim LABELS daemon sim)
# A session killed while driving, then a new one: zero motion from its first packet (simulated Pioneer).
mrnav_add_test(test_restart SOURCES test_restart.cpp LIBS mrnav_robot mrnav_sim LABELS daemon robot sim)
