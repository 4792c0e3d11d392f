# Thin executables over the area libraries. Subcommands of `mrnav` are tools/mrnav/cmd_*.cpp.
file(GLOB mrnav_cli_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/mrnav/*.cpp)
add_executable(mrnav ${mrnav_cli_sources})
target_link_libraries(mrnav PRIVATE mrnav_cli_libs mrnav_cli11 nlohmann_json::nlohmann_json mrnav_warnings mrnav_sanitizers)
target_link_libraries(mrnav PRIVATE opencv_aruco opencv_calib3d opencv_imgcodecs opencv_imgproc opencv_core)  # mrnav calibrate
target_compile_definitions(mrnav PRIVATE MRNAV_VERSION_STRING="${PROJECT_VERSION}")
install(TARGETS mrnav RUNTIME DESTINATION bin)

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/mrnavd/CMakeLists.txt)
  add_subdirectory(mrnavd)
endif()
