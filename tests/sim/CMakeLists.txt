mrnav_add_test(test_sim
  SOURCES test_scenario.cpp test_generator.cpp test_renderer.cpp test_pioneer.cpp test_sim_pty.cpp
  LIBS mrnav_sim mrnav_vision
  LABELS sim)
