// The line pathway's pose-space registration (pathways/line_registration.hpp) on synthetic scenes with a
// known pose: end depths of lines from a depth image, goal lines lifted to 3D (depth, floor), EM from a
// perturbed prediction, and the grid search without one (coarse to fine), with clutter and missing lines.
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "mrnav/pathways/line_pathway.hpp"
#include "mrnav/pathways/line_registration.hpp"
#include "mrnav/sim/random.hpp"

namespace mrnav::pathways {

using nav::EndDepths;
namespace {

Intrinsics camera(int w = 320, int h = 240) {
  Intrinsics k;
  k.width = w, k.height = h;
  k.fx = k.fy = (w / 2.0) / std::tan(deg2rad(30.0));
  k.cx = (w - 1) / 2.0, k.cy = (h - 1) / 2.0;
  return k;
}
const CameraMount kMount{0.45, 0.1, 0.0};

// A lab-like scene in the goal's robot frame: a far wall 4.5 m ahead with a door and two posters, two
// boxes 1.6 m and 2.2 m ahead, and tile joints on the floor (x forward, y left, z up).
std::vector<Line3> scene() {
  std::vector<Line3> s;
  auto add = [&](Eigen::Vector3d a, Eigen::Vector3d b) { s.push_back({a, b, int(s.size())}); };
  auto rect_x = [&](double x, double y0, double y1, double z0, double z1) {  // a rectangle facing -x
    add({x, y0, z0}, {x, y1, z0});
    add({x, y1, z0}, {x, y1, z1});
    add({x, y1, z1}, {x, y0, z1});
    add({x, y0, z1}, {x, y0, z0});
  };
  rect_x(4.5, 1.5, 2.45, 0.0, 2.0);   // door
  rect_x(4.5, -0.0, -1.2, 1.1, 2.0);  // poster
  rect_x(4.5, -1.6, -3.0, 0.9, 1.9);  // whiteboard
  rect_x(1.6, 0.4, 1.0, 0.0, 0.55);   // box front
  rect_x(2.2, -0.4, -1.2, 0.0, 0.9);  // box front
  for (double x : {0.5, 1.0, 1.5, 2.0, 2.5}) add({x, -1.5, 0.0}, {x, 1.5, 0.0});  // floor joints
  add({0.3, -1.0, 0.0}, {3.0, -1.0, 0.0});
  return s;
}

// The image of the scene's lines from a robot at `goal_in_robot` (the goal's pose in the robot frame),
// clipped to the image; the lines wholly outside or behind are left out.
match::LineSet view(const std::vector<Line3>& lines, const Intrinsics& k, const Pose2& goal_in_robot) {
  const Eigen::Isometry3d cr = kMount.robot_from_camera().inverse();
  match::LineSet out;
  for (const Line3& l : lines) {
    auto to_cam = [&](const Eigen::Vector3d& p) {
      const Eigen::Vector2d xy = goal_in_robot * Eigen::Vector2d(p.x(), p.y());
      return Eigen::Vector3d(cr * Eigen::Vector3d(xy.x(), xy.y(), p.z()));
    };
    const Eigen::Vector3d a = to_cam(l.a), b = to_cam(l.b);
    if (a.z() < 0.2 || b.z() < 0.2) continue;
    Eigen::Vector2d p = k.project(a), q = k.project(b);
    // Clip by sampling (simple and exact enough for a test).
    const int n = 400;
    int first = -1, last = -1;
    for (int i = 0; i <= n; ++i) {
      const Eigen::Vector2d x = p + (q - p) * (double(i) / n);
      if (x.x() >= 0 && x.y() >= 0 && x.x() <= k.width - 1 && x.y() <= k.height - 1) {
        if (first < 0) first = i;
        last = i;
      }
    }
    if (first < 0 || last - first < 10) continue;
    const Eigen::Vector2d u = p + (q - p) * (double(first) / n), v = p + (q - p) * (double(last) / n);
    if ((v - u).norm() < 8.0) continue;
    out.push_back(match::make_line(u.x(), u.y(), v.x(), v.y()));
  }
  return out;
}

// Detector-like damage: ends jittered by a pixel, every fifth line missing, 30% clutter lines.
match::LineSet damaged(match::LineSet lines, const Intrinsics& k, uint64_t seed) {
  auto u = [&](uint64_t i, uint64_t j) { return sim::rnd::uniform(sim::rnd::hash({seed, i, j})); };
  match::LineSet out;
  for (size_t i = 0; i < lines.size(); ++i) {
    if (i % 5 == 3) continue;
    const match::Line& l = lines[i];
    out.push_back(match::make_line(l.x1 + 2 * u(i, 1) - 1, l.y1 + 2 * u(i, 2) - 1, l.x2 + 2 * u(i, 3) - 1,
                                   l.y2 + 2 * u(i, 4) - 1));
  }
  const size_t clutter = (3 * out.size()) / 10;
  for (size_t i = 0; i < clutter; ++i) {
    const double x = u(100 + i, 1) * (k.width - 1), y = u(100 + i, 2) * (k.height - 1);
    const double a = 2 * kPi * u(100 + i, 3), len = 10 + 40 * u(100 + i, 4);
    out.push_back(match::make_line(x, y, std::clamp(x + len * std::cos(a), 0.0, k.width - 1.0),
                                   std::clamp(y + len * std::sin(a), 0.0, k.height - 1.0)));
  }
  return out;
}

double position_error(const Pose2& a, const Pose2& b) { return std::hypot(a.x - b.x, a.y - b.y); }
double heading_error_deg(const Pose2& a, const Pose2& b) { return rad2deg(std::abs(wrap_angle(a.theta - b.theta))); }

TEST(LineEndDepths, PlaneAndDepthEdge) {
  // A wall 3 m ahead on the left half of the image, 6 m on the right half (camera z).
  const Intrinsics k = camera(160, 120);
  ImageF depth(160, 120);
  for (int v = 0; v < 120; ++v)
    for (int u = 0; u < 160; ++u) depth(u, v) = u < 80 ? 3.0f : 6.0f;
  const match::LineSet lines = {
      match::make_line(10, 20, 60, 100),   // on the near wall
      match::make_line(100, 30, 150, 40),  // on the far wall
      match::make_line(40, 60, 120, 60),   // across the depth edge
      match::make_line(200, 10, 210, 10),  // outside the depth image
  };
  const auto d = line_end_depths(lines, depth);
  ASSERT_EQ(d.size(), lines.size());
  EXPECT_NEAR(d[0][0], 3.0, 1e-4);
  EXPECT_NEAR(d[0][1], 3.0, 1e-4);
  EXPECT_NEAR(d[1][0], 6.0, 1e-4);
  EXPECT_NEAR(d[1][1], 6.0, 1e-4);
  EXPECT_TRUE(std::isnan(d[2][0]) && std::isnan(d[2][1]));
  EXPECT_TRUE(std::isnan(d[3][0]) && std::isnan(d[3][1]));
  // The same lines in an image twice the depth's size: the depth is read at the scaled pixels.
  match::LineSet twice;
  for (const auto& l : lines) twice.push_back(match::make_line(2 * l.x1 + 0.5, 2 * l.y1 + 0.5, 2 * l.x2 + 0.5, 2 * l.y2 + 0.5));
  const auto d2 = line_end_depths(twice, depth, 320, 240);
  EXPECT_NEAR(d2[0][0], 3.0, 1e-4);
  EXPECT_NEAR(d2[1][1], 6.0, 1e-4);
  (void)k;
}

TEST(LiftGoalLines, DepthFloorAndNeither) {
  const Intrinsics k = camera();
  const std::vector<Line3> truth = scene();
  const match::LineSet lines = view(truth, k, Pose2{});
  ASSERT_GE(lines.size(), 15u);
  // End depths from the truth: the camera z of each end (the view keeps the scene's order for lines
  // wholly inside the image; match by re-projection instead of by index).
  std::vector<EndDepths> depths;
  const Eigen::Isometry3d cr = kMount.robot_from_camera().inverse();
  for (const match::Line& l : lines) {
    EndDepths e{std::nanf(""), std::nanf("")};
    for (const Line3& t : truth) {
      const Eigen::Vector3d a = cr * t.a, b = cr * t.b;
      if (a.z() <= 0 || b.z() <= 0) continue;
      const Eigen::Vector2d p = k.project(a), q = k.project(b);
      const Eigen::Vector2d d = (q - p).normalized(), n(-d.y(), d.x());
      auto off = [&](double x, double y) { return std::abs(n.dot(Eigen::Vector2d(x, y) - p)); };
      if (off(l.x1, l.y1) > 0.01 || off(l.x2, l.y2) > 0.01) continue;
      // Camera z along the segment: 1/z is affine in the image parameter.
      auto z_at = [&](double x, double y) {
        const double s = (Eigen::Vector2d(x, y) - p).dot(q - p) / (q - p).squaredNorm();
        return float(1.0 / ((1 - s) / a.z() + s / b.z()));
      };
      e = {z_at(l.x1, l.y1), z_at(l.x2, l.y2)};
      break;
    }
    depths.push_back(e);
  }
  const LineRegParams p;
  const auto lifted = lift_goal_lines(lines, depths, k, kMount, p);
  EXPECT_EQ(lifted.size(), lines.size());
  // Every lifted end lies on a scene line (within a centimetre).
  auto on_scene = [&](const Eigen::Vector3d& x) {
    double best = 1e9;
    for (const Line3& t : truth) {
      const Eigen::Vector3d d = t.b - t.a;
      const double s = std::clamp((x - t.a).dot(d) / d.squaredNorm(), 0.0, 1.0);
      best = std::min(best, (t.a + s * d - x).norm());
    }
    return best;
  };
  for (const Line3& l : lifted) {
    EXPECT_LT(on_scene(l.a), 0.01) << l.a.transpose();
    EXPECT_LT(on_scene(l.b), 0.01) << l.b.transpose();
  }
  // Without depth only the floor lines within floor_range_m are lifted, and onto the floor.
  const auto floor_only = lift_goal_lines(lines, {}, k, kMount, p);
  EXPECT_GE(floor_only.size(), 4u);
  EXPECT_LT(floor_only.size(), lifted.size());
  for (const Line3& l : floor_only) {
    EXPECT_DOUBLE_EQ(l.a.z(), 0.0);
    EXPECT_DOUBLE_EQ(l.b.z(), 0.0);
    EXPECT_LE(l.a.head<2>().norm(), p.floor_range_m + 1e-9);
    EXPECT_LT(on_scene(l.a), 0.01) << l.a.transpose();
    EXPECT_LT(on_scene(l.b), 0.01) << l.b.transpose();
  }
}

TEST(LineRegistrar, EmFromAPerturbedPrediction) {
  const Intrinsics k = camera();
  const std::vector<Line3> goal = scene();
  LineRegistrar reg(goal, k, kMount, LineRegParams{});
  int ok = 0, n = 0;
  for (const Pose2 truth : {Pose2{0.0, 0.0, 0.0}, Pose2{1.0, 0.2, deg2rad(5.0)}, Pose2{2.5, -0.4, deg2rad(-10.0)},
                            Pose2{0.4, 0.3, deg2rad(12.0)}}) {
    const match::LineSet current = damaged(view(goal, k, truth), k, uint64_t(++n));
    const Pose2 start{truth.x + 0.2, truth.y - 0.15, truth.theta + deg2rad(3.0)};
    const auto f = reg.register_from(current, start);
    ASSERT_TRUE(f) << "truth " << truth.x << " " << truth.y;
    EXPECT_GE(f->matched, 8);
    EXPECT_GT(f->coverage, 0.5);
    const bool good = position_error(f->goal_in_robot, truth) < 0.05 && heading_error_deg(f->goal_in_robot, truth) < 1.0;
    ok += good;
    EXPECT_TRUE(good) << "truth (" << truth.x << ", " << truth.y << ", " << rad2deg(truth.theta) << "), fit ("
                      << f->goal_in_robot.x << ", " << f->goal_in_robot.y << ", " << rad2deg(f->goal_in_robot.theta)
                      << ")";
  }
  EXPECT_EQ(ok, n);
}

TEST(LineRegistrar, EmRefusesLinesOfAnotherScene) {
  const Intrinsics k = camera();
  LineRegistrar reg(scene(), k, kMount, LineRegParams{});
  // Clutter alone: a fit, if any, explains little of the goal.
  match::LineSet clutter = damaged({}, k, 7);
  for (int i = 0; i < 30; ++i) clutter.push_back(match::make_line(10 + 9 * i, 20, 14 + 9 * i, 200));
  const auto f = reg.register_from(clutter, Pose2{1.0, 0.0, 0.0});
  if (f) {
    EXPECT_LT(f->coverage, 0.3);
  }
}

TEST(LineRegistrar, SearchWithoutAPrediction) {
  const Intrinsics k = camera();
  const std::vector<Line3> goal = scene();
  LineRegistrar reg(goal, k, kMount, LineRegParams{});
  int ok = 0, n = 0;
  // Goal poses between grid cells (the grid: x every 0.5 m, y every 0.25 m, theta every 2 degrees).
  for (const Pose2 truth : {Pose2{0.3, 0.1, deg2rad(3.0)}, Pose2{1.7, -0.35, deg2rad(-7.0)}, Pose2{2.9, 0.6, deg2rad(11.0)},
                            Pose2{0.9, -0.2, deg2rad(-15.0)}}) {
    const match::LineSet current = damaged(view(goal, k, truth), k, uint64_t(100 + ++n));
    const auto f = reg.search(current);
    ASSERT_TRUE(f);
    const bool good = position_error(f->goal_in_robot, truth) < 0.05 && heading_error_deg(f->goal_in_robot, truth) < 1.0;
    ok += good;
    EXPECT_TRUE(good) << "truth (" << truth.x << ", " << truth.y << ", " << rad2deg(truth.theta) << "), search ("
                      << f->goal_in_robot.x << ", " << f->goal_in_robot.y << ", " << rad2deg(f->goal_in_robot.theta)
                      << "), confidence " << f->confidence;
    EXPECT_GT(f->confidence, 0.0);
  }
  EXPECT_EQ(ok, n);
}

TEST(LineRegistrar, ChamferPeaksAtTheTruePose) {
  const Intrinsics k = camera();
  const std::vector<Line3> goal = scene();
  LineRegistrar reg(goal, k, kMount, LineRegParams{});
  const Pose2 truth{1.2, 0.1, deg2rad(4.0)};
  reg.prepare_chamfer(view(goal, k, truth));
  const double at = reg.chamfer_score(truth);
  EXPECT_GT(at, 0.0);
  for (const Pose2 off : {Pose2{0.5, 0, 0}, Pose2{0, 0.25, 0}, Pose2{0, 0, deg2rad(4.0)}, Pose2{-0.5, -0.25, 0}})
    EXPECT_LT(reg.chamfer_score(Pose2{truth.x + off.x, truth.y + off.y, truth.theta + off.theta}), at);
  // A wider chamfer distance scores the same pose at least as high (the coarse level's basin).
  EXPECT_GE(reg.chamfer_score(truth, 2.0 * reg.params().chamfer_px), at);
}

}  // namespace
}  // namespace mrnav::pathways
