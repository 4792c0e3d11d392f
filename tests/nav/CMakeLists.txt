mrnav_add_test(test_nav_units SOURCES test_controller.cpp test_goal.cpp LIBS mrnav_nav LABELS nav)
