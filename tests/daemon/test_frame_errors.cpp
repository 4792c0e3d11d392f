// One error type on the frame path (include/mrnav/core/error.hpp, docs/architecture.md): from the GPU
// to the robot's packets every stage returns mrnav::Expected, so a frame loop handles a GPU stage's, a
// matcher's, the line detector's and the robot's failures with one handler and gets each message.
#include <type_traits>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "mrnav/core/time.hpp"
#include "mrnav/match/advice.hpp"
#include "mrnav/match/flf.hpp"
#include "mrnav/match/grid.hpp"
#include "mrnav/match/grid_match.hpp"
#include "mrnav/pipeline/frame_step.hpp"
#include "mrnav/robot/arcos.hpp"
#include "mrnav/robot/arcos_client.hpp"
#include "test_support.hpp"

using namespace mrnav;
using namespace mrnav::pipeline;

namespace {

// Whether a function returns a std::expected whose error is the frame path's Failure.
template <class R>
constexpr bool is_expected_failure = false;
template <class T>
constexpr bool is_expected_failure<std::expected<T, Failure>> = true;
template <class R, class... A>
constexpr bool fails_with_failure(R (*)(A...)) {
  return is_expected_failure<R>;
}
template <class R, class C, class... A>
constexpr bool fails_with_failure(R (C::*)(A...)) {
  return is_expected_failure<R>;
}
template <class R, class C, class... A>
constexpr bool fails_with_failure(R (C::*)(A...) const) {
  return is_expected_failure<R>;
}

// The frame path in order: gpu, the GPU stage and the frame step, the grid builder and matchers, the
// line detector, the robot's connect and packet parsing.
static_assert(std::is_same_v<gpu::GpuError, Failure> && std::is_same_v<gpu::Result<int>, Expected<int>>);
static_assert(fails_with_failure(&gpu::FrameRing::begin) && fails_with_failure(&gpu::FrameRing::submit) &&
              fails_with_failure(&gpu::FrameRing::wait));
static_assert(fails_with_failure(&GpuStage::process));
static_assert(fails_with_failure(&FrameStep::process) && fails_with_failure(&FrameStep::run));
static_assert(fails_with_failure(&match::GridBuilder::from_depth) &&
              fails_with_failure(&match::GridBuilder::from_columns) &&
              fails_with_failure(&match::GridBuilder::column_depth));
static_assert(is_expected_failure<decltype(std::declval<const match::GridMatcher&>().match({}))> &&
              is_expected_failure<decltype(std::declval<const match::GridMatcher&>().match({}, {}))>);
static_assert(fails_with_failure(&match::match_advice));
static_assert(fails_with_failure(&match::FlfDetector::detect));
static_assert(fails_with_failure(&robot::arcos::parse_command) && fails_with_failure(&robot::arcos::parse_sip));
static_assert(fails_with_failure(&robot::ArcosClient::connect));

// What a frame loop does with any stage's result: keep the failure (the one handler for all of them).
struct Failures {
  std::vector<std::string> messages;
  template <class T>
  bool keep(const Expected<T>& r) {
    if (!r) messages.push_back(r.error().what);
    return r.has_value();
  }
};

class FrameErrorTest : public test::GpuTest {};

TEST_F(FrameErrorTest, GpuMatcherLineAndRobotFailuresArriveAsOneTypeWithTheirMessages) {
  Failures failures;

  // The GPU stage, through FrameStep::run: a frame with no pixels.
  MonotonicClock clock;
  FrameStep step(ctx(), PyramidShape{32, 24, 1, 0.5}, Intrinsics{}, Pathway{}, clock);
  GpuOutput out;
  EXPECT_FALSE(failures.keep(step.run(Frame{}, out, nullptr)));

  // The grid matcher on a current grid with nothing in it.
  match::OccupancyGrid goal{match::GridGeometry{}};
  goal.occupied(20, 80) = goal.occupied(30, 70) = goal.occupied(40, 90) = 1;
  EXPECT_FALSE(failures.keep(match::GridMatcher(goal, {}).match(match::OccupancyGrid{goal.geo})));

  // The grid builder on column depths that do not fit the camera.
  Intrinsics k;
  k.fx = k.fy = 40.0;
  k.cx = 15.5, k.cy = 11.5;
  k.width = 32, k.height = 24;
  EXPECT_FALSE(failures.keep(match::GridBuilder(k, CameraMount{}, {}).from_columns(std::vector<float>(3))));

  // The line detector on an image larger than it was built for (checked before any GPU work).
  match::FlfDetector flf(ctx(), {}, 16, 16);
  match::LineSet lines;
  EXPECT_FALSE(failures.keep(flf.detect(ImageU8(17, 16, 0), lines)));

  // The robot: bytes that are no command, a packet that is no SIP, and a robot that never answers.
  EXPECT_FALSE(failures.keep(robot::arcos::parse_command(robot::arcos::Packet::from_body({}))));
  robot::arcos::Sip sip;
  EXPECT_FALSE(failures.keep(robot::arcos::parse_sip(robot::arcos::command(robot::arcos::Cmd::Pulse), sip)));
  auto pair = robot::make_stream_pair();
  robot::ArcosClientOptions o;
  o.sync_timeout_ms = 20;
  o.sync_attempts = 2;
  robot::ArcosClient silent(std::move(pair.a), o);
  EXPECT_FALSE(failures.keep(silent.connect(clock)));

  ASSERT_EQ(failures.messages.size(), 7u);
  EXPECT_EQ(failures.messages[0], "frame 0: 0x0 with 0 bytes per row is not a valid image");
  EXPECT_EQ(failures.messages[1], "grid match: the current grid has no occupied cells");
  EXPECT_EQ(failures.messages[2], "grid: 3 column depths for an image 32 columns wide");
  EXPECT_EQ(failures.messages[3], "FLF: image 17x16 exceeds the detector's 16x16");
  EXPECT_EQ(failures.messages[4], "empty packet");
  EXPECT_EQ(failures.messages[5], "packet type 0x00 is not a standard SIP");
  EXPECT_NE(failures.messages[6].find("no reply to SYNC0"), std::string::npos) << failures.messages[6];
}

// A Failure prints as its message in logs and the messages built from it.
TEST(Failure, FormatsAsItsMessage) {
  const Expected<int> r = fail("grid: {} column depths for an image {} columns wide", 3, 640);
  ASSERT_FALSE(r);
  EXPECT_EQ(fmt::format("gpu stage: {}", r.error()), "gpu stage: grid: 3 column depths for an image 640 columns wide");
  EXPECT_EQ(fail("no {} here").error().what, "no {} here") << "a message without arguments is taken as it is";
}

}  // namespace
