mrnav_add_library(mrnav_ego
  SOURCES bases.cpp camera_model.cpp motion.cpp egomotion.cpp pyramid.cpp sequence.cpp depth.cpp pipeline.cpp two_view.cpp evaluation.cpp ref/ego_ref.cpp
  PUBLIC mrnav_vision mrnav_core
  PRIVATE opencv_core opencv_calib3d opencv_features2d)
