#include "mrnav/pipeline/cpu_stage.hpp"

#include <algorithm>

#include "mrnav/pipeline/stage_profile.hpp"

namespace mrnav::pipeline {

CpuStage::CpuStage(std::unique_ptr<Matcher> matcher, std::unique_ptr<Controller> controller, const Clock& clock,
                   StageProfile* profile)
    : matcher_(std::move(matcher)), controller_(std::move(controller)), clock_(clock), profile_(profile) {}

MotorCommand CpuStage::run(const GpuOutput& frame, const robot::RobotState& robot) {
  times_.clear();
  times_.set_enabled(timing_);
  StageTimes& parts = matcher_->parts();
  parts.clear();
  parts.set_enabled(timing_);
  const int64_t t0 = times_.begin();
  match_ = matcher_->match(frame, robot);
  // The frame the match holds at: the matcher's say (the optic-flow depth belongs to an earlier frame),
  // else this one.
  if (match_.stamp.id == 0) match_.stamp = frame.stamp;
  const int64_t t1 = times_.begin();
  MotorCommand c = controller_->update(match_, robot, clock_.now_ns());
  c.source = frame.stamp;
  if (c.issued_ns == 0) c.issued_ns = clock_.now_ns();
  if (timing_) {
    const int64_t t2 = monotonic_ns();
    for (const CpuTime& p : parts.items()) times_.add(p.name, p.cpu_ms);
    times_.add("matcher", std::max(0.0, ns_to_ms(t1 - t0) - parts.total()));
    times_.add("controller", ns_to_ms(t2 - t1));
    if (profile_)
      for (const CpuTime& t : times_.items()) profile_->record(t.name, t.cpu_ms);
  }
  return c;
}

}  // namespace mrnav::pipeline
