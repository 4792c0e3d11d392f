#include "mrnav/pipeline/config.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <type_traits>
#include <variant>

#include <fmt/core.h>
#include <fmt/format.h>

#include "mrnav/core/config.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/log.hpp"
#include "mrnav/robot/stream.hpp"

namespace mrnav::pipeline {

namespace {

using config::Range;
using config::Table;

// ---------------------------------------------------------------------------------------------------
// The schema. describe() names every key once: the DaemonConfig member that holds it (whose initialiser
// is the default), its unit, range and one line of doc. Each use of the schema is a Visitor.

using Field = std::variant<double*, int*, bool*, std::string*, std::optional<double>*, std::optional<int>*,
                           std::array<double, 5>*>;

struct Param {
  std::string_view key = {};
  Field field = {};
  Range range = {0, 0};                   // numbers and integers
  std::string_view unit = {};
  std::vector<std::string> allowed = {};  // strings: the accepted values (empty: any)
  std::string_view doc = {};
  bool degrees = false;                   // the file's degrees, held in radians
  std::optional<double> fallback = {};    // a default computed from keys read before (camera.cx, cy)
  std::string_view fallback_text = {};
  std::string_view range_text = {};       // when the range says less than the check (robot.baud)
};

class Visitor {
 public:
  virtual ~Visitor() = default;
  virtual void section(std::string_view path, std::string_view title) = 0;
  virtual void operator()(const Param& p) = 0;
};

void describe_robot(Visitor& v, DaemonConfig::Robot& r) {
  v.section("robot", "the serial link and the robot's limits");
  v({.key = "port", .field = &r.port, .unit = "path",
     .doc = "serial device (tty, udev symlink, pty) or `tcp:HOST:PORT` (MobileSim/AMRISim, port 8101); non-empty"});
  v({.key = "baud", .field = &r.baud, .range = {1, 1e7}, .unit = "baud",
     .doc = "first baud of the handshake; ARCOS starts at 9600", .range_text = "9600, 19200, 38400, 57600, 115200"});
  v({.key = "baud_search", .field = &r.baud_search,
     .doc = "on silence, cycle 9600, 38400, 115200, 19200, 57600 (ttys only)"});
  v({.key = "subclass", .field = &r.subclass, .allowed = {"auto", "p3dx-sh", "p3at-sh", "p3dx", "p3at"},
     .doc = "conversion factors; `auto` takes the SYNC2 reply's subclass ([robot-io.md](robot-io.md#17-the-standard-sip))"});
  v({.key = "sync_timeout_ms", .field = &r.sync_timeout_ms, .range = {100, 10000}, .unit = "ms",
     .doc = "wait per handshake reply"});
  v({.key = "sync_attempts", .field = &r.sync_attempts, .range = {1, 100},
     .doc = "silent tries before the handshake gives up"});
  v({.key = "drive", .field = &r.drive, .allowed = {"vel-rvel", "vel2"},
     .doc = "VEL (mm/s) + RVEL (deg/s), or VEL2 wheel speeds (20 mm/s units)"});
  v({.key = "enable_motors", .field = &r.enable_motors,
     .doc = "send ENABLE 1 after OPEN (motors come up disabled; [safety.md](safety.md) for the motors-armed marker)"});
  v({.key = "state_dir", .field = &r.state_dir, .unit = "path",
     .doc = "directory of the motors-armed marker; empty: `$STATE_DIRECTORY`, and without it no marker"});
  v({.key = "sonar", .field = &r.sonar, .doc = "send SONAR 1 after OPEN; the echoes arrive with the SIPs"});
  v({.key = "sonar_stop_m", .field = &r.sonar_stop_m, .range = {0, 3}, .unit = "m",
     .doc = "sonar guard: hold translation towards an echo nearer than this to the body's front or rear edge "
            "(0: off; needs `sonar = true`, else an error)"});
  v({.key = "sonar_margin_m", .field = &r.sonar_margin_m, .range = {0, 0.5}, .unit = "m",
     .doc = "the guard's corridor: the body's width plus this on either side"});
  v({.key = "sonar_max_age_ms", .field = &r.sonar_max_age_ms, .range = {100, 10000}, .unit = "ms",
     .doc = "a transducer facing the way of travel with no echo for this long holds that way too"});
  v({.key = "has_bumpers", .field = &r.has_bumpers,
     .doc = "stop on a pressed bumper; only on robots with bumpers (others may report every bit set)"});
  v({.key = "stop_on_stall", .field = &r.stop_on_stall, .doc = "stop when a wheel stalls"});
  v({.key = "max_speed_mps", .field = &r.max_speed_mps, .range = {0.01, 2.2}, .unit = "m/s",
     .doc = "every command is clamped to it; sent as SETV"});
  v({.key = "max_turn_rate_degps", .field = &r.max_turn_rate_degps, .range = {1, 500}, .unit = "deg/s",
     .doc = "every command is clamped to it; sent as SETRV"});
  v({.key = "accel_mps2", .field = &r.accel_mps2, .range = {0, 5}, .unit = "m/s²",
     .doc = "SETA after OPEN (0: the robot's own)"});
  v({.key = "decel_mps2", .field = &r.decel_mps2, .range = {0, 5}, .unit = "m/s²",
     .doc = "SETA − after OPEN; also the sonar guard's braking figure"});
  v({.key = "turn_accel_degps2", .field = &r.turn_accel_degps2, .range = {0, 1000}, .unit = "deg/s²",
     .doc = "SETRA after OPEN"});
}

void describe_motor(Visitor& v, DaemonConfig::Motor& m) {
  v.section("motor", "the motor thread");
  v({.key = "command_timeout_ms", .field = &m.command_timeout_ms, .range = {20, 2000}, .unit = "ms",
     .doc = "stop the robot when the newest command is older; must exceed the pipeline's slowest frame"});
  v({.key = "frame_age_ms", .field = &m.frame_age_ms, .range = {50, 10000}, .unit = "ms",
     .doc = "... or comes from a frame captured longer ago (the pipeline fell behind), or stamped in the future"});
  v({.key = "pulse_ms", .field = &m.pulse_ms, .range = {20, 500}, .unit = "ms",
     .doc = "send PULSE when nothing else went out for this long (the robot halts after 2 s of silence)"});
  v({.key = "refresh_ms", .field = &m.refresh_ms, .range = {50, 10000}, .unit = "ms",
     .doc = "re-send the current setpoint this often"});
  v({.key = "link_timeout_ms", .field = &m.link_timeout_ms, .range = {200, 10000}, .unit = "ms",
     .doc = "no packet from the robot for this long: link lost, mrnavd exits 1"});
  v({.key = "realtime_priority", .field = &m.realtime_priority, .range = {0, 99},
     .doc = "SCHED_FIFO priority of the motor thread (0: normal scheduling); a refusal is logged and mrnavd "
            "carries on"});
}

void describe_source(Visitor& v, SourceOptions& s) {
  v.section("source", "where frames come from");
  v({.key = "uri", .field = &s.spec, .doc = "the frame source: `v4l2:/dev/videoN`, `kinect:N`, `dir:PATH` or "
                                            "`sim:SCENARIO` ([mrnavd.md](mrnavd.md#sources))"});
  v({.key = "fps", .field = &s.fps, .range = {0.1, 240}, .unit = "frames/s", .doc = "`dir:` pacing"});
  v({.key = "loop", .field = &s.loop, .doc = "`dir:` starts again after the last image"});
  v.section("source.v4l2", "a V4L2 camera");
  v({.key = "format", .field = &s.v4l2.format, .allowed = {"yuyv", "grey"},
     .doc = "native pixel format asked for (the other is taken when the camera lacks it)"});
  v({.key = "width", .field = &s.v4l2.width, .range = {16, 8192}, .unit = "px",
     .doc = "width asked for; mrnavd reads back what the driver gave"});
  v({.key = "height", .field = &s.v4l2.height, .range = {16, 8192}, .unit = "px", .doc = "height asked for"});
  v({.key = "fps", .field = &s.v4l2.fps, .range = {1, 240}, .unit = "frames/s", .doc = "frame rate asked for"});
  v({.key = "buffers", .field = &s.v4l2.buffers, .range = {2, 32}, .doc = "mmap buffers"});
  v({.key = "reopen_ms", .field = &s.v4l2.reopen_ms, .range = {100, 60000}, .unit = "ms",
     .doc = "retry interval after the camera vanished"});
  v.section("source.kinect", "a Kinect (depth and RGB video)");
  v({.key = "max_depth_m", .field = &s.kinect.max_depth_m, .range = {0.5, 10}, .unit = "m",
     .doc = "deeper readings count as no data (also the simulated Kinect's)"});
}

void describe_camera(Visitor& v, DaemonConfig::Camera& c) {
  Intrinsics& k = c.intrinsics;
  v.section("camera", "intrinsics at the camera's own image size (`mrnav calibrate`, [calibration.md](calibration.md))");
  v({.key = "width", .field = &k.width, .range = {1, 8192}, .unit = "px", .doc = "width the intrinsics refer to"});
  v({.key = "height", .field = &k.height, .range = {1, 8192}, .unit = "px", .doc = "height the intrinsics refer to"});
  v({.key = "fx", .field = &k.fx, .range = {1, 1e5}, .unit = "px", .doc = "focal length, x"});
  v({.key = "fy", .field = &k.fy, .range = {1, 1e5}, .unit = "px", .doc = "focal length, y"});
  v({.key = "cx", .field = &k.cx, .range = {-1e4, 1e4}, .unit = "px", .doc = "principal point, x (pixel centres at integers)",
     .fallback = (k.width - 1) / 2.0, .fallback_text = "(width − 1) / 2"});
  v({.key = "cy", .field = &k.cy, .range = {-1e4, 1e4}, .unit = "px", .doc = "principal point, y",
     .fallback = (k.height - 1) / 2.0, .fallback_text = "(height − 1) / 2"});
  v({.key = "distortion", .field = &k.distortion, .range = {-100, 100},
     .doc = "Brown–Conrady k1 k2 p1 p2 k3 (5 numbers)"});
  v.section("camera.mount", "where the camera sits on the robot");
  v({.key = "height_m", .field = &c.mount.height, .range = {0, 3}, .unit = "m", .doc = "height above the floor"});
  v({.key = "forward_m", .field = &c.mount.forward, .range = {-2, 2}, .unit = "m", .doc = "ahead of the axle centre"});
  v({.key = "tilt_deg", .field = &c.mount.tilt, .range = {-90, 90}, .unit = "deg", .doc = "pitched down",
     .degrees = true});
}

void describe_pipeline(Visitor& v, DaemonConfig& c) {
  v.section("gpu", "the Vulkan device");
  v({.key = "device", .field = &c.gpu.device,
     .doc = "part of the device's name or its index (`mrnav devices`); empty: `$MRNAV_DEVICE`, then automatic "
            "([gpu.md](gpu.md))"});
  v({.key = "validation", .field = &c.gpu.validation, .doc = "Khronos validation layer (slow; for debugging)"});
  auto& p = c.pipeline;
  v.section("pipeline", "working size, pyramid and pathway");
  v({.key = "width", .field = &p.shape.width, .range = {16, 4096}, .unit = "px",
     .doc = "working width: every frame is resized to it"});
  v({.key = "height", .field = &p.shape.height, .range = {16, 4096}, .unit = "px", .doc = "working height"});
  v({.key = "levels", .field = &p.shape.levels, .range = {1, 10},
     .doc = "image pyramid levels; the smallest must stay at least 4x4"});
  v({.key = "zoom", .field = &p.shape.zoom, .range = {0.3, 0.95}, .doc = "size ratio between pyramid levels"});
  v({.key = "queue", .field = &p.queue, .range = {1, 8}, .unit = "frames",
     .doc = "frames queued between capture and GPU; when full the oldest is dropped"});
  v({.key = "pathway", .field = &p.pathway, .allowed = {"flow-grid", "depth-grid", "lines"},
     .doc = "the representational pathway used with a goal; it brings its own matcher ([pathways](README.md#pathways))"});

  auto& f = c.flow;
  v.section("flow", "TV-L1 for the flow-grid pathway; the optional keys replace the preset's value "
                    "([optical-flow.md](optical-flow.md#presets))");
  v({.key = "preset", .field = &f.preset, .allowed = {"quality", "fast", "video"},
     .doc = "the schedule; keyframe pairs need `fast` ([pathways/flow-grid.md](pathways/flow-grid.md))"});
  v({.key = "zoom", .field = &f.zoom, .range = {0.3, 0.95}, .doc = "pyramid zoom"});
  v({.key = "scales", .field = &f.scales, .range = {1, 10}, .doc = "pyramid scales"});
  v({.key = "warps", .field = &f.warps, .range = {1, 20}, .doc = "warps per scale (every scale)"});
  v({.key = "iterations", .field = &f.iterations, .range = {1, 1000}, .doc = "steps per warp (every scale)"});
  v({.key = "lambda", .field = &f.lambda, .range = {0.001, 10},
     .doc = "data-term weight (the presets' own is 0.15; 1.5 keeps the depth edges of objects in front of walls)"});
  v({.key = "tau", .field = &f.tau, .range = {0.01, 0.25}, .doc = "dual step"});
  v({.key = "theta", .field = &f.theta, .range = {0.01, 1}, .doc = "coupling"});
  v({.key = "epsilon", .field = &f.epsilon, .range = {0, 1}, .doc = "stopping threshold"});
  v({.key = "median", .field = &f.median, .range = {0, 2}, .doc = "median filter radius: 0 off, 1 = 3x3, 2 = 5x5"});
  v({.key = "texture", .field = &f.texture,
     .doc = "TV-L1 on each frame's structure-texture decomposition: robust to the camera's gain and vignetting (docs/optical-flow.md)"});

  auto& e = c.ego;
  v.section("ego", "egomotion and depth (flow-grid)");
  v({.key = "bases", .field = &e.bases, .unit = "path",
     .doc = "learned translational bases (`mrnav bases learn`); empty: the ground-plane prior"});
  v({.key = "scale", .field = &e.scale, .allowed = {"odometry", "bases"}, .doc = "where metric scale comes from"});
  v({.key = "robust", .field = &e.robust, .allowed = {"huber", "tukey", "none"}, .doc = "robust weights of the motion fit"});
  v({.key = "method", .field = &e.method, .allowed = {"flow", "two-view"},
     .doc = "the flow-grid pathway's egomotion: flow (the paper's fit to basis flows) or two-view (depth-free, docs/egomotion.md)"});
  v({.key = "irls_iterations", .field = &e.irls_iterations, .range = {0, 20},
     .doc = "reweighted passes (0: the estimator's own count)"});
  v({.key = "fusion", .field = &e.fusion,
     .doc = "the confident fused inverse depth becomes the next pair's translational basis (off: the static bases)"});
  v({.key = "keyframe_m", .field = &e.keyframe_m, .range = {0, 2}, .unit = "m",
     .doc = "new keyframe after this much travel (a pair measures depth from half of it) ..."});
  v({.key = "keyframe_deg", .field = &e.keyframe_deg, .range = {0, 45}, .unit = "deg", .doc = "... or this much turn ..."});
  v({.key = "keyframe_s", .field = &e.keyframe_s, .range = {0, 10}, .unit = "s",
     .doc = "... or this much time (all three 0: every frame)"});
}

// The sections a pathway may give its own values: [representation.PATHWAY] and so on.
void describe_pathway_sections(Visitor& v, DaemonConfig& c) {
  auto& r = c.representation;
  v.section("representation", "grids and lines");
  v({.key = "cell_m", .field = &r.cell_m, .range = {0.005, 0.5}, .unit = "m",
     .doc = "occupancy grid cell (also the cell of a map advice file without its own)"});
  v({.key = "range_m", .field = &r.range_m, .range = {0.5, 20}, .unit = "m", .doc = "grid range"});
  v({.key = "band_min_m", .field = &r.band_min_m, .range = {0, 3}, .unit = "m",
     .doc = "obstacle height band above the floor: bottom"});
  v({.key = "band_max_m", .field = &r.band_max_m, .range = {0, 3}, .unit = "m", .doc = "top; must be above `band_min_m`"});
  v({.key = "free_needs_depth", .field = &r.free_needs_depth,
     .doc = "seen free only up to measured depth: a bearing without depth is unknown, not free up to `range_m`"});
  v({.key = "goal_depth_spread", .field = &r.goal_depth_spread,
     .doc = "flow-grid: each goal cell's kernel widened along its ray by its depth's deviation (from the fused inverse depth)"});
  v({.key = "line_buckets", .field = &r.line_buckets, .range = {4, 16}, .doc = "Fast Line Finder orientation buckets"});
  v({.key = "line_min_length_px", .field = &r.line_min_length_px, .range = {2, 1000}, .unit = "px",
     .doc = "shortest line kept"});
  v({.key = "line_min_gradient", .field = &r.line_min_gradient, .range = {0, 255}, .unit = "grey levels",
     .doc = "gradient magnitude threshold"});

  auto& m = c.matcher;
  v.section("matcher", "mental rotation (each pathway has its own matcher; these are their parameters)");
  v({.key = "rotation_range_deg", .field = &m.rotation_range_deg, .range = {0, 180}, .unit = "deg",
     .doc = "rotation window when acquiring (grid pathways); flow-grid also refuses views turned further from the goal's"});
  v({.key = "rotation_step_deg", .field = &m.rotation_step_deg, .range = {0.05, 10}, .unit = "deg",
     .doc = "rotation step of the grid search"});
  v({.key = "min_confidence", .field = &m.min_confidence, .range = {0, 1},
     .doc = "matches below it are ignored (matcher and controller)"});
  v({.key = "grid_acquire_m", .field = &m.grid_acquire_m, .range = {0, 50}, .unit = "m",
     .doc = "translation window without a tracked goal"});
  v({.key = "grid_track_m", .field = &m.grid_track_m, .range = {0.05, 50}, .unit = "m",
     .doc = "translation window around the tracked prediction"});
  v({.key = "grid_track_deg", .field = &m.grid_track_deg, .range = {0, 180}, .unit = "deg",
     .doc = "rotation window around the prediction"});
  v({.key = "grid_sigma_m", .field = &m.grid_sigma_m, .range = {0.005, 2}, .unit = "m",
     .doc = "width of the goal table's Gaussian"});
  v({.key = "grid_unknown_score", .field = &m.grid_unknown_score, .range = {0, 0.99},
     .doc = "score of a point where the goal saw nothing"});
  v({.key = "grid_rival_m", .field = &m.grid_rival_m, .range = {0, 50}, .unit = "m",
     .doc = "the rival optimum (for confidence) must be this far ..."});
  v({.key = "grid_rival_deg", .field = &m.grid_rival_deg, .range = {0, 180}, .unit = "deg", .doc = "... or this far in rotation"});
  v({.key = "line_max_lines", .field = &m.line_max_lines, .range = {4, 1000},
     .doc = "longest lines kept per view (line pathway)"});
  v({.key = "line_max_rotation_deg", .field = &m.line_max_rotation_deg, .range = {0, 180}, .unit = "deg",
     .doc = "image-similarity fallback: largest rotation accepted"});
  v({.key = "line_scene_depth_m", .field = &m.line_scene_depth_m, .range = {0.1, 100}, .unit = "m",
     .doc = "assumed scene depth of the image-similarity fallback"});
  v({.key = "line_floor_range_m", .field = &m.line_floor_range_m, .range = {0, 100}, .unit = "m",
     .doc = "goal lines without depth are put on the floor up to this range"});

  auto& k = c.controller;
  v.section("controller", "going to the goal: the go-to-pose controller (`include/mrnav/nav/controller.hpp`, "
                          "[algorithms.md](algorithms.md#6-from-the-recovered-transform-to-wheel-commands))");
  v({.key = "k_rho", .field = &k.k_rho, .range = {0, 10}, .doc = "polar-law gain on the distance"});
  v({.key = "k_alpha", .field = &k.k_alpha, .range = {0, 20}, .doc = "polar-law gain on the bearing"});
  v({.key = "k_beta", .field = &k.k_beta, .range = {0, 20}, .doc = "polar-law gain on the goal's heading"});
  v({.key = "max_speed_mps", .field = &k.max_speed_mps, .range = {0, 2.2}, .unit = "m/s",
     .doc = "controller's top speed (`robot.max_speed_mps` still clamps)"});
  v({.key = "min_speed_mps", .field = &k.min_speed_mps, .range = {0, 0.5}, .unit = "m/s",
     .doc = "below it no forward motion; at most `max_speed_mps`"});
  v({.key = "max_turn_rate_degps", .field = &k.max_turn_rate_radps, .range = {0, 500}, .unit = "deg/s",
     .doc = "top turn rate", .degrees = true});
  v({.key = "min_turn_rate_degps", .field = &k.min_turn_rate_radps, .range = {0, 30}, .unit = "deg/s",
     .doc = "below it no turn", .degrees = true});
  v({.key = "turn_in_place_deg", .field = &k.turn_in_place_rad, .range = {0, 180}, .unit = "deg",
     .doc = "turn in place beyond this bearing", .degrees = true});
  v({.key = "arrive_m", .field = &k.arrive_m, .range = {0, 2}, .unit = "m", .doc = "within it only the heading is corrected"});
  v({.key = "approach_m", .field = &k.approach_m, .range = {0, 10}, .unit = "m",
     .doc = "from more than half of it behind the goal, pure pursuit of the point this far ahead on the goal's axis "
            "(0: the polar law throughout)"});
  v({.key = "stop_position_m", .field = &k.stop_position_m, .range = {0.005, 2}, .unit = "m",
     .doc = "goal reached: estimate within this ..."});
  v({.key = "stop_heading_deg", .field = &k.stop_heading_rad, .range = {0.1, 90}, .unit = "deg",
     .doc = "... and this ...", .degrees = true});
  v({.key = "stop_frames", .field = &k.stop_frames, .range = {1, 1000}, .unit = "frames", .doc = "... for this many frames"});
  v({.key = "residual_stop", .field = &k.residual_stop, .range = {0, 10},
     .doc = "or the residual at most this times the goal's own (0: unused)"});
  v({.key = "fusion_gain", .field = &k.fusion_gain, .range = {0.01, 1},
     .doc = "a confident match moves the tracked goal this fraction of the way"});
  v({.key = "gate_m", .field = &k.gate_m, .range = {0.01, 20}, .unit = "m",
     .doc = "a match farther than this from the estimate is a vote ..."});
  v({.key = "gate_deg", .field = &k.gate_rad, .range = {0.1, 180}, .unit = "deg",
     .doc = "... as is one turned further than this ...", .degrees = true});
  v({.key = "gate_frames", .field = &k.gate_frames, .range = {1, 1000},
     .doc = "... and this many agreeing votes start or replace the estimate"});
  v({.key = "bridge_m", .field = &k.bridge_m, .range = {0, 100}, .unit = "m",
     .doc = "odometry bridges frames without a confident match this far ..."});
  v({.key = "bridge_s", .field = &k.bridge_s, .range = {0.1, 3600}, .unit = "s", .doc = "... or this long"});
  v({.key = "bridge_stop_m", .field = &k.bridge_stop_m, .range = {0, 10}, .unit = "m",
     .doc = "the stop rule counts frames without a match too while the odometry since the last accepted one is "
            "at most this (0: it waits for a match)"});
  v({.key = "weak_speed_factor", .field = &k.weak_speed_factor, .range = {0, 1}, .doc = "speed factor on a weak match"});
  v({.key = "search_turn_degps", .field = &k.search_turn_radps, .range = {0, 90}, .unit = "deg/s",
     .doc = "without an estimate: search turn rate ...", .degrees = true});
  v({.key = "search_range_deg", .field = &k.search_range_rad, .range = {0, 180}, .unit = "deg",
     .doc = "... within ± this", .degrees = true});
  v({.key = "search_turn_after_s", .field = &k.search_turn_after_s, .range = {0, 3600}, .unit = "s",
     .doc = "... once this long has passed without weak matches steering the search (0: from the start)"});
  v({.key = "search_speed_mps", .field = &k.search_speed_mps, .range = {0, 0.5}, .unit = "m/s",
     .doc = "forward speed while searching"});
  v({.key = "search_steer_confidence", .field = &k.search_steer_confidence, .range = {0, 1},
     .doc = "weak matches from this confidence (below `min_confidence`) steer the search (0: off) ..."});
  v({.key = "search_steer_degps", .field = &k.search_steer_radps, .range = {0, 90}, .unit = "deg/s",
     .doc = "... at up to this turn rate", .degrees = true});
  v({.key = "search_s", .field = &k.search_s, .range = {1, 86400}, .unit = "s",
     .doc = "give up after this long without a goal estimate"});
  v({.key = "verify_back_m", .field = &k.verify_back_m, .range = {0, 5}, .unit = "m",
     .doc = "stop only after a match measured within this of the estimate agreed with it; else back up this far "
            "and approach again, twice at most (0: off)"});
  v({.key = "obstacle_stop_m", .field = &k.obstacle_stop_m, .range = {0, 5}, .unit = "m",
     .doc = "grid pathways: no forward motion with an obstacle nearer than this from the robot's centre (0: off)"});
  v({.key = "obstacle_half_width_m", .field = &k.obstacle_half_width_m, .range = {0.05, 2}, .unit = "m",
     .doc = "... within this of the robot's axis"});
  v({.key = "obstacle_wait_s", .field = &k.obstacle_wait_s, .range = {0.1, 3600}, .unit = "s",
     .doc = "blocked this long ends the run"});
  v({.key = "obstacle_turn_degps", .field = &k.obstacle_turn_radps, .range = {0, 90}, .unit = "deg/s",
     .doc = "while searching, turn towards the freer side at this rate (0: wait)", .degrees = true});
  v({.key = "no_progress_s", .field = &k.no_progress_s, .range = {1, 86400}, .unit = "s",
     .doc = "with an estimate, give up after this long without ..."});
  v({.key = "progress_m", .field = &k.progress_m, .range = {0, 10}, .unit = "m", .doc = "... getting this much closer"});
  v({.key = "timeout_s", .field = &k.timeout_s, .range = {1, 86400}, .unit = "s", .doc = "give up after this long in all"});
}

void describe_rest(Visitor& v, DaemonConfig& c) {
  v.section("goal", "the goal");
  v({.key = "file", .field = &c.goal.file, .unit = "path",
     .doc = "goal file; empty: no goal, the robot stands still while the pipeline runs"});
  v.section("log", "logging");
  v({.key = "level", .field = &c.log.level, .allowed = {"trace", "debug", "info", "warn", "error", "off"},
     .doc = "at info, one line per event and no per-frame lines"});
  v({.key = "summary_s", .field = &c.log.summary_s, .range = {0, 86400}, .unit = "s",
     .doc = "summary line period (0: none); SIGUSR1 prints the full profile at any time"});
  v.section("watchdog", "the threads' watchdog");
  v({.key = "stall_ms", .field = &c.watchdog.stall_ms, .range = {100, 60000}, .unit = "ms",
     .doc = "a thread without progress this long stops the robot and withholds the systemd watchdog"});
}

void describe(Visitor& v, DaemonConfig& c) {
  describe_robot(v, c.robot);
  describe_motor(v, c.motor);
  describe_source(v, c.source);
  describe_camera(v, c.camera);
  describe_pipeline(v, c);
  describe_pathway_sections(v, c);
  describe_rest(v, c);
}

// The pathways' own defaults, where one differs from the general value (pathways/flow-grid.md says why
// each exists; the closed-loop sweeps of tests/nav pin them).
std::vector<PathwayDefault> pathway_defaults() {
  const std::string fg = "flow-grid";
  return {
      {fg, "representation.band_min_m", "0.15", "optic-flow depth of the floor near the focus of expansion is poor"},
      {fg, "matcher.rotation_range_deg", "40.0", "its wrong matches scatter in rotation"},
      {fg, "matcher.min_confidence", "0.16", "flow depth beyond ~2 m is too smeared to match: wrong matches stay below"},
      {fg, "controller.search_speed_mps", "0.2", "optic flow sees depth only while the camera translates: it searches creeping"},
      {fg, "controller.search_s", "40.0", "creeping, it is still getting somewhere (40 s at 0.2 m/s is 8 m)"},
      {fg, "controller.search_turn_degps", "4.0", "flow measured while turning fast is poor"},
      {fg, "controller.search_turn_after_s", "8.0", "it creeps straight while weak matches steer it"},
      {fg, "controller.search_steer_confidence", "0.02", "its far matches are too weak to start an estimate but point the way"},
      {fg, "controller.search_steer_degps", "5.0", "the turn rate below which a pair still measures depth"},
      {fg, "controller.gate_frames", "6", "wrong matches scatter from view to view, right ones agree"},
      {fg, "controller.fusion_gain", "0.2", "its matches scatter by about 0.1 m"},
      {fg, "controller.gate_m", "0.25", "near the goal some matches come out 0.3-0.5 m to the side"},
      {fg, "controller.gate_deg", "8.0", "the same, in rotation"},
      {fg, "controller.bridge_stop_m", "3.0", "a camera turning in place or standing measures no depth"},
      {fg, "controller.approach_m", "0.6", "depth from flow depends on the direction of motion: it comes in along the goal's axis"},
      {fg, "controller.arrive_m", "0.02", "coming in along the axis it would otherwise stop short"},
      {fg, "controller.stop_position_m", "0.03", "the same"},
      {fg, "controller.verify_back_m", "0.6", "its far matches are biased sideways, its near ones are not"},
  };
}

// A double member's value in the file's units and back. Degrees come back to 9 decimals, so that a
// default reads "30.0" and not "29.999999999999996" (and reads back to the same radians).
double file_value(const Param& p, double member) {
  return p.degrees ? std::round(rad2deg(member) * 1e9) / 1e9 : member;
}
double member_value(const Param& p, double file) { return p.degrees ? deg2rad(file) : file; }

// The TOML text of a value.
std::string number_text(double v) {
  std::string s = fmt::format("{}", v);
  if (s.find_first_of(".e") == std::string::npos && std::isfinite(v)) s += ".0";
  return s;
}

std::string value_text(const Param& p) {
  return std::visit(
      [&](auto* f) -> std::string {
        using T = std::remove_pointer_t<decltype(f)>;
        if constexpr (std::is_same_v<T, double>) return number_text(file_value(p, *f));
        else if constexpr (std::is_same_v<T, int>) return std::to_string(*f);
        else if constexpr (std::is_same_v<T, bool>) return *f ? "true" : "false";
        else if constexpr (std::is_same_v<T, std::string>) return fmt::format("\"{}\"", *f);
        else if constexpr (std::is_same_v<T, std::optional<double>>) return *f ? number_text(**f) : "";
        else if constexpr (std::is_same_v<T, std::optional<int>>) return *f ? std::to_string(**f) : "";
        else {
          std::vector<std::string> parts;
          for (double d : *f) parts.push_back(number_text(d));
          return fmt::format("[{}]", fmt::join(parts, ", "));
        }
      },
      p.field);
}

bool is_numeric(const Param& p) {
  return std::holds_alternative<double*>(p.field) || std::holds_alternative<int*>(p.field) ||
         std::holds_alternative<std::optional<double>*>(p.field) || std::holds_alternative<std::optional<int>*>(p.field) ||
         std::holds_alternative<std::array<double, 5>*>(p.field);
}

std::string range_of(const Param& p) {
  if (!p.range_text.empty()) return std::string(p.range_text);
  if (!p.allowed.empty()) return fmt::format("{}", fmt::join(p.allowed, ", "));
  if (!is_numeric(p)) return "";
  return fmt::format("[{:g}, {:g}]", p.range.lo, p.range.hi);
}

// Reads each key from its table (the member's value, or the computed fallback, when absent).
class Reader final : public Visitor {
 public:
  explicit Reader(Table root) : root_(root), table_(root) {}
  void section(std::string_view path, std::string_view) override { table_ = table_at(root_, path); }
  void operator()(const Param& p) override {
    const Table& t = table_;
    std::visit(
        [&](auto* f) {
          using T = std::remove_pointer_t<decltype(f)>;
          if constexpr (std::is_same_v<T, double>)
            *f = member_value(p, t.number(p.key, p.fallback.value_or(file_value(p, *f)), p.range));
          else if constexpr (std::is_same_v<T, int>) *f = static_cast<int>(t.integer(p.key, *f, p.range));
          else if constexpr (std::is_same_v<T, bool>) *f = t.boolean(p.key, *f);
          else if constexpr (std::is_same_v<T, std::string>) *f = t.string(p.key, *f, p.allowed);
          else if constexpr (std::is_same_v<T, std::optional<double>>) {
            if (t.has(p.key)) *f = t.number(p.key, p.range);
          } else if constexpr (std::is_same_v<T, std::optional<int>>) {
            if (t.has(p.key)) *f = static_cast<int>(t.integer(p.key, p.range));
          } else {
            const auto v = t.numbers(p.key, std::vector<double>(f->begin(), f->end()), p.range, f->size(), f->size());
            std::copy(v.begin(), v.end(), f->begin());
          }
        },
        p.field);
  }
  static Table table_at(Table t, std::string_view path) {
    for (size_t at = 0; at <= path.size();) {
      const size_t dot = std::min(path.find('.', at), path.size());
      t = t.table(path.substr(at, dot - at));
      at = dot + 1;
    }
    return t;
  }

 private:
  Table root_;
  Table table_;
};

// Collects the keys (with the member's value) in order.
class Collector final : public Visitor {
 public:
  std::vector<ConfigKey> entries;
  void section(std::string_view path, std::string_view title) override { path_ = path, title_ = title; }
  void operator()(const Param& p) override {
    std::string value = p.fallback_text.empty() ? value_text(p) : std::string(p.fallback_text);
    entries.push_back({path_ + "." + std::string(p.key), std::move(value), std::string(p.unit), range_of(p),
                       std::string(p.doc), path_, title_});
  }

 private:
  std::string path_, title_;
};

// Values by key, for config_values().
class Dumper final : public Visitor {
 public:
  std::map<std::string, std::string> values;
  void section(std::string_view path, std::string_view) override { path_ = path; }
  void operator()(const Param& p) override { values[path_ + "." + std::string(p.key)] = value_text(p); }

 private:
  std::string path_;
};

// The pathway tables: reads [SECTION.PATHWAY] KEY (in the range of SECTION.KEY) into `out`, or sets the
// members from `in`.
class PathwayValues final : public Visitor {
 public:
  PathwayValues(std::optional<Table> root, std::string pathway, std::map<std::string, double>* out,
                const std::map<std::string, double>* in)
      : root_(root), pathway_(std::move(pathway)), out_(out), in_(in) {}
  void section(std::string_view path, std::string_view) override {
    path_ = path;
    if (root_) table_ = root_->table(path).table(pathway_);
  }
  void operator()(const Param& p) override {
    const std::string key = path_ + "." + std::string(p.key);
    auto* d = std::get_if<double*>(&p.field);
    auto* i = std::get_if<int*>(&p.field);
    auto* b = std::get_if<bool*>(&p.field);  // kept as 0 or 1
    if (out_ && table_ && table_->has(p.key)) {
      (*out_)[key] = d   ? table_->number(p.key, 0.0, p.range)
                     : b ? double(table_->boolean(p.key, false))
                         : double(table_->integer(p.key, 0, p.range));
    }
    if (in_) {
      const auto it = in_->find(key);
      if (it == in_->end()) return;
      if (d) **d = member_value(p, it->second);
      if (i) **i = static_cast<int>(it->second);
      if (b) **b = it->second != 0.0;
    }
  }

 private:
  std::optional<Table> root_;
  std::optional<Table> table_;
  std::string pathway_;
  std::string path_;
  std::map<std::string, double>* out_;
  const std::map<std::string, double>* in_;
};

const std::vector<std::string> kPathways = {"flow-grid", "depth-grid", "lines"};

// Keys that were flow-grid copies of a general key, or read by nothing: the one line that says where to go.
void reject_old_keys(const Table& root) {
  const Table ctl = root.table("controller");
  for (const char* key : {"search_speed_mps", "min_confidence", "gate_frames", "search_s", "search_turn_degps",
                          "search_turn_after_s", "search_steer_confidence", "search_steer_degps", "bridge_stop_m",
                          "verify_back_m", "approach_m", "arrive_m", "stop_position_m", "fusion_gain", "gate_m",
                          "gate_deg"}) {
    const std::string old = fmt::format("flow_{}", key);
    if (ctl.has(old)) {
      const std::string section = std::string_view(key) == "min_confidence" ? "matcher" : "controller";
      ctl.fail(old, fmt::format("now `{}` in [{}.flow-grid]", key, section));
    }
  }
  const Table m = root.table("matcher");
  if (m.has("flow_rotation_range_deg"))
    m.fail("flow_rotation_range_deg", "now `rotation_range_deg` in [matcher.flow-grid]");
  if (m.has("method")) m.fail("method", "removed: each pathway (pipeline.pathway) brings its own matcher");
  const Table r = root.table("representation");
  if (r.has("flow_band_min_m")) r.fail("flow_band_min_m", "now `band_min_m` in [representation.flow-grid]");
}

void check(const Table& root, DaemonConfig& c) {
  const Table rt = root.table("robot");
  if (c.robot.port.empty()) rt.fail("port", "must name a serial device or tcp:HOST:PORT");
  if (!robot::supported_baud(c.robot.baud))
    rt.fail("baud", fmt::format("{} is not one of 9600, 19200, 38400, 57600, 115200", c.robot.baud));
  // sonar = false turns the guard off with the rings; a guard distance named beside it is a mistake.
  if (rt.has("sonar_stop_m") && c.robot.sonar_stop_m > 0 && !c.robot.sonar)
    rt.fail("sonar_stop_m", "the sonar guard needs sonar = true");
  try {
    parse_source_spec(c.source.spec);
  } catch (const InputError& e) {
    root.table("source").fail("uri", e.what());
  }
  const auto& p = c.pipeline;
  const auto sizes = pyramid_sizes(p.shape);
  if (sizes.back().width < 4 || sizes.back().height < 4)
    root.table("pipeline").fail("levels", fmt::format("{} levels at zoom {:g} shrink {}x{} below 4x4", p.shape.levels,
                                                      p.shape.zoom, p.shape.width, p.shape.height));
  // The height band and the speeds, of the sections and of each pathway's values.
  const Table rep = root.table("representation"), ctl = root.table("controller");
  auto check_pair = [](const Table& t, const char* lo_key, double lo, const char* hi_key, double hi,
                       const std::string& whose) {
    if (hi > lo) return;
    if (t.has(hi_key) || !t.has(lo_key)) t.fail(hi_key, fmt::format("{:g} must be above {}{} ({:g})", hi, whose, lo_key, lo));
    t.fail(lo_key, fmt::format("{:g} must be below {}{} ({:g})", lo, whose, hi_key, hi));
  };
  check_pair(rep, "band_min_m", c.representation.band_min_m, "band_max_m", c.representation.band_max_m, "");
  if (c.controller.min_speed_mps > c.controller.max_speed_mps)
    ctl.fail("min_speed_mps", fmt::format("{:g} is above max_speed_mps ({:g})", c.controller.min_speed_mps,
                                          c.controller.max_speed_mps));
  for (const std::string& name : kPathways) {
    const DaemonConfig v = c.for_pathway(name);
    const Table own = rep.table(name);
    const bool in_own = own.has("band_min_m") || own.has("band_max_m");
    check_pair(in_own ? own : rep, "band_min_m", v.representation.band_min_m, "band_max_m",
               v.representation.band_max_m, in_own ? "" : name + "'s ");
    if (v.controller.min_speed_mps > v.controller.max_speed_mps) {
      const Table t = ctl.table(name).has("min_speed_mps") ? ctl.table(name) : ctl;
      t.fail("min_speed_mps", fmt::format("{:g} is above {}'s max_speed_mps ({:g})", v.controller.min_speed_mps, name,
                                          v.controller.max_speed_mps));
    }
  }
}

DaemonConfig read(const config::Document& doc) {
  DaemonConfig c;
  c.file = doc.source();
  const Table root = doc.root();
  reject_old_keys(root);
  Reader reader(root);
  describe(reader, c);
  for (const auto& d : pathway_defaults()) c.pathway_values[d.pathway][d.key] = std::stod(d.value);
  for (const std::string& name : kPathways) {
    PathwayValues v(root, name, &c.pathway_values[name], nullptr);
    describe_pathway_sections(v, c);
  }
  check(root, c);
  doc.finish();
  return c;
}

}  // namespace

DaemonConfig DaemonConfig::for_pathway(std::string_view pathway) const {
  DaemonConfig c = *this;
  const auto it = pathway_values.find(pathway);
  if (it == pathway_values.end()) return c;
  PathwayValues v(std::nullopt, std::string(pathway), nullptr, &it->second);
  describe_pathway_sections(v, c);
  return c;
}

std::vector<ConfigKey> config_schema() {
  DaemonConfig c;
  Collector collect;
  describe(collect, c);
  return collect.entries;
}

std::vector<PathwayDefault> config_pathway_defaults() { return pathway_defaults(); }

std::map<std::string, std::string> config_values(const DaemonConfig& config) {
  DaemonConfig c = config;
  Dumper dump;
  describe(dump, c);
  for (const auto& [pathway, values] : c.pathway_values)
    for (const auto& [key, value] : values) dump.values[fmt::format("{}@{}", key, pathway)] = number_text(value);
  return dump.values;
}

std::string config_reference() {
  DaemonConfig c;
  Collector collect;
  describe(collect, c);
  std::string out;
  std::string section;
  for (const auto& e : collect.entries) {
    if (e.section != section) {
      section = e.section;
      out += fmt::format("{}### [{}]: {}\n\n| key | default | unit | range | meaning |\n| --- | --- | --- | --- | --- |\n",
                         out.empty() ? "" : "\n", section, e.title);
    }
    const std::string key = e.key.substr(section.size() + 1);
    out += fmt::format("| `{}` | {} | {} | {} | {} |\n", key, e.value.empty() ? "preset's" : "`" + e.value + "`",
                       e.unit, e.range, e.doc);
  }
  out += "\n### Pathways' own values\n\n"
         "`[controller.PATHWAY]`, `[matcher.PATHWAY]` and `[representation.PATHWAY]` (PATHWAY: flow-grid, "
         "depth-grid, lines) take any key of their section, in its range, for that pathway alone. These are the "
         "pathways' built-in values where they differ from the section's:\n\n"
         "| table | key | default | section's | why |\n| --- | --- | --- | --- | --- |\n";
  const auto general = config_values(DaemonConfig{});
  for (const auto& d : pathway_defaults()) {
    const size_t dot = d.key.find('.');
    out += fmt::format("| `[{}.{}]` | `{}` | `{}` | `{}` | {} |\n", d.key.substr(0, dot), d.pathway, d.key.substr(dot + 1),
                       d.value, general.at(d.key), d.doc);
  }
  return out;
}

DaemonConfig load_config(const std::filesystem::path& path) { return read(config::Document::load(path)); }

DaemonConfig parse_config(std::string_view text, const std::string& source_name) {
  return read(config::Document::parse(text, source_name));
}

void apply_overrides(DaemonConfig& c, const Overrides& o) {
  if (o.serial) {
    if (o.serial->empty()) throw InputError("--serial: empty device name");
    c.robot.port = *o.serial;
  }
  if (o.baud) {
    if (!robot::supported_baud(*o.baud))
      throw InputError(fmt::format("--baud {}: not one of 9600, 19200, 38400, 57600, 115200", *o.baud));
    c.robot.baud = *o.baud;
  }
  if (o.source) {
    try {
      parse_source_spec(*o.source);
    } catch (const InputError& e) {
      throw InputError(fmt::format("--source: {}", e.what()));
    }
    c.source.spec = *o.source;
  }
  if (o.goal) c.goal.file = *o.goal;
  if (o.state_dir) {
    if (o.state_dir->empty()) throw InputError("--state-dir: empty path");
    c.robot.state_dir = *o.state_dir;
  }
  if (o.log_level) {
    if (!log::valid_level(*o.log_level))
      throw InputError(fmt::format("--log-level '{}': not one of trace, debug, info, warn, error, off", *o.log_level));
    c.log.level = *o.log_level;
  }
}

robot::ArcosClientOptions pioneer_options(const DaemonConfig& c) {
  robot::ArcosClientOptions o;
  o.sync_timeout_ms = c.robot.sync_timeout_ms;
  o.sync_attempts = c.robot.sync_attempts;
  o.subclass = c.robot.subclass == "auto" ? "" : c.robot.subclass;
  o.enable_motors = c.robot.enable_motors;
  o.sonar = c.robot.sonar;
  o.drive = c.robot.drive == "vel2" ? robot::DriveMode::Vel2 : robot::DriveMode::VelRvel;
  o.max_vel_mm_s = static_cast<int>(std::lround(c.robot.max_speed_mps * 1000));
  o.max_rvel_deg_s = static_cast<int>(std::lround(c.robot.max_turn_rate_degps));
  o.accel_mm_s2 = static_cast<int>(std::lround(c.robot.accel_mps2 * 1000));
  o.decel_mm_s2 = static_cast<int>(std::lround(c.robot.decel_mps2 * 1000));
  o.rot_accel_deg_s2 = static_cast<int>(std::lround(c.robot.turn_accel_degps2));
  o.bauds = {c.robot.baud};
  if (c.robot.baud_search)
    for (int b : {9600, 38400, 115200, 19200, 57600})
      if (b != c.robot.baud) o.bauds.push_back(b);
  return o;
}

gpu::ContextOptions gpu_options(const DaemonConfig& c) {
  gpu::ContextOptions o{.device_name = c.gpu.device};
  if (c.gpu.validation) o.validation = true;  // else $MRNAV_VALIDATION decides
  return o;
}

MotorOptions motor_options(const DaemonConfig& c) {
  MotorOptions m;
  constexpr int64_t kMs = 1'000'000;
  m.command_timeout_ns = c.motor.command_timeout_ms * kMs;
  m.frame_age_ns = c.motor.frame_age_ms * kMs;
  m.pulse_ns = c.motor.pulse_ms * kMs;
  m.refresh_ns = c.motor.refresh_ms * kMs;
  m.sip_timeout_ns = c.motor.link_timeout_ms * kMs;
  m.max_v_mps = c.robot.max_speed_mps;
  m.max_w_radps = deg2rad(c.robot.max_turn_rate_degps);
  m.stop_on_stall = c.robot.stop_on_stall;
  m.has_bumpers = c.robot.has_bumpers;
  m.sonar_stop_m = c.robot.sonar ? c.robot.sonar_stop_m : 0.0;
  m.sonar_margin_m = c.robot.sonar_margin_m;
  m.sonar_max_age_ns = c.robot.sonar_max_age_ms * kMs;
  if (c.robot.decel_mps2 > 0) m.sonar_decel_mps2 = m.stop_decel_mps2 = c.robot.decel_mps2;
  if (c.robot.turn_accel_degps2 > 0) m.stop_turn_decel_radps2 = deg2rad(c.robot.turn_accel_degps2);
  return m;
}

std::filesystem::path state_dir(const DaemonConfig& c) {
  if (!c.robot.state_dir.empty()) return c.robot.state_dir;
  if (const char* env = std::getenv("STATE_DIRECTORY"); env && *env) {
    const std::string_view v(env);
    return std::filesystem::path(std::string(v.substr(0, v.find(':'))));  // systemd joins several with ':'
  }
  return {};
}

std::filesystem::path motors_marker(const std::filesystem::path& dir) { return dir / "motors-armed"; }

}  // namespace mrnav::pipeline
