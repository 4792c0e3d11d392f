# Controller, goal files and line registration (fast units), then closed-loop missions in simulation
# (the daemon core against the simulated Pioneer over a pty, on simulated time; test_closed_loop.cpp says
# at which sizes).
mrnav_add_test(test_nav_units SOURCES test_controller.cpp test_goal.cpp test_line_registration.cpp test_line_pixels.cpp LIBS mrnav_pathways LABELS nav)
mrnav_add_test(test_nav_closed_loop SOURCES test_closed_loop.cpp LIBS mrnav_harness LABELS nav sim)
mrnav_add_test(test_nav_flow_grid SOURCES test_flow_grid.cpp LIBS mrnav_harness LABELS nav sim)
mrnav_add_test(test_nav_advice SOURCES test_advice_goal.cpp LIBS mrnav_harness LABELS nav sim)
