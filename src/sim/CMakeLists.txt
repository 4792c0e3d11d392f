mrnav_add_library(mrnav_sim
  SOURCES scenario.cpp generator.cpp texture.cpp scene.cpp renderer.cpp kinect.cpp robot_model.cpp sequence.cpp arcos_server.cpp pioneer_pty.cpp
  PUBLIC mrnav_robot mrnav_core Eigen3::Eigen
  PRIVATE opencv_core opencv_imgproc opencv_imgcodecs)
