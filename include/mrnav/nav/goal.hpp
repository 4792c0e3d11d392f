#pragma once
// The goal: what each pathway compares the current view with. Either recorded at the goal pose
// (`mrnavd --record-goal FILE`, `mrnav sim run --record-goal FILE`) or given from a non-visual source
// ("advice": a drawn line set or a drawn occupancy map in match/advice.hpp's formats).
//
// A recorded goal is a versioned JSON file plus one file per representation beside it, each in the
// advice format, so that any of them can be looked at, edited, or used alone as an advice goal:
//   goal.json                 { "format": "mrnav-goal", "version": 1,
//                               "pose": [x, y, heading_deg],          optional: where (simulation truth)
//                               "camera": { "width", "height", "fx", "fy", "cx", "cy",
//                                           "mount": { "height_m", "forward_m", "tilt_deg" } },
//                               "view": "goal.view.png",               optional: the goal image
//                               "pathways": {
//                                 "depth-grid": { "map": "goal.depth-grid.json", "residual": r },
//                                 "flow-grid":  { "map": "goal.flow-grid.json", "residual": r },
//                                 "lines":      { "lines": "goal.lines.json", "residual": r,
//                                                 "end_depths_m": [[z1, z2] or null, ...] } } }
//   goal.depth-grid.json/.png the occupancy grid (advice map: picture + cell size + origin)
//   goal.lines.json           the goal's lines (advice lines, as `mrnav lines --json` prints them)
// "residual" is the representation's residual when a second capture at the goal is matched against the
// goal (the stop rule's "as low as at the goal itself"); absent when unknown. "end_depths_m": camera z
// at the two ends of each goal line (in the order of the line file) where the recording had depth
// (pathways/line_registration.hpp), null for a line without; absent when the recording had no depth. Paths
// are relative to the goal file's folder. Pathways the recording had no stage for are left out.
//
// load_goal also takes an advice file directly: a line JSON (a "lines" key) is a goal for the line
// pathway, a map JSON (an "image" key) or a map picture (.png/.pgm, cell size advice_cell_m) a goal for
// both grid pathways; a sketch or landmark file ("format": "mrnav-sketch" / "mrnav-landmarks",
// docs/advice.md) a goal for every pathway: the grid pathways match it at several scales and refine
// it with their own view near the goal (pathways.cpp), the line pathway gets its outlines' edges as
// goal lines (advice_lines).
#include <array>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "mrnav/core/geometry.hpp"
#include "mrnav/core/image.hpp"
#include "mrnav/match/advice.hpp"
#include "mrnav/match/grid.hpp"
#include "mrnav/sim/scenario.hpp"

namespace mrnav::nav {

inline constexpr int kGoalVersion = 1;

struct GoalGrid {
  match::OccupancyGrid grid;
  double residual = std::numeric_limits<double>::quiet_NaN();
};

// Camera z at the two ends of a goal line where the recording had depth (NaN where unknown);
// pathways/line_registration.hpp measures them and lifts the lines with them.
using EndDepths = std::array<float, 2>;

struct GoalLines {
  match::LineFile lines;
  double residual = std::numeric_limits<double>::quiet_NaN();
  std::vector<EndDepths> end_depths;  // empty, or one per line (NaN where unknown)
};

struct Goal {
  std::filesystem::path source;  // the file it was loaded from (empty for a goal made in memory)
  // For messages: the file, or "recorded in this run" for a goal made in memory.
  std::string name() const { return source.empty() ? std::string("recorded in this run") : source.string(); }
  std::string kind = "recorded";  // recorded | advice-lines | advice-map | advice-sketch | advice-landmarks
  std::optional<Pose2> world_pose;
  std::optional<Intrinsics> intrinsics;  // of the recorded views (the pipeline's working size)
  std::optional<CameraMount> mount;
  std::optional<GoalGrid> depth_grid;
  std::optional<GoalGrid> flow_grid;
  std::optional<GoalLines> lines;
  ImageU8 view;  // the goal image; empty when not recorded
  // Sketch or landmark advice: the grids above are its outlines at scale 1, for pictures and for
  // pathways that take one grid; the grid pathways match the advice itself at several scales.
  std::optional<match::Advice> advice;

  // The grid of a grid pathway ("depth-grid", "flow-grid"), nullptr when this goal has none.
  const GoalGrid* grid(const std::string& pathway) const;
  // "depth-grid, lines" (what this goal can be used with).
  std::string pathways() const;
};

// Throws InputError naming the file and the field for anything malformed or missing.
Goal load_goal(const std::filesystem::path& path, double advice_cell_m = 0.05);
// The goal lines of sketch or landmark advice as the camera would see them from the goal, at `scale`:
// the floor outline of every rectangle's faces turned towards the camera, its vertical corners and top
// edges where its height is given, and the floor line of every segment (a wall's foot); each line with
// its end depths, clipped to the image. Too few (under 4) visible lines: an empty set.
GoalLines advice_lines(const match::Advice& advice, const Intrinsics& k, const CameraMount& mount, double scale = 1.0);

// How a person would sketch a scenario (for tests and benchmarks): the room's walls (in place: a plan
// gets the room's shape right) and its boxes and panels, each centre moved by up to jitter_m (uniform
// in a disc), sizes rounded to round_m,
// yaws to 15 degrees, round(leave_out * objects) of them left out, the whole drawn with its scale off
// by up to scale_error (uniform), in its own frame (turned and shifted at random), in centimetres, the
// goal marked exactly where the scenario's goal is in that frame. Deterministic per seed.
struct SketchNoise {
  double jitter_m = 0.2;
  double round_m = 0.1;
  double leave_out = 0.2;
  double scale_error = 0.1;
};
match::Advice sketch_scenario(const sim::Scenario& scenario, uint64_t seed, const SketchNoise& noise = {});

// Writes the representation files and then the goal file, each atomically. Throws Error when a file
// cannot be written.
void save_goal(const std::filesystem::path& path, const Goal& goal);

}  // namespace mrnav::nav
