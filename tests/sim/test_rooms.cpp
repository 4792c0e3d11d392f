// Closed-loop missions in generated rooms (sim/generator.hpp, docs/rooms.md): three development rooms,
// each from its own start, at 160x120, through the same MissionRunner as `mrnav sim run`; `reached` is
// judged against the simulator's ground truth (10 cm, 5 deg). Rooms 3, 4 and 8 are ones that depth-grid
// and lines both reach in the development-set benchmark (`mrnav sim bench --rooms 1-20 --size 160x120`,
// docs/rooms.md). flow-grid reaches none of the first twenty development rooms (docs/rooms.md has the
// failure causes), so it has no case here: a test asserting it would fail, and one asserting its failure
// would pin a defect.
#include <string>

#include <gtest/gtest.h>

#include "mrnav/pipeline/config.hpp"
#include "mrnav/harness/mission.hpp"
#include "mrnav/sim/generator.hpp"
#include "mrnav/sim/scenario.hpp"
#include "test_support.hpp"

namespace mrnav::harness {
namespace {

constexpr uint64_t kRooms[] = {3, 4, 8};

class GeneratedRooms : public test::GpuTest {
 protected:
  void expect_reached(uint64_t room, const std::string& pathway) {
    SCOPED_TRACE(testing::Message() << "room " << room << ", " << pathway);
    const sim::Scenario s = sim::parse_scenario(sim::generate_room(room), "generated room " + std::to_string(room));
    const pipeline::DaemonConfig c = mission_config(pipeline::parse_config("", "built-in defaults"), s, 160, 120);
    MissionOptions o;
    o.pathway = pathway;
    MissionRunner runner(s, c, o, &ctx());
    const MissionResult r = runner.run(s.robot.start);
    EXPECT_TRUE(r.reached) << r.stopped << " (position error " << r.position_error_m << " m, heading error "
                           << r.heading_error_deg << " deg)";
    EXPECT_EQ(r.collisions, 0u);
  }
};

TEST_F(GeneratedRooms, DepthGridReachesTheGoal) {
  for (const uint64_t room : kRooms) expect_reached(room, "depth-grid");
}

TEST_F(GeneratedRooms, LinesReachTheGoal) {
  for (const uint64_t room : kRooms) expect_reached(room, "lines");
}

}  // namespace
}  // namespace mrnav::harness
