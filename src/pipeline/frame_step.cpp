#include "mrnav/pipeline/frame_step.hpp"

#include <cmath>

namespace mrnav::pipeline {

namespace {

std::unique_ptr<Matcher> or_none(std::unique_ptr<Matcher> m) {
  return m ? std::move(m) : std::make_unique<NoMatcher>();
}
std::unique_ptr<Controller> or_stand_still(std::unique_ptr<Controller> c) {
  return c ? std::move(c) : std::make_unique<StandStill>();
}

}  // namespace

FrameStep::FrameStep(gpu::Context& ctx, const PyramidShape& shape, const Intrinsics& camera, Pathway pathway,
                     const Clock& clock, StageProfile* profile)
    : matches_(pathway.matcher != nullptr),
      gpu_(ctx, shape, camera, std::move(pathway.gpu)),
      cpu_(or_none(std::move(pathway.matcher)), or_stand_still(std::move(pathway.controller)), clock, profile) {}

Expected<> FrameStep::process(const Frame& frame, GpuOutput& out, const robot::RobotState* robot) {
  return gpu_.process(frame, out, robot);
}

MotorCommand FrameStep::decide(const GpuOutput& out, const robot::RobotState& robot) { return cpu_.run(out, robot); }

Expected<MotorCommand> FrameStep::run(const Frame& frame, GpuOutput& out, const robot::RobotState* robot) {
  if (auto r = process(frame, out, robot); !r) return std::unexpected(std::move(r.error()));
  return decide(out, robot ? *robot : robot::RobotState{});
}

void FrameStep::add_pictures(const GpuOutput& out, PictureInputs& in) const {
  if (!out.sensor_depth_m.empty()) {
    sensor_inverse_depth_ = inverse_of_depth(out.sensor_depth_m);
    in.inverse_depth = &sensor_inverse_depth_;
    in.inverse_depth_what = "sensor depth (simulated Kinect) as inverse depth";
  }
  for (const auto& e : gpu_.extensions())
    if (const auto* p = dynamic_cast<const Pictured*>(e.get())) p->add_pictures(in);
  if (const auto* p = dynamic_cast<const Pictured*>(&cpu_.matcher())) p->add_pictures(in);
}

ImageF inverse_of_depth(const ImageF& depth_m) {
  ImageF rho(depth_m.width(), depth_m.height(), 0.0f);
  for (size_t i = 0; i < rho.size(); ++i) {
    const float d = depth_m[i];
    rho[i] = std::isfinite(d) && d > 0 ? 1.0f / d : 0.0f;
  }
  return rho;
}

}  // namespace mrnav::pipeline
