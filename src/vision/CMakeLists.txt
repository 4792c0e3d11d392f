mrnav_add_library(mrnav_vision
  SOURCES image_ops.cpp tvl1.cpp tvl1_params.cpp flow_peers.cpp ref/image_ref.cpp ref/tvl1_ref.cpp
  PUBLIC mrnav_gpu mrnav_core Eigen3::Eigen
  PRIVATE opencv_core opencv_imgproc opencv_video opencv_optflow)
