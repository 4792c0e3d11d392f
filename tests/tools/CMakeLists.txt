# `mrnav calibrate` (rendered views with a known camera, OpenCV's sample chessboards, imported OpenCV and
# ROS files) and the Debian package (tools/run package; tests/tools/check-package).
mrnav_add_test(test_calibrate SOURCES test_calibrate.cpp
               LIBS mrnav_core mrnav_ego opencv_core opencv_imgcodecs opencv_aruco nlohmann_json::nlohmann_json
               LABELS cli calibrate)
add_dependencies(test_calibrate mrnav)

# The Debian package: built by cpack from this (already built) tree and checked from a throwaway root;
# what it checks and what it does not is at the top of check-package.sh. Its paths are the package's
# only with the prefix /usr, which tools/run configures; another prefix gets no such test.
if(CMAKE_INSTALL_PREFIX STREQUAL "/usr")
  add_test(NAME package.deb COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check-package.sh ${CMAKE_BINARY_DIR} ${PROJECT_VERSION})
  set_tests_properties(package.deb PROPERTIES LABELS package TIMEOUT 600)
else()
  message(STATUS "package.deb test: only with CMAKE_INSTALL_PREFIX=/usr (tools/run uses it), not ${CMAKE_INSTALL_PREFIX}")
endif()
