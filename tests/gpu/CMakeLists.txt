mrnav_add_test(test_gpu SOURCES test_context.cpp test_indirect.cpp test_pipeline_cache.cpp LIBS mrnav_gpu LABELS gpu)
