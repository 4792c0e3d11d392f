// Translational bases: the floor prior against the rendered floor, the file's round trip and its
// refusals (another size, another camera, not a bases file, truncated), and learning from a sequence
// with known motion against the true inverse depth.
#include <fstream>

#include <gtest/gtest.h>

#include "mrnav/core/error.hpp"
#include "mrnav/ego/bases.hpp"
#include "synthetic.hpp"
#include "test_support.hpp"

using namespace mrnav;
using namespace mrnav::ego;

namespace {

const CameraMount kMount{.height = 0.4, .forward = 0.1, .tilt = deg2rad(8)};

// Below the horizon the prior is the floor plane exactly (pixels whose floor point is nearer than the
// cap), above it the constant depth.
TEST(Bases, PriorIsTheFloorFromTheMount) {
  const Intrinsics k = test::test_camera(80, 60);
  test::SyntheticScene scene;
  scene.room_lo = {-50, -50, 0}, scene.room_hi = {50, 50, 20};  // a floor that reaches far
  const ImageF depth = scene.depth(k, test::camera_pose(0, 0, 0, kMount.height, kMount.tilt, kMount.forward));
  const Bases b = prior_bases(k, kMount, PriorParams{.constant_depth = 3.0});
  EXPECT_TRUE(b.metric);
  int floor_px = 0;
  for (int y = 0; y < 60; ++y)
    for (int x = 0; x < 80; ++x) {
      const double z = depth(x, y);
      if (z < 2.9) {
        ++floor_px;
        EXPECT_NEAR(b.rho(x, y), 1.0 / z, 1e-4 / z) << x << "," << y;
      } else if (z > 3.1) {
        EXPECT_FLOAT_EQ(b.rho(x, y), float(1.0 / 3.0)) << x << "," << y;
      }
    }
  EXPECT_GT(floor_px, 600);
  const Bases c = prior_bases(k, std::nullopt, PriorParams{.constant_depth = 2.0});
  EXPECT_FALSE(c.metric);
  for (float r : c.rho.pixels()) ASSERT_FLOAT_EQ(r, 0.5f);
  EXPECT_THROW(prior_bases(k, kMount, PriorParams{.constant_depth = 0}), InputError);
}

TEST(Bases, FileRoundTripAndRefusals) {
  const auto dir = test::scratch_dir();
  Intrinsics k = test::test_camera(40, 30);
  k.distortion = {0.1, -0.2, 0.001, 0.002, 0.05};
  Bases b = prior_bases(k, kMount);
  b.information = test::random_image(40, 30, 3, 0.0f, 5.0f);
  b.description = "round trip";
  save_bases(dir / "a.bases", b);
  const Bases r = load_bases(dir / "a.bases", k);
  EXPECT_EQ(r.description, "round trip");
  EXPECT_EQ(r.source, BasisSource::Prior);
  EXPECT_TRUE(r.metric);
  EXPECT_TRUE(test::images_near(r.rho, b.rho, {0, 0}));
  EXPECT_TRUE(test::images_near(r.information, b.information, {0, 0}));

  auto message = [&](const Intrinsics& other, const std::filesystem::path& p) -> std::string {
    try {
      load_bases(p, other);
    } catch (const InputError& e) {
      return e.what();
    }
    return "no error";
  };
  EXPECT_NE(message(test::test_camera(80, 60), dir / "a.bases").find("learned for 40x30 images, but the camera is 80x60"),
            std::string::npos);
  Intrinsics other = k;
  other.fx *= 1.01;
  EXPECT_NE(message(other, dir / "a.bases").find("learned for a camera with fx"), std::string::npos);
  other = k;
  other.distortion[0] = 0;
  EXPECT_NE(message(other, dir / "a.bases").find("lens distortion"), std::string::npos);
  {
    std::ofstream(dir / "not.bases") << "hello, this is not a bases file";
  }
  EXPECT_NE(message(k, dir / "not.bases").find("not a mrnav bases file"), std::string::npos);
  {
    std::ifstream in(dir / "a.bases", std::ios::binary);
    std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::ofstream(dir / "short.bases", std::ios::binary) << data.substr(0, data.size() - 7);
  }
  EXPECT_NE(message(k, dir / "short.bases").find("bytes of pixel data"), std::string::npos);
  EXPECT_NE(message(k, dir / "missing.bases").find("cannot open"), std::string::npos);
}

// Learning from exact flow and motion of a straight drive through the room: where the motion excites a
// pixel, the learned basis is the pixel's inverse depth averaged over the frames (within 2%); near the
// focus of expansion, where little is learned, the prior holds it back.
TEST(Bases, LearningRecoversTheMeanInverseDepth) {
  const Intrinsics k = test::test_camera(80, 60);
  test::SyntheticScene scene;
  const Bases prior = prior_bases(k, kMount);
  BasisLearner learner(k);
  const int pairs = 6;
  ImageD sum_w(80, 60, 0.0), sum_wr(80, 60, 0.0);
  auto pose = [&](int i) { return test::camera_pose(0.05 * i, 0.0, 0.0, kMount.height, kMount.tilt, kMount.forward); };
  for (int i = 0; i < pairs; ++i) {
    const FlowField f = scene.flow(k, pose(i), pose(i + 1));
    learner.add_pair(f, Motion::between(pose(i), pose(i + 1)));
    const ImageF d = scene.depth(k, pose(i));
    for (size_t j = 0; j < d.size(); ++j) sum_w[j] += 1, sum_wr[j] += 1.0 / d[j];
  }
  EXPECT_EQ(learner.pairs(), pairs);
  const Bases b = learner.finish(prior, LearnParams{.lambda_rel = 1e-3, .smooth_sigma = 0});
  EXPECT_EQ(b.source, BasisSource::Learned);
  double mean_info = 0;
  for (float v : b.information.pixels()) mean_info += v;
  mean_info /= double(b.information.size());
  int checked = 0, stayed = 0;
  for (size_t j = 0; j < b.rho.size(); ++j) {
    const double truth = sum_wr[j] / sum_w[j];
    if (b.information[j] > mean_info) {
      ++checked;
      EXPECT_NEAR(b.rho[j], truth, 0.02 * truth) << "pixel " << j;
    } else if (b.information[j] < 1e-6 * mean_info) {
      ++stayed;
      EXPECT_NEAR(b.rho[j], prior.rho[j], 1e-4) << "pixel " << j;
    }
  }
  EXPECT_GT(checked, 1000);
  // A pure forward drive teaches (almost) nothing at the focus of expansion, the projection of t.
  const Eigen::Vector2d foe = k.project(Motion::between(pose(0), pose(1)).translation);
  const int fx = int(std::lround(foe.x())), fy = int(std::lround(foe.y()));
  ASSERT_TRUE(fx >= 0 && fy >= 0 && fx < 80 && fy < 60);
  EXPECT_LT(b.information(fx, fy), 0.01 * mean_info);
  // There the regularisation holds it between the prior and the data.
  const double truth_foe = sum_wr(fx, fy) / sum_w(fx, fy), lo = std::min<double>(truth_foe, prior.rho(fx, fy)),
               hi = std::max<double>(truth_foe, prior.rho(fx, fy));
  EXPECT_GT(b.rho(fx, fy), lo);
  EXPECT_LT(b.rho(fx, fy), hi);
  (void)stayed;
  EXPECT_THROW(learner.add_pair(FlowField(40, 30), Motion{}), InputError);
}

TEST(Bases, DepthImageBasisKeepsThePriorWhereThereIsNoReading) {
  const Intrinsics k = test::test_camera(20, 10);
  const Bases prior = prior_bases(k, std::nullopt, PriorParams{.constant_depth = 4.0});
  ImageF depth(20, 10, 2.0f);
  depth(3, 4) = 0.0f;
  const Bases d = depth_bases(depth, prior);
  EXPECT_EQ(d.source, BasisSource::Depth);
  EXPECT_TRUE(d.metric);
  EXPECT_FLOAT_EQ(d.rho(0, 0), 0.5f);
  EXPECT_FLOAT_EQ(d.rho(3, 4), 0.25f);
  EXPECT_THROW(depth_bases(ImageF(5, 5), prior), InputError);
}

}  // namespace
