add_executable(mrnavd main.cpp)
target_link_libraries(mrnavd PRIVATE mrnav_cli_libs mrnav_cli11 mrnav_warnings mrnav_sanitizers)
target_compile_definitions(mrnavd PRIVATE
  MRNAV_VERSION_STRING="${PROJECT_VERSION}"
  MRNAVD_DEFAULT_CONFIG="${CMAKE_INSTALL_FULL_SYSCONFDIR}/mrnav/mrnavd.toml")
install(TARGETS mrnavd RUNTIME DESTINATION bin)

# The ExecStopPost= helper: only the TOML reader and the driver, and no library it does not call
# (--as-needed), so that it starts fast.
add_executable(mrnavd-stop-robot stop_robot.cpp)
target_link_libraries(mrnavd-stop-robot PRIVATE mrnav_robot mrnav_core mrnav_warnings mrnav_sanitizers)
target_link_options(mrnavd-stop-robot PRIVATE -Wl,--as-needed)
target_compile_definitions(mrnavd-stop-robot PRIVATE
  MRNAVD_DEFAULT_CONFIG="${CMAKE_INSTALL_PREFIX}/etc/mrnav/mrnavd.toml")
install(TARGETS mrnavd-stop-robot RUNTIME DESTINATION bin)
