# One library per area (docs/architecture.md), in dependency order: each uses only those above it in
# this list, which tools/check-layers (the ctest entry `layers`) checks:
#   core   images, files, config, logs, geometry            mrnav_core
#   gpu    Vulkan compute core                              mrnav_gpu
#   vision image kernels, TV-L1 flow                         mrnav_vision
#   ego    basis-flow egomotion, rotational subtraction, inverse depth   mrnav_ego
#   match  occupancy grids, Fast Line Finder, SME, PMHT      mrnav_match
#   robot  ARCOS protocol, Pioneer driver, byte streams      mrnav_robot
#   sim    scenes, renderer, simulated Pioneer               mrnav_sim
#   daemon sources, pipeline threads, controller, motor      mrnav_daemon
#   nav    controller, goals, pathways, the simulated mission   mrnav_nav
set(mrnav_areas core gpu vision ego match robot sim daemon nav)
foreach(area ${mrnav_areas})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/CMakeLists.txt)
    add_subdirectory(${area})
  endif()
endforeach()

# Everything the `mrnav` tool and mrnavd link.
add_library(mrnav_cli_libs INTERFACE)
foreach(area ${mrnav_areas})
  if(TARGET mrnav_${area})
    target_link_libraries(mrnav_cli_libs INTERFACE mrnav_${area})
  endif()
endforeach()
