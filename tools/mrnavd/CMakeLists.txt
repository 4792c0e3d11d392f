add_executable(mrnavd main.cpp)
target_link_libraries(mrnavd PRIVATE mrnav_cli_libs mrnav_cli11 mrnav_warnings mrnav_sanitizers)
target_compile_definitions(mrnavd PRIVATE
  MRNAV_VERSION_STRING="${PROJECT_VERSION}"
  MRNAVD_DEFAULT_CONFIG="${CMAKE_INSTALL_FULL_SYSCONFDIR}/mrnav/mrnavd.toml")
install(TARGETS mrnavd RUNTIME DESTINATION bin)
