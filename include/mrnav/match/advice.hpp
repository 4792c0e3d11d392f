#pragma once
// Goals from a non-visual source ("advice", Arkin et al. 2013 section 2): drawn goal lines and drawn
// occupancy maps, in simple files, plus writers so a recorded goal can be saved, edited and fed back.
//
// Line file (JSON), the same shape `mrnav lines --json` prints:
//   { "width": 640, "height": 480,                      optional: the image the lines live in
//     "lines": [ { "x1": 12.5, "y1": 40, "x2": 300, "y2": 41.2,       required, pixels
//                  "polarity": 1,                      optional: +1 brighter on the left of p1 -> p2,
//                                                      -1 on the right, 0 unknown (the default)
//                  "contrast": 30, "length": .., "residual": .., "width": .., "pixels": .. }, ... ] }
//   Other top-level keys are ignored (so `mrnav lines --json` output loads as is); unknown keys inside a
//   line are errors (a misspelt "polarty" would otherwise be silently dropped).
//
// Occupancy map: an 8-bit grey picture drawn as a top-down map with the robot's forward (+x) UP and its
// left (+y) to the LEFT; ink <= 63 is occupied, >= 192 is seen free, anything between is unknown. The
// picture's bottom-right corner is the grid origin (x0, y0). Either the picture alone (cell size and
// origin from the caller), or a JSON file naming it:
//   { "image": "map.png",            required, relative to the JSON file's folder
//     "cell_m": 0.05,                required, metres per pixel, [0.005, 1]
//     "origin_m": [0.0, -4.0] }      optional: robot-frame (x0, y0) of the bottom-right corner;
//                                    default [0, -columns * cell / 2] (robot at the bottom centre)
//   Unknown keys are errors.
//
// Sketch and landmark advice (docs/advice.md, config/advice/README.md): what a person can write down
// without the robot's eyes. Both load into one Advice: outlines (rectangles, segments) in the advice's
// own frame with an approximate scale, and the goal pose in that frame. Neither is metric truth: the
// grid pathways rasterise it at several scales (advice_grid) and keep the best match (match_advice),
// with a wide distance kernel (kAdviceSigmaM) so objects moved by a few tens of cm still count.
//   sketch     { "format": "mrnav-sketch", "units_m": 0.01, "y_axis": "up" | "down",
//                "goal": { "at": [x, y], "heading_deg": h },
//                "rects": [ { "name", "centre": [x, y], "size": [sx, sy], "yaw_deg", "height_m" } ],
//                "segments": [ { "name", "from": [x, y], "to": [x, y], "height_m" } ] }
//   landmarks  { "format": "mrnav-landmarks",
//                "landmarks": [ { "name", "size": [sx, sy], "at": [forward, left], "from": "other",
//                                 "yaw_deg", "height_m" } ],
//                "walls": { "ahead", "behind", "left", "right" } }      (metres from the goal)
//
// Every loader throws InputError naming the file, the field and the problem.
#include <expected>
#include <filesystem>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mrnav/match/grid.hpp"
#include "mrnav/match/grid_match.hpp"
#include "mrnav/match/lines.hpp"

namespace mrnav::match {

struct LineFile {
  LineSet lines;
  int width = 0;  // 0 when the file does not say
  int height = 0;
};

nlohmann::json lines_to_json(std::span<const Line> lines, int width = 0, int height = 0);
LineFile read_lines_json(const std::filesystem::path& path);
LineFile parse_lines_json(const std::string& text, const std::string& source);
void write_lines_json(const std::filesystem::path& path, std::span<const Line> lines, int width = 0, int height = 0);

// A drawn map, PNG alone: cell size given; origin default as above.
OccupancyGrid read_grid_png(const std::filesystem::path& path, double cell_m,
                            std::optional<Eigen::Vector2d> origin_m = std::nullopt);
// A drawn map through its JSON description.
OccupancyGrid read_grid_json(const std::filesystem::path& path);
// The grid drawn in the same convention (occupied 0, seen free 255, unknown 128): loads back unchanged.
void write_grid_png(const std::filesystem::path& path, const OccupancyGrid& grid);
ImageU8 grid_to_picture(const OccupancyGrid& grid);

// ---- Sketch and landmark advice.

// One drawn outline, in the advice's frame and units. A rectangle is its centre, its extents along its
// own axes and its yaw (counter-clockwise); a segment its two ends. height_m: how tall the thing is, in
// metres (NaN: not said); the line pathway draws a rectangle's top edges only where it is given.
struct AdviceShape {
  enum class Kind { Rect, Segment };
  Kind kind = Kind::Rect;
  std::string name;
  Eigen::Vector2d centre{0, 0}, size{0, 0};  // rect
  double yaw = 0.0;                          // rect, radians
  Eigen::Vector2d from{0, 0}, to{0, 0};      // segment
  double height_m = std::numeric_limits<double>::quiet_NaN();
};

struct Advice {
  std::string source;           // file name, for messages
  std::string kind = "sketch";  // sketch | landmarks
  double units_m = 1.0;         // metres per advice unit, as the person believed it
  Pose2 goal;                   // in the advice frame (units, radians)
  std::vector<AdviceShape> shapes;
};

// Limits on what an advice file may hold (each a clear error beyond).
inline constexpr size_t kAdviceMaxShapes = 1000;
inline constexpr double kAdviceMaxExtentM = 100.0;  // any coordinate or size, in metres after units_m
// The distance kernel of the advice grid matcher: a drawn object may be a few tens of cm off
// (tests/match/test_advice.cpp, AdviceMatch.*, pins the jitter it tolerates).
inline constexpr double kAdviceSigmaM = 0.15;

Advice parse_advice_json(const std::string& text, const std::string& source);
Advice read_advice_json(const std::filesystem::path& path);
// True when the JSON text is a sketch or landmark file (its "format").
bool is_advice_json(const nlohmann::json& j);
// The sketch JSON of an advice (the generator's output; loads back as the same advice).
nlohmann::json advice_to_json(const Advice& advice);

// The shapes in the goal's robot frame (x forward, y left, metres), scaled by `scale` about the goal
// (scale 1: the advice's own units_m).
std::vector<AdviceShape> advice_in_goal_frame(const Advice& advice, double scale);
// The advice rasterised as an occupancy grid in the goal's robot frame: every outline occupied, every
// cell seen (a plan shows the whole room).
OccupancyGrid advice_grid(const Advice& advice, const GridGeometry& geometry, double scale);
// The scales searched: 1 +- max_error in steps of step. A scale off by half a step moves an outline d
// metres from the goal by d * step / 2: about 6 cm at 5 m with the default 2.5%, within the reach
// tolerance. `mrnav sim advice --bench` (development seeds) pins the step.
std::vector<double> advice_scales(double max_error = 0.2, double step = 0.025);

struct AdviceMatch {
  GridMatch match;      // of the best scale
  double scale = 1.0;   // the advice's units_m was off by this factor
  size_t scale_index = 0;
};
// The best match of the current grid over the scales (by score), each scale's grid matched with
// `params` (sigma_m: use kAdviceSigmaM). Error when no scale gives a match.
Expected<AdviceMatch> match_advice(const Advice& advice, const OccupancyGrid& current, const GridMatchParams& params,
                                   std::span<const double> scales);
// A least-squares fit of the advice's outlines to what the robot has seen: points (the occupied cells
// of its grids, gathered over the last metres of the approach in one frame F, e.g. odometry) against
// the outlines at pose `goal` in F and scale `scale` about the goal. Gauss-Newton on the point-to-
// outline distance with a Cauchy weight of width sigma_m, the nearest outline found again each
// iteration (ICP). A grid match places the sketch by the few outlines in one view and by whole steps
// of scale; the fit uses every outline seen and a continuous scale, so that the objects' independent
// displacements average out (tests/match/test_advice.cpp, AdviceFit.*).
struct AdviceFit {
  Pose2 goal;            // the goal in F
  double scale = 1.0;    // as AdviceMatch::scale
  double rms_m = 0.0;    // of the inliers' distances
  double inliers = 0.0;  // share of the points within 2 sigma of an outline, 0..1
  // The smallest eigenvalue of the translation block of the normal equations, per point: near 0 when
  // the points constrain the goal along one direction only (one wall in view).
  double conditioning = 0.0;
};
struct AdviceFitParams {
  double sigma_m = 0.05;       // Cauchy width: a point this far from every outline weighs half
  int iterations = 15;
  double scale_min = 0.8, scale_max = 1.2;  // the scale is clamped to the searched range
};
std::optional<AdviceFit> fit_advice(const Advice& advice, std::span<const Eigen::Vector2d> points, const Pose2& goal,
                                    double scale, const AdviceFitParams& params = {});

// The current grid resampled into the goal's frame at the matched pose: the goal grid "as seen from
// here", for refining an advice goal once the robot is near it. `geometry`: of the goal grid.
OccupancyGrid regrid_to_goal(const OccupancyGrid& current, const Pose2& goal_in_current, const GridGeometry& geometry);

}  // namespace mrnav::match
