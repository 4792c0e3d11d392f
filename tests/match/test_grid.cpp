// Occupancy grids from depth and the correlative grid matcher: the distance transform against brute
// force, grids of rendered views with known geometry, branch and bound against brute force on every
// case, and recovered poses against the rendered ground truth.
#include <algorithm>
#include <random>

#include <gtest/gtest.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/match/grid.hpp"
#include "mrnav/match/grid_match.hpp"
#include "mrnav/match/synthetic.hpp"
#include "test_support.hpp"

using namespace mrnav;
using namespace mrnav::match;

namespace {

Intrinsics test_camera() {
  Intrinsics k;
  k.fx = k.fy = 130.0;
  k.cx = 79.5, k.cy = 59.5;
  k.width = 160, k.height = 120;
  return k;
}

CameraMount test_mount() { return {.height = 0.4, .forward = 0.1, .tilt = deg2rad(5.0)}; }

TEST(DistanceTransform, MatchesBruteForce) {
  std::mt19937 rng(3);
  for (auto [w, h] : {std::pair{1, 1}, {13, 7}, {40, 33}}) {
    ImageU8 mask(w, h, 0);
    for (auto& m : mask.pixels()) m = (rng() % 17) == 0;
    mask(w / 2, h / 2) = 1;
    const ImageD d = squared_distance_transform(mask);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        double best = 1e300;
        for (int v = 0; v < h; ++v)
          for (int u = 0; u < w; ++u)
            if (mask(u, v)) best = std::min(best, double((u - x) * (u - x) + (v - y) * (v - y)));
        ASSERT_EQ(d(x, y), best) << x << "," << y;
      }
  }
}

// A wall 2 m ahead, seen by a level camera: occupied cells at x = 2 m across the field of view, seen
// free space before it, unknown behind it and outside the wedge; the floor is not an obstacle.
TEST(Grid, WallAheadGivesHitsVisibilityAndUnknown) {
  synth::World world;
  world.boxes.push_back({2.1, -5, 2.3, 5, 0, 2.5});  // camera at x = 0.1, so 2 m from the camera
  const Intrinsics k = test_camera();
  const CameraMount mount{.height = 0.4, .forward = 0.1, .tilt = 0.0};
  const ImageF depth = synth::render_depth(world, {}, mount, k);
  GridParams p;
  const OccupancyGrid g = grid_from_depth(depth, k, mount, p);
  const GridGeometry& geo = g.geo;
  const int wall_ix = geo.ix_of(2.1 + 1e-6);
  const double half_fov = std::atan((k.cx + 0.5) / k.fx);
  int hits = 0;
  for (int iy = 0; iy < geo.ny; ++iy)
    for (int ix = 0; ix < geo.nx; ++ix) {
      const Eigen::Vector2d c = geo.centre(ix, iy);
      const double bearing = std::atan2(c.y(), c.x() - 0.1);
      if (g.occupied(ix, iy)) {
        ++hits;
        EXPECT_EQ(ix, wall_ix) << "occupied cell off the wall at " << c.transpose();
      }
      if (std::abs(bearing) < half_fov - 0.05 && c.x() > 0.6 && ix < wall_ix) {
        EXPECT_EQ(g.seen(ix, iy), 1) << c.transpose();
      }
      if (ix > wall_ix + 1) {
        EXPECT_EQ(g.seen(ix, iy), 0) << "behind the wall " << c.transpose();
      }
      if (std::abs(bearing) > half_fov + 0.05) {
        EXPECT_EQ(g.seen(ix, iy), 0) << "outside the wedge " << c.transpose();
      }
    }
  // The wall spans 2 * 2 m * tan(half fov) of width at 5 cm cells.
  EXPECT_NEAR(hits, 2 * 2.0 * std::tan(half_fov) / p.cell, 4);
}

// Free space only up to measured depth (GridParams::free_needs_depth): the wall 2 m ahead with the
// depth of the image's right half missing. By default the missing half is seen free up to max_range;
// with the option it is unknown, and the measured left half is still seen free up to the wall.
TEST(Grid, FreeSpaceStopsAtMeasuredDepth) {
  synth::World world;
  world.boxes.push_back({2.1, -5, 2.3, 5, 0, 2.5});
  const Intrinsics k = test_camera();
  const CameraMount mount{.height = 0.4, .forward = 0.1, .tilt = 0.0};
  ImageF depth = synth::render_depth(world, {}, mount, k);
  for (int y = 0; y < k.height; ++y)
    for (int x = k.width / 2; x < k.width; ++x) depth(x, y) = 0.0f;  // image right = robot right (y < 0)
  GridParams p;
  const OccupancyGrid everywhere = grid_from_depth(depth, k, mount, p);
  p.free_needs_depth = true;
  const OccupancyGrid measured = grid_from_depth(depth, k, mount, p);
  ASSERT_TRUE(std::ranges::equal(measured.occupied.pixels(), everywhere.occupied.pixels()));
  const GridGeometry& geo = measured.geo;
  const double half_fov = std::atan((k.cx + 0.5) / k.fx);
  int left_free = 0, right_free_default = 0;
  for (int iy = 0; iy < geo.ny; ++iy)
    for (int ix = 0; ix < geo.nx; ++ix) {
      const Eigen::Vector2d c = geo.centre(ix, iy);
      const double bearing = std::atan2(c.y(), c.x() - 0.1);
      if (c.x() < 0.6 || c.x() > 2.0 || std::abs(bearing) > half_fov - 0.05) continue;
      if (bearing > 0.05) {
        EXPECT_EQ(measured.seen(ix, iy), 1) << "measured side " << c.transpose();
        left_free += measured.seen(ix, iy);
      } else if (bearing < -0.05) {
        EXPECT_EQ(measured.seen(ix, iy), 0) << "no depth: unknown " << c.transpose();
        right_free_default += everywhere.seen(ix, iy);
      }
    }
  EXPECT_GT(left_free, 100);
  EXPECT_GT(right_free_default, 100) << "the default marks the missing half free";
  // Beyond the wall's range the default's missing half is free up to max_range; the option's is not.
  EXPECT_EQ(everywhere.seen(geo.ix_of(3.0), geo.iy_of(-0.5)), 1);
  EXPECT_EQ(measured.seen(geo.ix_of(3.0), geo.iy_of(-0.5)), 0);
}

// Each cell's spread (from_depth_with_spread): the mean of its points' depth deviation times the ray's
// floor component, so it grows with the deviation; zero deviation, zero spread; from_depth has none.
TEST(Grid, SpreadGrowsWithTheDepthDeviation) {
  synth::World world;
  world.boxes.push_back({3.1, -5, 3.3, 5, 0, 2.5});
  const Intrinsics k = test_camera();
  const CameraMount mount{.height = 0.4, .forward = 0.1, .tilt = 0.0};
  const ImageF depth = synth::render_depth(world, {}, mount, k);
  const GridBuilder b(k, mount, GridParams{});
  EXPECT_TRUE(b.from_depth(depth)->spread.empty());
  auto spread_at = [&](float sigma, int ix, int iy) {
    const auto g = b.from_depth_with_spread(depth, ImageF(k.width, k.height, sigma));
    EXPECT_TRUE(g.has_value());
    EXPECT_TRUE(g->occupied(ix, iy));
    EXPECT_NEAR(g->spread_origin.x(), 0.1, 1e-9);
    return g->spread(ix, iy);
  };
  const GridGeometry geo = GridParams{}.geometry();
  const int ix = geo.ix_of(3.1 + 1e-6), centre = geo.iy_of(0.0), side = geo.iy_of(1.5);
  EXPECT_EQ(spread_at(0.0f, ix, centre), 0.0f);
  // Straight ahead the ray's floor component is 1; 1.5 m to the side it is 1 / cos(bearing).
  EXPECT_NEAR(spread_at(0.1f, ix, centre), 0.1, 0.002);
  EXPECT_NEAR(spread_at(0.2f, ix, centre), 0.2, 0.004);
  EXPECT_NEAR(spread_at(0.2f, ix, side), 0.2 * std::hypot(3.0, 1.5) / 3.0, 0.01);
  EXPECT_FALSE(b.from_depth_with_spread(depth, ImageF(10, 10)).has_value());
}

// The free path ahead: the wall 2 m ahead of the robot (its near cell edge), nothing when the corridor
// is open, and one stray cell is not an obstacle.
TEST(Grid, ClearAheadFindsTheWallInTheRobotsCorridor) {
  synth::World world;
  world.boxes.push_back({2.1, -5, 2.3, 5, 0, 2.5});
  const Intrinsics k = test_camera();
  const CameraMount mount{.height = 0.4, .forward = 0.1, .tilt = 0.0};
  GridParams p;
  OccupancyGrid g = grid_from_depth(synth::render_depth(world, {}, mount, k), k, mount, p);
  EXPECT_NEAR(g.clear_ahead(0.3, 3), 2.1, p.cell);

  // A box 1 m ahead but 0.6 m to the left: outside a 0.3 m corridor, inside a 0.8 m one.
  OccupancyGrid side(p.geometry());
  for (int i = 0; i < 4; ++i) side.occupied(side.geo.ix_of(1.0), side.geo.iy_of(0.6 + 0.05 * i)) = 1;
  EXPECT_TRUE(std::isinf(side.clear_ahead(0.3, 3)));
  EXPECT_NEAR(side.clear_ahead(0.8, 3), 1.0, p.cell);

  // One cell 0.5 m ahead under the wall's three: ignored with min_cells 3, the obstacle with 1.
  g.occupied(g.geo.ix_of(0.5), g.geo.iy_of(0.0)) = 1;
  EXPECT_NEAR(g.clear_ahead(0.3, 3), 2.1, p.cell);
  EXPECT_NEAR(g.clear_ahead(0.3, 1), 0.5, p.cell);
  // Behind the robot does not count.
  OccupancyGrid empty(p.geometry());
  EXPECT_TRUE(std::isinf(empty.clear_ahead(0.3, 1)));
}

// The freer side ahead: seen-free cells less occupied ones, left (y > 0) against right, within range.
TEST(Grid, FreerSideCountsSeenFreeLessOccupied) {
  GridParams p;
  OccupancyGrid g(p.geometry());
  EXPECT_EQ(g.freer_side(2.0), 0) << "nothing seen: neither";
  auto mark = [&](double x, double y, bool occ) {
    const int ix = g.geo.ix_of(x), iy = g.geo.iy_of(y);
    g.seen(ix, iy) = 1;
    g.occupied(ix, iy) = occ ? 1 : 0;
  };
  // Both sides seen free over the same cells; then a wall on the right: the left is freer.
  for (int i = 0; i < 10; ++i) mark(0.5 + 0.1 * i, 0.5, false), mark(0.5 + 0.1 * i, -0.5, false);
  EXPECT_EQ(g.freer_side(2.0), 0);
  for (int i = 0; i < 4; ++i) mark(1.0, -0.3 - 0.05 * i, true);
  EXPECT_EQ(g.freer_side(2.0), 1);
  // More free floor on the right outweighs its wall; beyond the range it does not count.
  for (int i = 0; i < 12; ++i) mark(1.2, -1.0 - 0.05 * i, false);
  EXPECT_EQ(g.freer_side(2.0), -1);
  EXPECT_EQ(g.freer_side(0.9), 0) << "within 0.9 m both sides hold the same free cells";
}

// The per-column buffer gives the same obstacles as the full depth image (within a cell).
TEST(Grid, ColumnBufferAgreesWithDepthImage) {
  const synth::World world = synth::example_room(11, 6.0, 5.0);
  const Intrinsics k = test_camera();
  const CameraMount mount = test_mount();
  const ImageF depth = synth::render_depth(world, {-1.0, 0.2, 0.1}, mount, k);
  GridParams p;
  const OccupancyGrid full = grid_from_depth(depth, k, mount, p);
  const std::vector<float> cols = nearest_column_depth(depth, k, mount, p);
  const OccupancyGrid compact = grid_from_columns(cols, k, mount, p);
  ASSERT_GT(compact.occupied_count(), 20);
  // Every column hit lies within one cell of an obstacle of the full grid.
  for (const auto& c : compact.occupied_points()) {
    bool near = false;
    for (int dx = -1; dx <= 1 && !near; ++dx)
      for (int dy = -1; dy <= 1 && !near; ++dy) {
        const int ix = full.geo.ix_of(c.x()) + dx, iy = full.geo.iy_of(c.y()) + dy;
        near = full.geo.contains(ix, iy) && full.occupied(ix, iy);
      }
    EXPECT_TRUE(near) << c.transpose();
  }
}

TEST(Grid, RejectsMismatchedInputs) {
  const Intrinsics k = test_camera();
  EXPECT_THROW(grid_from_depth(ImageF(10, 10), k, test_mount(), {}), InputError);
  EXPECT_THROW(grid_from_columns(std::vector<float>(3), k, test_mount(), {}), InputError);
  // The per-frame calls report, they do not throw; the setup (constructor) throws.
  const GridBuilder builder(k, test_mount(), {});
  EXPECT_FALSE(builder.from_depth(ImageF(10, 10)).has_value());
  EXPECT_FALSE(builder.from_columns(std::vector<float>(3)).has_value());
  EXPECT_FALSE(builder.column_depth(ImageF(3, 3)).has_value());
  Intrinsics bad = k;
  bad.fx = 0;
  EXPECT_THROW(GridBuilder(bad, test_mount(), {}), InputError);
  GridParams p;
  p.cell = 0;
  EXPECT_THROW(p.validate(), InputError);
}

struct Case {
  uint32_t seed;
  Pose2 goal, current;  // robot poses in the world
};

std::vector<Case> cases(int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(-1.6, -0.6), uy(-0.4, 0.4), ut(-0.25, 0.25), step(-0.5, 0.5);
  std::vector<Case> out;
  for (int i = 0; i < n; ++i) {
    Case c;
    c.seed = rng();
    c.goal = {ux(rng) + 0.6, uy(rng), ut(rng)};
    c.current = {c.goal.x - 0.8 + step(rng), c.goal.y + step(rng), c.goal.theta + 0.6 * ut(rng)};
    out.push_back(c);
  }
  return out;
}

// A 6 x 5 m room seen out to 5 m (Kinect-like range), 5 cm cells: 100 x 200 cells.
GridParams room_grid() {
  GridParams p;
  p.max_range = 5.0;
  return p;
}

OccupancyGrid view(const synth::World& w, const Pose2& robot, const GridParams& p) {
  const Intrinsics k = test_camera();
  return grid_from_depth(synth::render_depth(w, robot, test_mount(), k), k, test_mount(), p);
}

// The exact search returns the brute-force optimum (same lattice point, same score) on every case,
// with far fewer evaluations.
TEST(GridMatcher, BranchAndBoundEqualsBruteForceOnEveryCase) {
  const GridParams gp = room_grid();
  GridMatchParams mp;
  mp.max_translation_m = 1.0;
  mp.max_rotation_deg = 20.0;
  int64_t bb_evals = 0, bf_evals = 0;
  for (const Case& c : cases(12, 7)) {
    const synth::World w = synth::example_room(c.seed, 6.0, 5.0);
    const OccupancyGrid goal = view(w, c.goal, gp), current = view(w, c.current, gp);
    GridMatchParams bf = mp;
    bf.brute_force = true;
    const auto a = GridMatcher(goal, mp).match(current);
    const auto b = GridMatcher(goal, bf).match(current);
    ASSERT_TRUE(a && b);
    EXPECT_EQ(a->raw_score, b->raw_score);
    EXPECT_EQ(a->rotation_index, b->rotation_index);
    EXPECT_EQ(a->tx_cells, b->tx_cells);
    EXPECT_EQ(a->ty_cells, b->ty_cells);
    EXPECT_EQ(a->rival_score, b->rival_score);  // the second (rival) search is exact too
    bb_evals += a->evaluations, bf_evals += b->evaluations;
  }
  EXPECT_LT(bb_evals * 5, bf_evals) << bb_evals << " vs " << bf_evals;
}

// Recovered pose of the goal in the current robot frame against the rendered truth: translation within
// 2% of the 5 m scene (10 cm, two cells) and rotation within 1 degree (under two rotation steps).
TEST(GridMatcher, RecoversKnownPosesFromRenderedViews) {
  const GridParams gp = room_grid();
  GridMatchParams mp;
  int ok = 0, n = 0;
  for (const Case& c : cases(16, 21)) {
    const synth::World w = synth::example_room(c.seed, 6.0, 5.0);
    const OccupancyGrid goal = view(w, c.goal, gp), current = view(w, c.current, gp);
    const auto m = GridMatcher(goal, mp).match(current);
    ASSERT_TRUE(m);
    const Pose2 truth = c.current.inverse() * c.goal;
    const double et = std::hypot(m->goal_in_current.x - truth.x, m->goal_in_current.y - truth.y);
    const double er = std::abs(wrap_angle(m->goal_in_current.theta - truth.theta));
    ++n;
    const bool good = et <= 0.02 * gp.max_range && er <= deg2rad(1.0);
    ok += good;
    EXPECT_TRUE(good) << "seed " << c.seed << " goal " << c.goal.x << " " << c.goal.y << " " << c.goal.theta
                      << " current " << c.current.x << " " << c.current.y << " " << c.current.theta << ": translation error " << et << " m, rotation error " << rad2deg(er)
                      << " deg (step " << rad2deg(m->rotation_step) << "), score " << m->score << " overlap "
                      << m->overlap;
    EXPECT_GT(m->overlap, 0.2);
  }
  RecordProperty("success", testing::PrintToString(ok) + "/" + testing::PrintToString(n));
}

// Sign convention (docs/algorithms.md B 6): the robot 1 m directly behind the goal sees the goal at (1, 0, 0).
TEST(GridMatcher, RobotOneMetreBehindGoalSeesGoalAtOneZeroZero) {
  const synth::World w = synth::example_room(5, 6.0, 5.0);
  const GridParams gp = room_grid();
  const OccupancyGrid goal = view(w, {-0.2, 0.0, 0.0}, gp), current = view(w, {-1.2, 0.0, 0.0}, gp);
  const auto m = GridMatcher(goal, {}).match(current);
  ASSERT_TRUE(m);
  EXPECT_NEAR(m->goal_in_current.x, 1.0, gp.cell);
  EXPECT_NEAR(m->goal_in_current.y, 0.0, gp.cell);
  EXPECT_NEAR(m->goal_in_current.theta, 0.0, m->rotation_step);
  EXPECT_GT(m->confidence, 0.0);
  EXPECT_LE(m->confidence, 1.0);
}

// The compact per-column buffer (what the egomotion stage hands over) through the matcher.
TEST(GridMatcher, RecoversPosesFromColumnBuffers) {
  const GridParams gp = room_grid();
  const Intrinsics k = test_camera();
  int ok = 0, n = 0;
  for (const Case& c : cases(10, 33)) {
    const synth::World w = synth::example_room(c.seed, 6.0, 5.0);
    auto columns = [&](const Pose2& robot) {
      const ImageF depth = synth::render_depth(w, robot, test_mount(), k);
      return grid_from_columns(nearest_column_depth(depth, k, test_mount(), gp), k, test_mount(), gp);
    };
    const auto m = GridMatcher(columns(c.goal), {}).match(columns(c.current));
    ASSERT_TRUE(m);
    const Pose2 truth = c.current.inverse() * c.goal;
    const double et = std::hypot(m->goal_in_current.x - truth.x, m->goal_in_current.y - truth.y);
    const double er = std::abs(wrap_angle(m->goal_in_current.theta - truth.theta));
    ++n, ok += et <= 0.02 * gp.max_range && er <= deg2rad(1.0);
  }
  // One obstacle per column is a sparser picture than the whole depth image: most, not all.
  EXPECT_GE(ok, n - 2) << ok << " of " << n;
}

// A lone pair of parallel walls (a corridor) does not fix the position along it: low confidence; a
// furnished room does.
TEST(GridMatcher, ConfidenceIsLowAlongACorridor) {
  synth::World corridor;
  corridor.boxes.push_back({-5, -1.1, 5, -1.0, 0, 2.5});
  corridor.boxes.push_back({-5, 1.0, 5, 1.1, 0, 2.5});
  const GridParams gp = room_grid();
  const auto a = GridMatcher(view(corridor, {0, 0, 0}, gp), {}).match(view(corridor, {-0.7, 0.1, 0.05}, gp));
  const synth::World room = synth::example_room(5, 6.0, 5.0);
  const auto b = GridMatcher(view(room, {-0.2, 0, 0}, gp), {}).match(view(room, {-0.9, 0.1, 0.05}, gp));
  ASSERT_TRUE(a && b);
  EXPECT_LT(a->confidence, 0.05) << "corridor rival " << a->rival_score << " vs " << a->score;
  EXPECT_GT(b->confidence, 3 * a->confidence) << b->confidence << " vs " << a->confidence;
}

// A goal cell with a spread scores a current point displaced along its camera ray as the kernel
// exp(-a^2 / (2 (sigma^2 + s^2))) says, and one displaced across the ray as without the spread.
TEST(GridMatcher, SpreadWidensTheKernelAlongTheRayOnly) {
  GridParams gp;
  OccupancyGrid goal(gp.geometry());
  const GridGeometry& geo = goal.geo;
  const int gx = geo.ix_of(3.0), gy = geo.iy_of(0.0);
  goal.occupied(gx, gy) = 1;
  std::fill(goal.seen.pixels().begin(), goal.seen.pixels().end(), uint8_t{1});
  const Eigen::Vector2d cell = geo.centre(gx, gy);
  GridMatchParams mp;
  mp.max_translation_m = 0.0, mp.max_rotation_deg = 0.0;  // the score at the identity: the table's value
  auto score = [&](const OccupancyGrid& g, Eigen::Vector2d at) {
    OccupancyGrid current(geo);
    current.occupied(geo.ix_of(at.x()), geo.iy_of(at.y())) = 1;
    const auto m = GridMatcher(g, mp).match(current);
    EXPECT_TRUE(m.has_value());
    return m ? m->score : -1.0;
  };
  OccupancyGrid spread = goal;
  spread.spread = ImageF(geo.nx, geo.ny, 0.0f);
  spread.spread(gx, gy) = 0.4f;
  spread.spread_origin = {cell.x() - 3.0, cell.y()};  // the ray runs along x
  const Eigen::Vector2d along = cell + Eigen::Vector2d(0.3, 0.0), across = cell + Eigen::Vector2d(0.0, 0.3);
  const double sigma = mp.sigma_m, s = 0.4;
  EXPECT_NEAR(score(spread, along), std::exp(-0.09 / (2 * (sigma * sigma + s * s))), 0.002);
  EXPECT_LT(score(goal, along), 0.001);
  EXPECT_NEAR(score(spread, across), score(goal, across), 0.001);
  EXPECT_NEAR(score(spread, cell), 1.0, 1e-4);
}

TEST(GridMatcher, EmptyCurrentGridIsAnErrorNotAThrow) {
  const synth::World w = synth::example_room(5, 6.0, 5.0);
  const OccupancyGrid goal = view(w, {}, room_grid());
  const OccupancyGrid empty(goal.geo);
  const auto m = GridMatcher(goal, {}).match(empty);
  EXPECT_FALSE(m.has_value());
  EXPECT_THROW(GridMatcher(empty, {}), InputError);
}

// Real Kinect depth (TUM fr1/desk, first frame; camera 1.63 m up, pitched 40 degrees down, from its
// ground-truth pose) as the goal; the current view is the same measured point cloud seen from 0.3 m
// further back, 0.1 m to the side and turned 4 degrees (re-projected with a z-buffer, so its holes and
// noise are the sensor's). The matcher must recover that motion.
TEST(GridMatcher, RealKinectDepthUnderAKnownMotion) {
  MRNAV_REQUIRE_DATA(path, "rgbd/tum-fr1-desk-a/dep_prev.png");
  const ImageU16 raw = io::read_u16(path);
  Intrinsics k;
  k.fx = 517.3, k.fy = 516.5, k.cx = 318.6, k.cy = 255.3, k.width = raw.width(), k.height = raw.height();
  const CameraMount mount{.height = 1.63, .forward = 0.0, .tilt = deg2rad(40.0)};
  ImageF goal_depth(raw.width(), raw.height());
  for (size_t i = 0; i < raw.size(); ++i) goal_depth[i] = float(raw[i] / 5000.0);
  // Current robot pose in the goal robot frame, and the re-projection into its camera.
  const Pose2 current_in_goal{-0.3, 0.1, deg2rad(4.0)};
  Eigen::Isometry3d gc = Eigen::Isometry3d::Identity();
  gc.linear() = Eigen::AngleAxisd(current_in_goal.theta, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  gc.translation() = Eigen::Vector3d(current_in_goal.x, current_in_goal.y, 0);
  const Eigen::Isometry3d cam_from_goal_cam =
      (gc * mount.robot_from_camera()).inverse() * mount.robot_from_camera();
  ImageF cur_depth(raw.width(), raw.height(), 0.0f);
  for (int v = 0; v < raw.height(); ++v)
    for (int u = 0; u < raw.width(); ++u) {
      const float z = goal_depth(u, v);
      if (!(z > 0)) continue;
      const Eigen::Vector3d p = cam_from_goal_cam * Eigen::Vector3d(z * k.ray(u, v));
      if (p.z() <= 0.1) continue;
      const int cu = int(std::lround(k.fx * p.x() / p.z() + k.cx)), cv = int(std::lround(k.fy * p.y() / p.z() + k.cy));
      if (cu < 0 || cv < 0 || cu >= k.width || cv >= k.height) continue;
      float& d = cur_depth(cu, cv);
      if (d == 0 || p.z() < d) d = float(p.z());
    }
  GridParams gp;
  gp.cell = 0.03, gp.max_range = 3.0;
  const OccupancyGrid goal = grid_from_depth(goal_depth, k, mount, gp);
  const OccupancyGrid cur = grid_from_depth(cur_depth, k, mount, gp);
  ASSERT_GT(goal.occupied_count(), 100);
  GridMatchParams mp;
  mp.max_translation_m = 0.6;
  const auto m = GridMatcher(goal, mp).match(cur);
  ASSERT_TRUE(m);
  const Pose2 truth = current_in_goal.inverse();
  EXPECT_NEAR(m->goal_in_current.x, truth.x, 2 * gp.cell);
  EXPECT_NEAR(m->goal_in_current.y, truth.y, 2 * gp.cell);
  EXPECT_NEAR(rad2deg(m->goal_in_current.theta), rad2deg(truth.theta), 1.0);
}

}  // namespace
