mrnav_add_test(test_image_ops SOURCES test_image_ops.cpp LIBS mrnav_vision LABELS vision shader)
# The same kernels through the descriptor-set path (devices without VK_KHR_push_descriptor).
add_test(NAME image_ops.descriptor_set_fallback COMMAND test_image_ops --gtest_filter=ImageOps.Gaussian*:ImageOps.Warp*)
set_tests_properties(image_ops.descriptor_set_fallback PROPERTIES ENVIRONMENT "MRNAV_PUSH_DESCRIPTORS=0" LABELS "vision;shader")

# TV-L1: every kernel against its CPU reference; the whole flow against the reference and the shared
# ground truth; parameters and config; the `mrnav flow` command with an independent .flo reader.
mrnav_add_test(test_tvl1_stages SOURCES test_tvl1_stages.cpp LIBS mrnav_vision LABELS vision shader tvl1)
mrnav_add_test(test_tvl1_flow SOURCES test_tvl1_flow.cpp LIBS mrnav_vision LABELS vision tvl1)
mrnav_add_test(test_tvl1_params SOURCES test_tvl1_params.cpp LIBS mrnav_vision LABELS vision tvl1)
mrnav_add_test(test_flow_cli SOURCES test_flow_cli.cpp LIBS mrnav_vision opencv_core opencv_video nlohmann_json::nlohmann_json
               LABELS vision tvl1 cli)
add_dependencies(test_flow_cli mrnav)
# The solver through the descriptor-set path (devices without VK_KHR_push_descriptor).
add_test(NAME tvl1.descriptor_set_fallback COMMAND test_tvl1_flow --gtest_filter=Tvl1Flow.WholeFlow*:Tvl1Flow.Stream*)
set_tests_properties(tvl1.descriptor_set_fallback PROPERTIES ENVIRONMENT "MRNAV_PUSH_DESCRIPTORS=0" LABELS "vision;tvl1")
