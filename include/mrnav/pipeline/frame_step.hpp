#pragma once
// One frame through the pipeline, the step every frame loop drives (mrnavd's GPU and matcher threads,
// the simulated mission, the profiler, goal recording):
//
//   Frame --GpuStage::process (upload, convert, resize, pyramid, the pathway's GPU extensions)--> GpuOutput
//         --CpuStage::run (the pathway's matcher, then its controller)--> MatchResult --> MotorCommand
//
// process() and decide() are the two halves, so that mrnavd runs them on two threads with a hand-off
// between; run() does both for the single-threaded loops. The timing marks are the stages' own:
// GpuOutput::gpu_stages and host_stages for the GPU half, CpuStage::last_times() for the CPU half.
//
// A Pathway is the parts of one representational pathway (pathways/pathways.hpp builds them): its GPU
// extensions, its matcher and its controller. Whoever builds the step chooses the pathway; a pathway
// with no matcher (no goal) makes a step that stands still: NoMatcher and StandStill, matches() false.
//
// Contract: built at setup on the thread that owns the gpu::Context (throws what GpuStage's setup
// throws); afterwards process() from one thread and decide() from one thread (the same or another, with
// a hand-off of the GpuOutput between), never throwing. add_pictures() from the thread that calls decide().
#include <expected>
#include <memory>
#include <string>
#include <vector>

#include "mrnav/pipeline/cpu_stage.hpp"
#include "mrnav/pipeline/gpu_stage.hpp"
#include "mrnav/pipeline/pictured.hpp"

namespace mrnav::pipeline {

struct Pathway {
  std::unique_ptr<Matcher> matcher;        // null: no goal, stand still
  std::unique_ptr<Controller> controller;  // null with a matcher: StandStill
  std::vector<std::unique_ptr<GpuExtension>> gpu;
};

class FrameStep {
 public:
  // `profile` (may be null) records the CPU stage's times (CpuStage).
  FrameStep(gpu::Context& ctx, const PyramidShape& shape, const Intrinsics& camera, Pathway pathway,
            const Clock& clock, StageProfile* profile = nullptr);

  // The GPU half: `frame` into `out` (GpuStage::process). `robot`: the newest odometry, or null.
  Expected<> process(const Frame& frame, GpuOutput& out, const robot::RobotState* robot);
  // The CPU half: the command for a processed frame (CpuStage::run).
  MotorCommand decide(const GpuOutput& out, const robot::RobotState& robot);
  // Both halves, the same odometry for both (null: none; decide() then sees a default RobotState).
  Expected<MotorCommand> run(const Frame& frame, GpuOutput& out, const robot::RobotState* robot);

  // Whether the pathway came with a matcher (a goal to steer to).
  bool matches() const { return matches_; }
  const MatchResult& last_match() const { return cpu_.last_match(); }

  // What the last frame's stages can show (PictureInputs): the sensor depth of `out` as inverse depth,
  // then every GPU extension and the matcher that is Pictured. The inputs point into this step and
  // `out`, valid until the next frame.
  void add_pictures(const GpuOutput& out, PictureInputs& in) const;

  GpuStage& gpu() { return gpu_; }
  const GpuStage& gpu() const { return gpu_; }
  CpuStage& cpu() { return cpu_; }
  const CpuStage& cpu() const { return cpu_; }

 private:
  bool matches_;
  GpuStage gpu_;
  CpuStage cpu_;
  mutable ImageF sensor_inverse_depth_;  // add_pictures' copy of the sensor depth as 1/m
};

// Metric depth (a depth sensor's, metres; NaN or <= 0 unknown) as inverse depth for
// PictureInputs::inverse_depth (1/m, 0 unknown).
ImageF inverse_of_depth(const ImageF& depth_m);

}  // namespace mrnav::pipeline
