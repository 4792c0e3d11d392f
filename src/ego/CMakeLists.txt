mrnav_add_library(mrnav_ego
  SOURCES bases.cpp camera_model.cpp motion.cpp egomotion.cpp pyramid.cpp sequence.cpp depth.cpp pipeline.cpp ref/ego_ref.cpp
  PUBLIC mrnav_vision mrnav_core)
