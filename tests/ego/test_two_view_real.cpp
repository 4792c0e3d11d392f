// The two-view estimator on the shared real sequences, with TV-L1 flow of the quality preset both ways
// (as `mrnav bench ego` runs it), against their ground truth: a few pairs of the held-out halves
// (docs/egomotion.md: frames 25-50 of kitti-01, frames 9-18 of tum-fr3-long-office-1hz, the fr1/desk
// pair). The bounds are the held-out measurement of `mrnav bench ego --per-pair` on these pairs with a
// margin; a broken estimator (the identity, a wrong sign, a swapped convention) misses them by far: the
// true rotations are 2.5 to 7 degrees. A check with no ground truth (three one-frame steps against the
// pair that spans them) pins the estimator's own precision where the ground truth's error is as large as
// the estimate's. Also the recorded-folder reader on both layouts.
#include <fmt/core.h>
#include <fmt/ranges.h>
#include <gtest/gtest.h>

#include "mrnav/core/stats.hpp"
#include "mrnav/ego/camera_model.hpp"
#include "mrnav/ego/sequence.hpp"
#include "mrnav/ego/two_view.hpp"
#include "mrnav/vision/tvl1.hpp"
#include "test_support.hpp"

using namespace mrnav;
using namespace mrnav::ego;

namespace {

TEST(RecordedSequence, KittiFramesPosesAndIntrinsics) {
  MRNAV_REQUIRE_DATA(dir, "seq/kitti-01");
  const Sequence s = read_sequence(dir, std::nullopt);
  EXPECT_EQ(s.layout(), Sequence::Layout::Recorded);
  EXPECT_EQ(s.frames(), 51);
  ASSERT_TRUE(s.has_poses());
  EXPECT_NEAR(s.camera().intrinsics.fx, 718.856, 1e-9);
  EXPECT_EQ(s.camera().intrinsics.width, 1241);
  EXPECT_FALSE(s.camera().intrinsics.distorted());
  // Frame names are indices, not times: the rows go in order (frame 1 is about 1 m ahead of frame 0).
  EXPECT_NEAR(s.motion(0).translation.z(), 1.0, 0.05);
  EXPECT_NEAR(rad2deg(s.motion(0, 1).rotation.norm()), 2.5, 0.1);
}

TEST(RecordedSequence, TumFramesAreMatchedByTimeStamp) {
  MRNAV_REQUIRE_DATA(dir, "seq/tum-fr3-long-office-1hz");
  const Sequence s = read_sequence(dir, std::nullopt);
  EXPECT_EQ(s.frames(), 19);
  ASSERT_TRUE(s.has_poses());
  EXPECT_EQ(s.frame_path(0).filename(), "1341847981.726650.png");
  // The ground-truth row of 1341847981.726650.
  EXPECT_NEAR(s.pose(0).translation().x(), -0.595341484, 1e-9);
  EXPECT_NEAR(s.camera().intrinsics.fy, 539.2, 1e-9);
}

class TwoViewReal : public test::GpuTest {
 protected:
  struct Result {
    TwoViewEstimate estimate;
    Motion truth;
  };
  Result run(const Sequence& s, int i, int j, const TwoViewParams& p = {}) {
    const auto& k = s.camera().intrinsics;
    vision::TvL1Pair tvl1(ctx(), k.width, k.height, vision::TvL1Params::preset("quality"));
    const ImageF a = s.frame(i), b = s.frame(j);
    const FlowFunction flow = [&](const ImageF& x, const ImageF& y) { return tvl1.run(x, y).flow; };
    const TwoViewFlows f = two_view_flows(a, b, k, p, flow, flow(a, b), flow(b, a));
    return {estimate_two_view(f.forward, k, p, &f.backward), s.motion(i, j)};
  }
  void check(const Result& r, double rotation_bound, double direction_bound) {
    const double rot = rotation_error_deg(r.estimate.motion.rotation, r.truth.rotation);
    const double dir = direction_error_deg(r.estimate.motion.translation, r.truth.translation);
    EXPECT_TRUE(r.estimate.has_direction()) << fmt::format("{}", fmt::join(r.estimate.flag_names(), " "));
    EXPECT_LT(rot, rotation_bound) << "true rotation " << rad2deg(r.truth.rotation.norm()) << " deg";
    EXPECT_LT(dir, direction_bound);
    std::printf("rotation error %.4f deg (sigma %.4f), direction error %.3f deg (sigma %.3f), %d points\n", rot,
                r.estimate.rotation_sigma_deg, dir, r.estimate.direction_sigma_deg, r.estimate.points);
  }
};

TEST_F(TwoViewReal, Kitti01HeldOutPairs) {
  MRNAV_REQUIRE_DATA(dir, "seq/kitti-01");
  const Sequence s = read_sequence(dir, std::nullopt);
  check(run(s, 30, 31), 0.1, 3.0);
  check(run(s, 40, 43), 0.15, 3.0);
}

// With no ground truth at all: the rotation of a pair three frames apart against the product of the
// three one-frame rotations it spans (two flows of different size and coverage: at a 3 m forward drive
// only the upper half of the image keeps its flow). The ground truth's own relative rotation error is
// of the same order as two-view's error against it at this gap (docs/egomotion.md, "Diagnosis"), so
// this is what pins the estimator's own precision.
TEST_F(TwoViewReal, Kitti01ThreeFramesAgreeWithTheirSteps) {
  MRNAV_REQUIRE_DATA(dir, "seq/kitti-01");
  const Sequence s = read_sequence(dir, std::nullopt);
  const int first = 30;
  Eigen::Matrix3d steps = Eigen::Matrix3d::Identity();
  for (int i = first; i < first + 3; ++i) {
    const Result r = run(s, i, i + 1);
    ASSERT_TRUE(r.estimate.has_direction());
    steps = steps * r.estimate.motion.rotation_matrix();  // R_03 = R_01 R_12 R_23
  }
  const Result whole = run(s, first, first + 3);
  ASSERT_TRUE(whole.estimate.has_direction());
  const double disagreement = rad2deg(rotation_vector(steps.transpose() * whole.estimate.motion.rotation_matrix()).norm());
  std::printf("three steps against one pair: %.4f deg (true rotation %.2f deg)\n", disagreement,
              rad2deg(whole.truth.rotation.norm()));
  // mrnav bench ego on these frames: about 0.05 degrees (ORB's median on the held-out stretch: 0.29).
  EXPECT_LT(disagreement, 0.1);
}

TEST_F(TwoViewReal, TumLongOfficeHeldOutPair) {
  MRNAV_REQUIRE_DATA(dir, "seq/tum-fr3-long-office-1hz");
  const Sequence s = read_sequence(dir, std::nullopt);
  check(run(s, 12, 13), 1.0, 5.0);
}

// The pre-warp (--prewarp homography) on the held-out pairs of the 1 s sequence with the largest
// rotations (9.5 to 11 degrees), chosen on the development frames 0-9 and frozen before these were run
// (docs/egomotion.md, "Pre-warp: what it changes"). mrnav bench ego --first 9 --prewarp homography:
// 0.22, 0.41 and 0.36 degrees; without it 0.51, 1.74 and 0.87.
TEST_F(TwoViewReal, TumLongOfficeHeldOutLargeTurnsThroughThePrewarp) {
  MRNAV_REQUIRE_DATA(dir, "seq/tum-fr3-long-office-1hz");
  const Sequence s = read_sequence(dir, std::nullopt);
  std::vector<double> plain, warped;
  for (const int i : {12, 13, 15}) {
    const Result r = run(s, i, i + 1), w = run(s, i, i + 1, TwoViewParams{.prewarp = Prewarp::Homography});
    plain.push_back(rotation_error_deg(r.estimate.motion.rotation, r.truth.rotation));
    warped.push_back(rotation_error_deg(w.estimate.motion.rotation, w.truth.rotation));
    std::printf("pair %d-%d: rotation error %.3f deg plain, %.3f deg pre-warped\n", i, i + 1, plain.back(), warped.back());
    check(w, 0.6, 3.0);
  }
  EXPECT_LT(stats::median(warped), 0.5);
  EXPECT_LT(stats::median(warped), stats::median(plain));
}

TEST_F(TwoViewReal, TumFr1DeskPairWithDistortion) {
  MRNAV_REQUIRE_DATA(dir, "rgbd/tum-fr1-desk-a");
  // The fr1 colour camera and its distortion (the data's README).
  const Sequence s =
      read_sequence(dir, parse_intrinsics("517.3,516.5,318.6,255.3,0.2624,-0.9531,-0.0054,0.0026,1.1633", 640, 480));
  check(run(s, 0, 1), 0.5, 15.0);
}

}  // namespace
