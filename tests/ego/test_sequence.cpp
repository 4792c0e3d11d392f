// The sequence layout of `mrnav sim render` (written here from the analytic room until the simulator's
// renders are available to tests), read back with its errors, and the whole stage over it: bases
// learned from a straight drive, then an arc with exact flow and odometry scale, against the truth:
// rotation and translation-direction errors per pair and the fused depth after 12 pairs.
#include <fstream>

#include <fmt/core.h>
#include <gtest/gtest.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/core/stats.hpp"
#include "mrnav/ego/pipeline.hpp"
#include "mrnav/ego/sequence.hpp"
#include "synthetic.hpp"
#include "test_support.hpp"

using namespace mrnav;
using namespace mrnav::ego;
namespace fs = std::filesystem;

namespace {

const CameraMount kMount{.height = 0.45, .forward = 0.1, .tilt = deg2rad(3)};

// Robot poses (x, y, heading) of a drive at 0.5 m/s and 30 fps, straight or turning at 15 deg/s.
std::vector<Pose2> drive(int frames, bool arc) {
  std::vector<Pose2> p;
  Pose2 r{0.2, 0.1, 0.0};
  const double v = 0.5 / 30, w = arc ? deg2rad(15.0) / 30 : 0.0;
  for (int i = 0; i < frames; ++i) {
    p.push_back(r);
    r.x += v * std::cos(r.theta + w / 2), r.y += v * std::sin(r.theta + w / 2), r.theta += w;
  }
  return p;
}

void write_sequence(const fs::path& dir, const test::SyntheticScene& scene, const Intrinsics& k,
                    const std::vector<Pose2>& robot) {
  fs::create_directories(dir / "frames");
  fs::create_directories(dir / "depth");
  fs::create_directories(dir / "flow");
  auto cam_pose = [&](const Pose2& r) { return test::camera_pose(r.x, r.y, r.theta, kMount.height, kMount.tilt, kMount.forward); };
  std::string poses = "# t tx ty tz qx qy qz qw\n", odo = "# t x y theta\n";
  for (size_t i = 0; i < robot.size(); ++i) {
    const auto t_wc = cam_pose(robot[i]);
    const ImageF img = scene.render(k, t_wc);
    ImageU8 g(k.width, k.height);
    for (size_t j = 0; j < img.size(); ++j) g[j] = uint8_t(std::clamp(std::lround(img[j]), 0L, 255L));
    io::write_png(dir / "frames" / fmt::format("{:06d}.png", i), g);
    const ImageF z = scene.depth(k, t_wc);
    ImageU16 d(k.width, k.height);
    for (size_t j = 0; j < z.size(); ++j) d[j] = uint16_t(std::clamp(std::lround(z[j] * 1000.0), 0L, 65535L));
    io::write_png(dir / "depth" / fmt::format("{:06d}.png", i), d);
    if (i + 1 < robot.size()) {
      FlowField f = scene.flow(k, t_wc, cam_pose(robot[i + 1]));
      for (size_t j = 0; j < f.u.size(); ++j)
        if (std::isnan(f.u[j])) f.u[j] = f.v[j] = 1e10f;  // the simulator's "unknown"
      io::write_flo(dir / "flow" / fmt::format("{:06d}.flo", i), f);
    }
    const Eigen::Quaterniond q(t_wc.linear());
    poses += fmt::format("{:.6f} {:.9f} {:.9f} {:.9f} {:.9f} {:.9f} {:.9f} {:.9f}\n", i / 30.0, t_wc.translation().x(),
                         t_wc.translation().y(), t_wc.translation().z(), q.x(), q.y(), q.z(), q.w());
    odo += fmt::format("{:.6f} {:.9f} {:.9f} {:.9f}\n", i / 30.0, robot[i].x - robot[0].x, robot[i].y - robot[0].y,
                       robot[i].theta - robot[0].theta);
  }
  std::ofstream(dir / "poses.txt") << poses;
  std::ofstream(dir / "odometry.txt") << odo;
  CameraFile cf;
  cf.intrinsics = k;
  cf.mount = kMount;
  write_camera_file(dir / "camera.toml", cf);
}

test::SyntheticScene scene_with_boxes() {
  test::SyntheticScene s;
  s.boxes.push_back({Eigen::Vector3d(2.6, -0.9, 0.0), Eigen::Vector3d(3.1, -0.2, 0.7), 3, Eigen::Vector3d::Zero()});
  s.boxes.push_back({Eigen::Vector3d(3.4, 0.4, 0.0), Eigen::Vector3d(3.8, 1.2, 1.0), 9, Eigen::Vector3d::Zero()});
  return s;
}

TEST(EgoSequence, ReadsTheRenderLayoutAndItsErrors) {
  const fs::path dir = test::scratch_dir();
  const Intrinsics k = test::test_camera(48, 36);
  write_sequence(dir / "s", scene_with_boxes(), k, drive(3, true));
  const Sequence s = read_sequence(dir / "s", std::nullopt);
  EXPECT_EQ(s.layout(), Sequence::Layout::Render);
  EXPECT_EQ(s.frames(), 3);
  EXPECT_TRUE(s.has_poses() && s.has_odometry() && s.has_mount() && s.has_flow(1) && s.has_depth(2));
  EXPECT_FALSE(s.has_flow(2));
  EXPECT_EQ(s.camera().intrinsics.width, 48);
  // Odometry distance equals the camera displacement of the poses (the mount moves with the robot).
  EXPECT_NEAR(*s.odometry_distance(0), s.motion(0).translation.norm(), 1e-6);
  EXPECT_EQ(s.depth_scale(), 1000.0);

  auto error = [&](const fs::path& p) -> std::string {
    try {
      read_sequence(p, std::nullopt);
    } catch (const InputError& e) {
      return e.what();
    }
    return "no error";
  };
  EXPECT_NE(error(dir / "nothing").find("not a directory"), std::string::npos);
  fs::create_directories(dir / "empty");
  EXPECT_NE(error(dir / "empty").find("neither a rendered sequence"), std::string::npos);
  fs::copy(dir / "s", dir / "bad_pose", fs::copy_options::recursive);
  std::ofstream(dir / "bad_pose" / "poses.txt") << "0 1 2 3 0 0 0 1\n0.03 1 2 x 0 0 0 1\n";
  EXPECT_NE(error(dir / "bad_pose").find("poses.txt:2: 'x' is not a number"), std::string::npos);
  std::ofstream(dir / "bad_pose" / "poses.txt") << "0 1 2 3 0 0 0 1\n";
  EXPECT_NE(error(dir / "bad_pose").find("1 poses for 3 frames"), std::string::npos);
  fs::copy(dir / "s", dir / "bad_cam", fs::copy_options::recursive);
  std::ofstream(dir / "bad_cam" / "camera.toml", std::ios::app) << "lens = 3\n";
  EXPECT_NE(error(dir / "bad_cam").find("lens"), std::string::npos);
  // The RGB-D pair layout needs intrinsics.
  fs::create_directories(dir / "pair");
  fs::copy(dir / "s" / "frames" / "000000.png", dir / "pair" / "img_prev.png");
  fs::copy(dir / "s" / "frames" / "000001.png", dir / "pair" / "img_curr.png");
  EXPECT_NE(error(dir / "pair").find("give the intrinsics"), std::string::npos);
  EXPECT_EQ(read_sequence(dir / "pair", k).layout(), Sequence::Layout::RgbdPair);
}

// Bases learned from a straight drive, then 24 frames of an arc (15 deg/s at 0.5 m/s, 160x120).
TEST(EgoSequence, ArcWithLearnedBasesMeetsTheBounds) {
  const fs::path dir = test::scratch_dir();
  const Intrinsics k = test::test_camera(160, 120);
  const auto scene = scene_with_boxes();
  write_sequence(dir / "straight", scene, k, drive(12, false));
  write_sequence(dir / "arc", scene, k, drive(24, true));

  const Sequence straight = read_sequence(dir / "straight", std::nullopt);
  BasisLearner learner(straight.camera().intrinsics);
  for (int i = 0; i + 1 < straight.frames(); ++i) learner.add_pair(straight.flow(i), straight.motion(i));
  const Bases bases = learner.finish(prior_bases(k, kMount), LearnParams{});

  gpu::Context& ctx = test::context();
  const uint64_t errors_before = ctx.validation_errors();
  const vision::ImageOps ops(ctx);
  const Sequence arc = read_sequence(dir / "arc", std::nullopt);
  for (const MotionMethod method : {MotionMethod::Gradients, MotionMethod::Flow}) {
    SCOPED_TRACE(to_string(method));
    PipelineParams p;
    p.method = method;
    EgoPipeline pipe(ctx, ops, arc.camera(), bases, p);
    std::vector<double> rot, dir_err;
    std::optional<DepthError> depth;
    for (int i = 0; i < arc.frames(); ++i) {
      PairExtras ex;
      std::optional<FlowField> f;
      if (i > 0) {
        f = arc.flow(i - 1);
        ex.flow = &*f;
        ex.distance = arc.odometry_distance(i - 1);
      }
      auto r = pipe.push(arc.frame(i), ex);
      ASSERT_TRUE(r) << r.error().what;
      if (!*r) continue;
      const PairResult& res = **r;
      const EgoEstimate& e = res.used();
      EXPECT_EQ(res.method, method);
      const Motion truth = arc.motion(i - 1);
      rot.push_back(rotation_error_deg(e.motion.rotation, truth.rotation));
      dir_err.push_back(direction_error_deg(e.motion.translation, truth.translation));
      EXPECT_EQ(res.scale, ScaleSource::Odometry);
      EXPECT_NEAR(res.motion.translation.norm(), truth.translation.norm(), 1e-6);
      if (i == 13) depth = depth_error(pipe.depth().fused_depth(), subsample(arc.depth(i - 1), pipe.depth_stride()), false);
    }
    EXPECT_LT(stats::median(rot), 0.05);
    EXPECT_LT(stats::median(dir_err), 2.0);
    ASSERT_TRUE(depth);
    EXPECT_LT(depth->abs_rel, 0.10);
    EXPECT_GT(depth->within_125, 0.6);
    EXPECT_GT(depth->coverage, 0.15);  // confident: sqrt(var) <= 25% of rho, at least 2 measurements
    RecordProperty(fmt::format("{}_rotation_median_deg", to_string(method)), std::to_string(stats::median(rot)));
    RecordProperty(fmt::format("{}_direction_median_deg", to_string(method)), std::to_string(stats::median(dir_err)));
    RecordProperty(fmt::format("{}_depth_abs_rel", to_string(method)), std::to_string(depth->abs_rel));
  }
  EXPECT_EQ(ctx.validation_errors(), errors_before);
}

// The frame path hands TV-L1's flow over in device buffers and builds no image pyramids
// (gradient_fallback off): the same pairs give the same motions and the same fused depth as the flow
// handed over as a CPU field, since the GPU reads the same numbers either way.
TEST(EgoSequence, FlowInDeviceBuffersGivesWhatTheCpuFieldGives) {
  const fs::path dir = test::scratch_dir();
  const Intrinsics k = test::test_camera(160, 120);
  write_sequence(dir / "arc", scene_with_boxes(), k, drive(8, true));
  const Sequence arc = read_sequence(dir / "arc", std::nullopt);
  gpu::Context& ctx = test::context();
  const uint64_t errors_before = ctx.validation_errors();
  const vision::ImageOps ops(ctx);
  const Bases bases = prior_bases(k, kMount);
  PipelineParams p;
  p.estimate_both = false;
  EgoPipeline field(ctx, ops, arc.camera(), bases, p);
  p.gradient_fallback = false;
  EgoPipeline device(ctx, ops, arc.camera(), bases, p);
  EXPECT_TRUE(field.builds_pyramids());
  EXPECT_FALSE(device.builds_pyramids());
  // A pipeline that may estimate from gradients needs the frame.
  auto no_image = field.push(PairExtras{});
  ASSERT_FALSE(no_image);
  EXPECT_NE(no_image.error().what.find("needs its image"), std::string::npos) << no_image.error().what;

  gpu::Buffer u(ctx, vision::float_bytes(k.width, k.height)), v(ctx, vision::float_bytes(k.width, k.height));
  int pairs = 0;
  for (int i = 0; i < arc.frames(); ++i) {
    SCOPED_TRACE(i);
    PairExtras a, b;
    std::optional<FlowField> f;
    if (i > 0) {
      f = arc.flow(i - 1);
      a.flow = &*f;
      gpu::upload(ctx, u, f->u.data(), f->u.bytes());
      gpu::upload(ctx, v, f->v.data(), f->v.bytes());
      b.flow_u = &u;
      b.flow_v = &v;
      a.distance = b.distance = arc.odometry_distance(i - 1);
    }
    auto ra = field.push(arc.frame(i), a);
    auto rb = device.push(b);
    ASSERT_TRUE(ra) << ra.error().what;
    ASSERT_TRUE(rb) << rb.error().what;
    ASSERT_EQ(bool(*ra), bool(*rb));
    if (!*ra) continue;
    ++pairs;
    const PairResult &x = **ra, &y = **rb;
    EXPECT_EQ(x.method, MotionMethod::Flow);
    EXPECT_EQ(y.method, MotionMethod::Flow);
    EXPECT_FALSE(y.gradients);
    EXPECT_LE((x.motion.rotation - y.motion.rotation).norm(), 1e-12);
    EXPECT_LE((x.motion.translation - y.motion.translation).norm(), 1e-12);
    EXPECT_EQ(x.depth_updated, y.depth_updated);
    EXPECT_TRUE(test::images_near(device.depth().fused_depth(), field.depth().fused_depth(), {.abs = 1e-6, .rel = 0.0}));
    // The motion is the arc's, not only the same for both (a flow that did not arrive would agree too).
    EXPECT_LT(rotation_error_deg(y.motion.rotation, arc.motion(i - 1).rotation), 0.1);
  }
  EXPECT_EQ(pairs, arc.frames() - 1);
  // A device flow comes as both buffers.
  PairExtras half;
  half.flow_u = &u;
  auto no_v = device.push(half);
  ASSERT_FALSE(no_v);
  EXPECT_NE(no_v.error().what.find("needs both its u and v"), std::string::npos) << no_v.error().what;
  // Without the gradient estimate, a pair must bring its flow.
  auto no_flow = device.push(PairExtras{});
  ASSERT_FALSE(no_flow);
  EXPECT_NE(no_flow.error().what.find("has no flow"), std::string::npos) << no_flow.error().what;
  EXPECT_EQ(ctx.validation_errors(), errors_before);
}

}  // namespace
