// Scenario files: the shipped scenarios load and say what the issue asks (6 m, offsets up to 1 m and 30
// degrees); bad files give one error naming the file, the key and the allowed range.
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "mrnav/core/error.hpp"
#include "mrnav/sim/arcos_server.hpp"
#include "mrnav/sim/scenario.hpp"
#include "test_support.hpp"

using namespace mrnav;
using namespace mrnav::sim;
namespace fs = std::filesystem;

namespace {

const fs::path kScenarios = fs::path(MRNAV_SOURCE_DIR) / "config" / "scenarios";

std::string error_of(const std::string& text, const fs::path& dir = {}) {
  try {
    parse_scenario(text, "bad.toml", dir);
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(Scenario, ShippedScenariosLoad) {
  size_t n = 0;
  for (const auto& entry : fs::directory_iterator(kScenarios)) {
    if (entry.path().extension() != ".toml") continue;
    SCOPED_TRACE(entry.path().string());
    const Scenario s = load_scenario(entry.path());
    EXPECT_NO_THROW(ArcosServer{s}) << "the start pose must be free";
    ++n;
  }
  EXPECT_GE(n, 4u);
}

TEST(Scenario, Lab6mIsThePapersExperiment) {
  const Scenario s = load_scenario(kScenarios / "lab-6m.toml");
  const Pose2 rel = s.robot.start.inverse() * s.robot.goal;
  EXPECT_NEAR(rel.x, 6.0, 1e-12) << "the goal is 6 m ahead of the start";
  EXPECT_NEAR(rel.y, 0.0, 1e-12);
  EXPECT_NEAR(rel.theta, 0.0, 1e-12) << "pure translation";
  EXPECT_EQ(s.camera.intrinsics.width, 320);
  EXPECT_EQ(s.camera.intrinsics.height, 240);
  EXPECT_NEAR(2.0 * std::atan(0.5 * 320 / s.camera.intrinsics.fx), deg2rad(60.0), 1e-12);
  // Obstacles within a few metres of the goal, in front of it.
  int near_goal = 0;
  for (const auto& b : s.boxes) {
    const double d = std::hypot(b.centre[0] - s.robot.goal.x, b.centre[1] - s.robot.goal.y);
    near_goal += d < 4.5 && b.centre[0] > s.robot.goal.x;
  }
  EXPECT_GE(near_goal, 4);
}

TEST(Scenario, VariantsOffsetTheStartUpTo1mAnd30Degrees) {
  double max_lateral = 0, max_heading = 0;
  for (const char* name : {"lab-6m-lateral.toml", "lab-6m-heading.toml", "lab-6m-offset.toml"}) {
    SCOPED_TRACE(name);
    const Scenario s = load_scenario(kScenarios / name);
    const Pose2 rel = s.robot.goal.inverse() * s.robot.start;  // the start seen from the goal
    EXPECT_NEAR(rel.x, -6.0, 0.25);
    EXPECT_LE(std::abs(rel.y), 1.0 + 1e-9);
    EXPECT_LE(std::abs(rad2deg(rel.theta)), 30.0 + 1e-9);
    max_lateral = std::max(max_lateral, std::abs(rel.y));
    max_heading = std::max(max_heading, std::abs(rad2deg(rel.theta)));
    // A variant inherits the room from lab-6m.
    EXPECT_EQ(s.boxes.size(), load_scenario(kScenarios / "lab-6m.toml").boxes.size());
  }
  EXPECT_NEAR(max_lateral, 1.0, 1e-9);
  EXPECT_NEAR(max_heading, 30.0, 1e-9);
}

TEST(Scenario, UnknownKeyNamesFileLineAndKey) {
  const std::string e = error_of("seed = 3\n[camera]\nwidht = 320\n");
  EXPECT_NE(e.find("bad.toml:3"), std::string::npos) << e;
  EXPECT_NE(e.find("camera.widht"), std::string::npos) << e;
}

TEST(Scenario, OutOfRangeNamesKeyAndRange) {
  std::string e = error_of("[camera]\nhfov_deg = 200\n");
  EXPECT_NE(e.find("bad.toml:2"), std::string::npos) << e;
  EXPECT_NE(e.find("camera.hfov_deg"), std::string::npos) << e;
  EXPECT_NE(e.find("[10, 150]"), std::string::npos) << e;
  e = error_of("[robot]\nmax_vel = 3.0\n");
  EXPECT_NE(e.find("robot.max_vel"), std::string::npos) << e;
  EXPECT_NE(e.find("[0.05, 2.2]"), std::string::npos) << e;
  e = error_of("[[box]]\ncentre = [1, 2]\nsize = [1, 1, -1]\n");
  EXPECT_NE(e.find("box[0].size"), std::string::npos) << e;
  e = error_of("[room]\nwalls = { kind = \"tiles\", contrast = 2 }\n");
  EXPECT_NE(e.find("room.walls.contrast"), std::string::npos) << e;
  EXPECT_NE(e.find("[0, 1]"), std::string::npos) << e;
}

TEST(Scenario, WrongTypesAndEnumsAndSemanticChecks) {
  EXPECT_NE(error_of("seed = \"one\"\n").find("seed"), std::string::npos);
  std::string e = error_of("[room]\nfloor = { kind = \"marble\" }\n");
  EXPECT_NE(e.find("room.floor.kind"), std::string::npos) << e;
  EXPECT_NE(e.find("tiles"), std::string::npos) << e;  // lists what is allowed
  e = error_of("[robot]\nstart = [50, 0, 0]\n");
  EXPECT_NE(e.find("robot.start"), std::string::npos) << e;
  EXPECT_NE(e.find("room"), std::string::npos) << e;
  // Headings take the whole [-360, 360] (generated rooms face every way); positions keep [-100, 100].
  EXPECT_NEAR(rad2deg(parse_scenario("[robot]\nstart = [0, 0, 170]\n", "t").robot.start.theta), 170.0, 1e-9);
  e = error_of("[robot]\nstart = [0, 0, 400]\n");
  EXPECT_NE(e.find("robot.start"), std::string::npos) << e;
  EXPECT_NE(e.find("[-360, 360]"), std::string::npos) << e;
  e = error_of("[robot]\ngoal = [150, 0, 0]\n");
  EXPECT_NE(e.find("[-100, 100]"), std::string::npos) << e;
  e = error_of("[room]\nx = [5, 4.5]\n");
  EXPECT_NE(e.find("room.x"), std::string::npos) << e;
  e = error_of("[room]\nfloor = { kind = \"image\", image = \"no-such.png\" }\n");
  EXPECT_NE(e.find("room.floor.image"), std::string::npos) << e;
  EXPECT_NE(e.find("no-such.png"), std::string::npos) << e;
  e = error_of("[robot]\nsubclass = \"p3dx-xx\"\n");
  EXPECT_NE(e.find("robot.subclass"), std::string::npos) << e;
  e = error_of("[mount]\nheight = 4\n");  // above the 3 m ceiling
  EXPECT_NE(e.find("mount.height"), std::string::npos) << e;
  EXPECT_NE(error_of("base = \"missing.toml\"\n", kScenarios).find("missing.toml"), std::string::npos);
}

TEST(Scenario, BaseIsOverriddenKeyByKeyAndListByList) {
  const Scenario base = load_scenario(kScenarios / "lab-6m.toml");
  const Scenario s = parse_scenario(
      "base = \"lab-6m.toml\"\n[robot]\nstart = [0.5, 0.25, 10]\n[[panel]]\ncentre = [8, 0]\nwidth = 2\nheight = 1\n",
      "variant.toml", kScenarios);
  EXPECT_NEAR(s.robot.start.x, 0.5, 1e-12);
  EXPECT_NEAR(rad2deg(s.robot.start.theta), 10.0, 1e-9);
  EXPECT_EQ(s.robot.goal.x, base.robot.goal.x);
  EXPECT_EQ(s.robot.max_vel, base.robot.max_vel);
  EXPECT_EQ(s.decals.size(), base.decals.size());
  size_t panels = 0, boxes = 0, base_boxes = 0;
  for (const auto& b : s.boxes) (b.panel ? panels : boxes)++;
  for (const auto& b : base.boxes) base_boxes += !b.panel;
  EXPECT_EQ(panels, 1u) << "the variant's [[panel]] list replaces the base's panels";
  EXPECT_EQ(boxes, base_boxes) << "the base's boxes stay";
}

TEST(Scenario, StartInsideABoxIsRefusedByThePioneer) {
  const Scenario s = parse_scenario("[[box]]\ncentre = [0.2, 0]\nsize = [0.5, 0.5, 0.5]\n", "inside.toml");
  try {
    ArcosServer p(s);
    FAIL() << "expected an InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("robot.start"), std::string::npos) << e.what();
  }
}

}  // namespace
