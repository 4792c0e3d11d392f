// Generated rooms (sim/generator.hpp): the same seed gives the same file, every room of the first 50
// seeds parses, lies inside the documented distributions (docs/rooms.md) and has a free path from start
// to goal; the free-path check sees a blocked room; a changed room is a small, seeded change.
#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "mrnav/core/error.hpp"
#include "mrnav/sim/generator.hpp"
#include "mrnav/sim/robot_model.hpp"
#include "mrnav/sim/scenario.hpp"

namespace mrnav::sim {
namespace {

Scenario parse(const std::string& text) { return parse_scenario(text, "generated"); }

TEST(Generator, SameSeedSameFile) {
  for (const RoomStyle style : {RoomStyle::Any, RoomStyle::Office, RoomStyle::Corridor, RoomStyle::Hall}) {
    const std::string a = generate_room(17, style), b = generate_room(17, style);
    EXPECT_EQ(a, b) << room_style_name(style);
    EXPECT_NE(a, generate_room(18, style)) << room_style_name(style);
  }
}

TEST(Generator, StyleNames) {
  for (const char* name : {"office", "corridor", "hall", "any"}) EXPECT_EQ(room_style_name(room_style(name)), name);
  EXPECT_THROW(room_style("kitchen"), InputError);
}

TEST(Generator, RoomsOfSeeds1To50ParseAndHaveAFreePath) {
  int noisy = 0;
  for (uint64_t seed = 1; seed <= 50; ++seed) {
    SCOPED_TRACE(testing::Message() << "room " << seed);
    const Scenario s = parse(generate_room(seed));
    EXPECT_EQ(s.seed, seed);
    EXPECT_TRUE(has_free_path(s));
    const double length = s.room.x_max - s.room.x_min, width = s.room.y_max - s.room.y_min;
    EXPECT_GE(length, 5.0 - 1e-3);
    EXPECT_LE(length, 15.0 + 1e-3);
    EXPECT_GE(width, 3.0 - 1e-3);
    EXPECT_LE(width, 10.0 + 1e-3);
    EXPECT_GE(s.room.height, 2.4 - 1e-3);
    EXPECT_LE(s.room.height, 4.0 + 1e-3);
    EXPECT_LE(s.boxes.size(), 12u);
    const Pose2 &a = s.robot.start, &g = s.robot.goal;
    const double dist = std::hypot(g.x - a.x, g.y - a.y), line = std::atan2(g.y - a.y, g.x - a.x);
    EXPECT_GE(dist, 3.0 - 2e-3);
    EXPECT_LE(dist, 8.0 + 2e-3);
    EXPECT_LE(rad2deg(std::abs(wrap_angle(g.theta - line))), 30.0 + 0.1);
    EXPECT_LE(rad2deg(std::abs(wrap_angle(a.theta - line))), 20.0 + 0.1);
    const double hfov = rad2deg(2.0 * std::atan(0.5 * s.camera.intrinsics.width / s.camera.intrinsics.fx));
    EXPECT_GE(hfov, 50.0 - 1e-2);
    EXPECT_LE(hfov, 75.0 + 1e-2);
    EXPECT_GE(s.camera.mount.height, 0.3 - 1e-3);
    EXPECT_LE(s.camera.mount.height, 0.6 + 1e-3);
    EXPECT_GE(rad2deg(s.camera.mount.tilt), -1e-3);
    EXPECT_LE(rad2deg(s.camera.mount.tilt), 10.0 + 1e-3);
    EXPECT_LE(s.noise.image_sigma, 3.0 + 1e-3);
    EXPECT_LE(s.noise.vignetting, 0.4 + 1e-3);
    EXPECT_LE(s.noise.brightness, 0.08 + 1e-3);
    EXPECT_LE(s.robot.odometry_noise, 0.03 + 1e-3);
    EXPECT_LE(s.robot.slip, 0.05 + 1e-3);
    noisy += s.noise.image_sigma > 0;
  }
  // Three rooms in four are noisy: both kinds are there to compare.
  EXPECT_GT(noisy, 25);
  EXPECT_LT(noisy, 50);
}

TEST(Generator, FreePathSeesABlockedRoom) {
  Scenario s = parse(generate_room(3));
  ASSERT_TRUE(has_free_path(s));
  // A wall of boxes across the whole room halfway between start and goal.
  BoxSpec wall;
  wall.name = "barrier";
  const Pose2 &a = s.robot.start, &g = s.robot.goal;
  wall.centre = {0.5 * (a.x + g.x), 0.5 * (a.y + g.y)};
  wall.size = {0.2, 60.0, 1.0};
  wall.yaw = std::atan2(g.y - a.y, g.x - a.x);
  s.boxes.push_back(wall);
  EXPECT_FALSE(has_free_path(s));
  // A start inside a box is no path either.
  s.boxes.back().size = {0.2, 0.2, 1.0};
  s.boxes.back().centre = {a.x, a.y};
  EXPECT_FALSE(has_free_path(s));
}

TEST(Generator, ChangedRoomIsASmallSeededChange) {
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    SCOPED_TRACE(testing::Message() << "room " << seed);
    const Scenario s = parse(generate_room(seed));
    const Scenario c = changed_room(s, seed), again = changed_room(s, seed);
    EXPECT_TRUE(has_free_path(c));
    EXPECT_EQ(c.lighting.ambient, again.lighting.ambient);
    EXPECT_EQ(c.boxes.size(), again.boxes.size());
    const double ratio = c.lighting.ambient / s.lighting.ambient;
    EXPECT_GE(ratio, 0.7 - 1e-9);
    EXPECT_LE(ratio, 1.3 + 1e-9);
    EXPECT_LE(c.lighting.lamp_power, 0.9 * s.lighting.lamp_power + 1e-12);
    EXPECT_LE((c.lighting.lamp - s.lighting.lamp).head<2>().norm(), 1.5 + 1e-9);
    // At most one object moved (by at most 0.5 m) or taken away.
    ASSERT_GE(c.boxes.size() + 1, s.boxes.size());
    ASSERT_LE(c.boxes.size(), s.boxes.size());
    int moved = 0;
    if (c.boxes.size() == s.boxes.size())
      for (size_t i = 0; i < s.boxes.size(); ++i) {
        const double d = std::hypot(c.boxes[i].centre[0] - s.boxes[i].centre[0], c.boxes[i].centre[1] - s.boxes[i].centre[1]);
        EXPECT_LE(d, 0.5 + 1e-9);
        moved += d > 0;
      }
    EXPECT_LE(moved, 1);
  }
}

}  // namespace
}  // namespace mrnav::sim
