# `mrnav calibrate`: rendered views with a known camera, OpenCV's sample chessboards, imported OpenCV and
# ROS files.
mrnav_add_test(test_calibrate SOURCES test_calibrate.cpp
               LIBS mrnav_core mrnav_ego opencv_core opencv_imgcodecs nlohmann_json::nlohmann_json LABELS cli calibrate)
add_dependencies(test_calibrate mrnav)

