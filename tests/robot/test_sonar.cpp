// The sonar geometry and the free distance it gives (robot/sonar.hpp), and the driver keeping each
// transducer's newest echo from the SIPs.
#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "mrnav/core/geometry.hpp"
#include "mrnav/robot/sonar.hpp"
#include "scripted_robot.hpp"

using namespace mrnav;
using namespace mrnav::robot;

namespace {

constexpr int64_t kMs = 1'000'000;

// Every transducer echoed at `range` m, at time t.
SonarEchoes all(double range, int64_t t) {
  SonarEchoes e{};
  for (int i = 0; i < 16; ++i) e[size_t(i)] = {range, t};
  return e;
}

TEST(Sonar, ChassisFollowsTheSubclass) {
  EXPECT_STREQ(chassis_for_subclass("p3dx-sh").name, "p3dx");
  EXPECT_STREQ(chassis_for_subclass("P3AT-SH").name, "p3at");
  EXPECT_STREQ(chassis_for_subclass("p3at").name, "p3at");
  EXPECT_STREQ(chassis_for_subclass("").name, "p3dx");
  // ARIA's p3dx.p: sonar 3 at (166, 27) mm looking 10 degrees left; rear sonar 11 at (-255, -27), -170.
  const Chassis& dx = chassis_for_subclass("p3dx");
  EXPECT_DOUBLE_EQ(dx.sonars[3].x, 0.166);
  EXPECT_DOUBLE_EQ(dx.sonars[3].y, 0.027);
  EXPECT_NEAR(rad2deg(dx.sonars[3].heading), 10.0, 1e-12);
  EXPECT_NEAR(rad2deg(dx.sonars[11].heading), -170.0, 1e-12);
}

TEST(Sonar, ClearanceIsTheNearestEchoInTheCorridor) {
  const Chassis& dx = chassis_for_subclass("p3dx");
  const int64_t now = 10'000 * kMs, max_age = 1000 * kMs;
  SonarEchoes e = all(kSonarMaxRangeM, now - 100 * kMs);
  // Nothing within 5 m: free as far as the sonar sees.
  SonarClearance c = sonar_clearance(e, dx, +1, 0.0, 0.05, now, max_age);
  EXPECT_EQ(c.stale, -1);
  EXPECT_TRUE(std::isinf(c.free_m));
  // Sonar 3 at 0.5 m: the echo may be anywhere on its beam; the nearest point of the arc still inside
  // the corridor (half width 0.2125 + 0.05 m) is at its +12.5 degree edge (y = 0.218 m).
  e[3].range_m = 0.5;
  c = sonar_clearance(e, dx, +1, 0.0, 0.05, now, max_age);
  EXPECT_EQ(c.nearest, 3);
  EXPECT_NEAR(c.free_m, 0.166 + 0.5 * std::cos(deg2rad(22.5)) - 0.210, 1e-9);
  // ... and says nothing about backing up.
  EXPECT_TRUE(std::isinf(sonar_clearance(e, dx, -1, 0.0, 0.05, now, max_age).free_m));
  // A side-looking sonar (0, 90 degrees) and one at 50 degrees whose whole beam passes beside the body.
  e = all(kSonarMaxRangeM, now);
  e[0].range_m = 0.1;
  e[1].range_m = 0.3;
  EXPECT_TRUE(std::isinf(sonar_clearance(e, dx, +1, 0.0, 0.05, now, max_age).free_m));
  // Behind: sonar 11 at 0.4 m; the nearest corridor point of its arc is at -157.5 degrees.
  e = all(kSonarMaxRangeM, now);
  e[11].range_m = 0.4;
  c = sonar_clearance(e, dx, -1, 0.0, 0.05, now, max_age);
  EXPECT_EQ(c.nearest, 11);
  EXPECT_NEAR(c.free_m, 0.255 + 0.4 * std::cos(deg2rad(22.5)) - 0.301, 1e-9);
  // An echo inside the body's outline (an obstacle touching the corner): no room at all.
  e = all(kSonarMaxRangeM, now);
  e[2].range_m = 0.02;
  EXPECT_EQ(sonar_clearance(e, dx, +1, 0.0, 0.05, now, max_age).free_m, 0.0);
}

// Turning left at 1 m radius (curvature w / v = 1/m), an echo of sonar 2 (30 degrees left) at 0.7 m lies
// on the path, which the straight corridor misses; turning right, the path bends away from it.
TEST(Sonar, OnAnArcTheCorridorBendsWithThePath) {
  const Chassis& dx = chassis_for_subclass("p3dx");
  const int64_t now = 10'000 * kMs, max_age = 1000 * kMs;
  SonarEchoes e = all(kSonarMaxRangeM, now);
  e[2].range_m = 0.7;
  EXPECT_TRUE(std::isinf(sonar_clearance(e, dx, +1, 0.0, 0.05, now, max_age).free_m));
  const SonarClearance left = sonar_clearance(e, dx, +1, 1.0, 0.05, now, max_age);
  EXPECT_EQ(left.nearest, 2);
  // The beam's sample at 17.5 degrees is the first the path meets: 48.9 degrees about the centre of
  // rotation (0, 1), so the centre's arc to it is 0.853 m, less the front edge 0.643 m; further than the
  // straight line past the front edge to any sample (0.474 m, at 40 degrees).
  const double x = 0.148 + 0.7 * std::cos(deg2rad(17.5)), y = 0.078 + 0.7 * std::sin(deg2rad(17.5));
  EXPECT_NEAR(left.free_m, std::atan2(x, 1.0 - y) - 0.210, 1e-9);
  EXPECT_GT(left.free_m, 0.148 + 0.7 * std::cos(deg2rad(40.0)) - 0.210);
  EXPECT_TRUE(std::isinf(sonar_clearance(e, dx, +1, -1.0, 0.05, now, max_age).free_m));
  // Straight ahead at 1 m (sonars 3 and 4): on a gentle arc still in the way, on a tight one passed by.
  e = all(kSonarMaxRangeM, now);
  e[3].range_m = e[4].range_m = 1.0;
  EXPECT_TRUE(std::isfinite(sonar_clearance(e, dx, +1, 0.2, 0.05, now, max_age).free_m));
  EXPECT_TRUE(std::isinf(sonar_clearance(e, dx, +1, 1.5, 0.05, now, max_age).free_m));
}

TEST(Sonar, AFacingTransducerWithoutAFreshEchoHoldsThatWay) {
  const Chassis& dx = chassis_for_subclass("p3dx");
  const int64_t now = 10'000 * kMs, max_age = 1000 * kMs;
  SonarEchoes e = all(kSonarMaxRangeM, now);
  e[4].t_ns = now - 1001 * kMs;
  SonarClearance c = sonar_clearance(e, dx, +1, 0.0, 0.05, now, max_age);
  EXPECT_EQ(c.stale, 4);
  EXPECT_EQ(c.free_m, 0.0);
  EXPECT_EQ(sonar_clearance(e, dx, -1, 0.0, 0.05, now, max_age).stale, -1);  // the rear ring is fresh
  e = SonarEchoes{};                                                     // never echoed
  EXPECT_GE(sonar_clearance(e, dx, -1, 0.0, 0.05, now, max_age).stale, 8);
  // The side-looking ones need not be fresh.
  e = all(kSonarMaxRangeM, now);
  e[0].t_ns = e[7].t_ns = 0;
  EXPECT_EQ(sonar_clearance(e, dx, +1, 0.0, 0.05, now, max_age).stale, -1);
}

TEST(Sonar, TheDriverKeepsEachTransducersNewestEcho) {
  auto c = test::connect_scripted();
  auto sip = test::sample_sip();
  sip.sonars = {{3, 812}, {4, 5000}, {40, 100}};  // mm (RangeConvFactor 1); number 40 is not kept
  c.now += 5 * kMs;
  c.robot.send(arcos::build_sip(sip));
  ASSERT_TRUE(c.pioneer->poll(c.now));
  const RobotState& s = c.pioneer->state();
  EXPECT_DOUBLE_EQ(s.sonar[3].range_m, 0.812);
  EXPECT_EQ(s.sonar[3].t_ns, c.now);
  EXPECT_DOUBLE_EQ(s.sonar[4].range_m, 5.0);
  EXPECT_EQ(s.sonar[5].t_ns, 0);
  // The next SIP brings other transducers: sonar 3 keeps its echo and its time.
  const int64_t t3 = c.now;
  sip.sonars = {{5, 300}};
  c.now += 100 * kMs;
  c.robot.send(arcos::build_sip(sip));
  ASSERT_TRUE(c.pioneer->poll(c.now));
  EXPECT_EQ(c.pioneer->state().sonar[3].t_ns, t3);
  EXPECT_DOUBLE_EQ(c.pioneer->state().sonar[5].range_m, 0.3);
  EXPECT_EQ(c.pioneer->state().sonar[5].t_ns, c.now);
}

}  // namespace
