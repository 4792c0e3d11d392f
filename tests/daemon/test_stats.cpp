// The per-stage profile: percentiles over the window, the summary line and the dump.
#include <gtest/gtest.h>

#include "mrnav/pipeline/stage_profile.hpp"

using namespace mrnav::pipeline;

namespace {

TEST(StageProfile, PercentilesPerStageAndLatency) {
  StageProfile p;
  for (int i = 1; i <= 100; ++i) {
    p.record("gpu", i * 0.1, i * 0.05);
    p.record("matcher", 1.0);
    p.record_latency(i);
    p.frame_processed_by_gpu(int64_t(i) * 100'000'000);  // 10 fps
  }
  const auto s = p.snapshot();
  ASSERT_EQ(s.stages.size(), 2u);
  EXPECT_EQ(s.stages[0].name, "gpu");
  EXPECT_EQ(s.stages[0].count, 100u);
  EXPECT_NEAR(s.stages[0].cpu_ms.p50, 5.05, 1e-4);
  EXPECT_NEAR(s.stages[0].cpu_ms.max, 10.0, 1e-5);
  EXPECT_TRUE(s.stages[0].has_gpu);
  EXPECT_NEAR(s.stages[0].gpu_ms.p99, 4.95 + 0.01 * 0.05, 1e-3);
  EXPECT_FALSE(s.stages[1].has_gpu);
  EXPECT_NEAR(s.latency_ms.p50, 50.5, 1e-9);
  EXPECT_NEAR(s.fps, 10.0, 1e-9);
  const std::string line = summary_line(s);
  EXPECT_NE(line.find("10.0 fps"), std::string::npos) << line;
  EXPECT_NE(line.find("gpu 5.05/9.9"), std::string::npos) << line;
  EXPECT_NE(line.find("(GPU 2.52/4.9"), std::string::npos) << line;
  EXPECT_NE(line.find("matcher 1.00/1.00"), std::string::npos) << line;
  EXPECT_EQ(dump_lines(s).size(), 4u);
}

TEST(StageProfile, SummaryAndDumpNameEveryStage) {
  // GPU marks (GPU time only) and the host's parts (CPU time only) go in brackets after "gpu"; every
  // stage appears in the dump with the times it has.
  StageProfile p;
  for (int i = 1; i <= 10; ++i) {
    p.record("gpu", 10.0, 8.0);
    p.record("gpu.pyramid", -1.0, 3.0);
    p.record("gpu.flow", -1.0, 5.0);
    p.record("gpu.upload", 0.25);
    p.record("grid", 0.5);
    p.record("controller", 0.01);
  }
  const auto s = p.snapshot();
  ASSERT_EQ(s.stages.size(), 6u);
  EXPECT_FALSE(s.stages[1].has_cpu);
  EXPECT_TRUE(s.stages[1].has_gpu);
  const std::string line = summary_line(s);
  EXPECT_NE(line.find("gpu 10.00/10.00 (GPU 8.00/8.00: pyramid 3.00/3.00, flow 5.00/5.00; host: upload 0.25/0.25)"),
            std::string::npos)
      << line;
  EXPECT_NE(line.find("grid 0.50/0.50, controller 0.01/0.01"), std::string::npos) << line;
  const auto dump = dump_lines(s);
  ASSERT_EQ(dump.size(), 8u);
  EXPECT_NE(dump[3].find("gpu.pyramid"), std::string::npos) << dump[3];
  EXPECT_EQ(dump[3].find("cpu ms"), std::string::npos) << dump[3];
  EXPECT_NE(dump[3].find("gpu ms p50   3.000"), std::string::npos) << dump[3];
  EXPECT_NE(dump[6].find("grid"), std::string::npos) << dump[6];
  EXPECT_NE(dump[6].find("cpu ms p50   0.500"), std::string::npos) << dump[6];
}

TEST(StageProfile, WindowKeepsTheNewestSamples) {
  StageProfile p;
  for (size_t i = 0; i < StageProfile::kWindow; ++i) p.record("x", 100.0);
  for (size_t i = 0; i < StageProfile::kWindow; ++i) p.record("x", 1.0);
  const auto s = p.snapshot();
  EXPECT_EQ(s.stages[0].count, 2 * StageProfile::kWindow);
  EXPECT_EQ(s.stages[0].cpu_ms.max, 1.0);
}

}  // namespace
