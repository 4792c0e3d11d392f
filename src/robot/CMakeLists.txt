mrnav_add_library(mrnav_robot
  SOURCES arcos.cpp stream.cpp arcos_client.cpp sonar.cpp
  PUBLIC mrnav_core Eigen3::Eigen)

if(MRNAV_FUZZ)
  add_subdirectory(fuzz)
endif()
