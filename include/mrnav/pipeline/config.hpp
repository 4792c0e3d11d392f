#pragma once
// mrnavd's configuration: one TOML file (config/mrnavd.toml is the documented default), every key read
// through mrnav::config with its type and range, unknown keys rejected. Any problem is one InputError
// line naming the file, line and key ("mrnavd.toml:14: robot.baud: 1234 is not one of 9600, ...");
// mrnavd prints it and exits with status 2.
//
// Sections: robot (serial link, handshake, limits), motor (timeouts, pulses, real-time priority), source
// (and source.v4l2, source.kinect), camera (intrinsics and mount), gpu, pipeline (working size, pyramid,
// pathway), flow, ego, representation, matcher, controller (the later stages' parameters: validated here,
// consumed by those stages), goal, log, watchdog.
//
// One schema: config.cpp declares every key once (name, the DaemonConfig member that holds it and so its
// default, unit, range, one line of doc); the reader, config_schema(), config_values() and
// config_reference() (docs/configuration.md, `mrnavd --config-reference`) all walk that declaration.
// test_config checks config/mrnavd.toml and docs/configuration.md against it.
#include <array>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "mrnav/core/geometry.hpp"
#include "mrnav/gpu/context.hpp"
#include "mrnav/pipeline/gpu_stage.hpp"
#include "mrnav/pipeline/motor.hpp"
#include "mrnav/pipeline/source.hpp"
#include "mrnav/robot/arcos_client.hpp"

namespace mrnav::pipeline {

struct DaemonConfig {
  std::string file;  // where it was read from

  struct Robot {
    std::string port = "/dev/pioneer";  // tty/pty path, or tcp:HOST:PORT
    int baud = 9600;
    bool baud_search = true;
    std::string subclass = "auto";      // auto | p3dx-sh | p3at-sh | p3dx | p3at
    int sync_timeout_ms = 1000;
    int sync_attempts = 10;
    std::string drive = "vel-rvel";     // vel-rvel | vel2
    bool enable_motors = true;
    // Where the "motors armed" marker lives (a run that enabled the motors and has not ended cleanly);
    // empty: $STATE_DIRECTORY (systemd's StateDirectory=), and without that no marker.
    std::string state_dir;
    bool sonar = true;                  // the front and rear rings are standard on a P3-DX and P3-AT
    // The motor thread's sonar guard (0: off; needs sonar): the distance the robot needs to stop from
    // max_speed_mps at decel_mps2 (0.5 m/s, 0.5 m/s^2: 0.25 m), so that an obstacle first seen inside
    // the braking curve (one that came into a beam late) still leaves room to stop
    // (SonarGuard.ShippedDefaultsStopShortAtTopSpeed).
    double sonar_stop_m = 0.25;
    double sonar_margin_m = 0.05;
    int sonar_max_age_ms = 1000;
    bool has_bumpers = false;
    bool stop_on_stall = true;
    double max_speed_mps = 0.5;
    double max_turn_rate_degps = 60.0;
    double accel_mps2 = 0.3;            // 0: the robot's own default
    double decel_mps2 = 0.5;
    double turn_accel_degps2 = 100.0;
  } robot;

  struct Motor {
    int command_timeout_ms = 200;
    int frame_age_ms = 1000;
    int pulse_ms = 400;
    int refresh_ms = 1000;
    int link_timeout_ms = 2000;
    int realtime_priority = 20;  // 0: do not ask for SCHED_FIFO
  } motor;

  SourceOptions source{.spec = "v4l2:/dev/video0"};

  struct Camera {
    Intrinsics intrinsics{.fx = 525.0, .fy = 525.0, .cx = 319.5, .cy = 239.5, .width = 640, .height = 480};
    CameraMount mount{.height = 0.30, .forward = 0.0, .tilt = 0.0};
  } camera;

  struct Gpu {
    std::string device;  // empty: $MRNAV_DEVICE, then automatic
    bool validation = false;
  } gpu;

  struct Pipeline {
    PyramidShape shape;
    int queue = 1;                      // frames queued between capture and GPU (oldest dropped)
    std::string pathway = "flow-grid";  // flow-grid | depth-grid | lines
  } pipeline;

  // Parameters of the later stages (issues 3, 9, 5, 7). Optional values are "use the preset's".
  struct Flow {
    std::string preset = "fast";  // quality | fast | video (flow-grid runs on keyframe pairs: mrnavd.toml)
    // The data term's weight, 1.5 rather than the presets' 0.15: the flow of a keyframe pair is for
    // depth, and ten times the weight keeps the depth edges of objects in front of walls (mrnavd.toml).
    double lambda = 1.5;
    std::optional<double> zoom, tau, theta, epsilon;
    std::optional<int> scales, warps, iterations, median;
    // TV-L1 on each frame's structure-texture decomposition (vision::TvL1Params::texture): robust to
    // the camera's gain and vignetting (docs/optical-flow.md).
    bool texture = false;
  } flow;
  struct Ego {
    std::string bases;               // learned basis file; empty: ground-plane prior
    std::string scale = "odometry";  // odometry | bases
    std::string robust = "huber";    // huber | tukey | none
    std::string method = "flow";     // flow-grid's egomotion: flow (the paper's fit) | two-view
    int irls_iterations = 3;
    bool fusion = true;
    // Flow-grid pathway: the flow and depth of a pair are measured between keyframes, a new one once the
    // camera has moved keyframe_m or turned keyframe_deg since the last, or keyframe_s has passed
    // (pathways/flow_grid.hpp). 0 for all three: every frame.
    double keyframe_m = 0.15;
    double keyframe_deg = 2.0;
    double keyframe_s = 1.0;
  } ego;
  // The three sections a pathway may give its own values ([controller.flow-grid] etc.; for_pathway()).
  struct Representation {
    double cell_m = 0.05;
    double range_m = 10.0;
    double band_min_m = 0.05;
    double band_max_m = 1.5;
    // Grid pathways: seen free only up to measured depth (match::GridParams::free_needs_depth), and
    // (flow-grid) the goal grid's cells widened along their rays by their depth's deviation.
    bool free_needs_depth = false;
    bool goal_depth_spread = false;
    int line_buckets = 8;
    double line_min_length_px = 5.0;
    double line_min_gradient = 10.0;
  } representation;
  struct Matcher {
    double rotation_range_deg = 45.0;
    double rotation_step_deg = 1.0;
    double min_confidence = 0.1;
    // Grid pathways (pathways/pathways.hpp): search windows without and with a tracked goal, kernel, rival.
    double grid_acquire_m = 8.0;
    double grid_track_m = 0.75;
    double grid_track_deg = 15.0;
    double grid_sigma_m = 0.05;
    double grid_unknown_score = 0.3;
    double grid_rival_m = 0.5;
    double grid_rival_deg = 10.0;
    // Line pathway.
    int line_max_lines = 60;
    double line_max_rotation_deg = 5.0;
    double line_scene_depth_m = 3.0;
    double line_floor_range_m = 4.0;
  } matcher;
  // nav::GoToPoseController's parameters (nav/controller.hpp says what each does; nav::ControllerParams
  // is this with matcher.min_confidence). Angles in radians: the file's keys are in degrees.
  struct Controller {
    double k_rho = 0.3, k_alpha = 0.8, k_beta = 0.15;
    double max_speed_mps = 0.3;
    double min_speed_mps = 0.03;
    double max_turn_rate_radps = deg2rad(30.0);
    double min_turn_rate_radps = deg2rad(2.0);  // smallest useful turn (the robot's RVEL unit is 1 deg/s)
    double turn_in_place_rad = deg2rad(30.0);
    double arrive_m = 0.04;
    double approach_m = 0.0;  // > 0: the approach line's look-ahead (pure pursuit of the goal's axis), m
    double stop_position_m = 0.06;
    double stop_heading_rad = deg2rad(2.5);
    int stop_frames = 3;
    double residual_stop = 0.0;
    double fusion_gain = 0.5;
    double gate_m = 0.5;
    double gate_rad = deg2rad(15.0);
    int gate_frames = 3;
    double bridge_m = 1.0;
    double bridge_s = 3.0;
    // The stop rule counts frames without a confident match too while the odometry path since the last
    // accepted match is at most this (0: off). The flow-grid pathway's: a camera turning in place to the
    // goal's heading measures no depth, so no match comes while it aligns.
    double bridge_stop_m = 0.0;
    double weak_speed_factor = 0.5;
    double search_turn_radps = deg2rad(10.0);
    double search_range_rad = deg2rad(20.0);
    // The search turns (search_turn_radps) only once this long has passed without its weak matches
    // steering it (0: from the start). The flow-grid pathway's: it creeps straight while the weak
    // matches point somewhere, and looks around when they do not.
    double search_turn_after_s = 0.0;
    double search_speed_mps = 0.0;  // forward speed while searching (the flow-grid pathway creeps)
    // While searching, matches from this confidence (below min_confidence; 0: off) steer the search:
    // the median of the last kWeakMatches of them (odometry frame, at most kWeakMatchS old, at least 3)
    // is where the robot turns towards, at most search_steer_radps. The flow-grid pathway's: its far
    // matches are too weak to start an estimate but point the way.
    double search_steer_confidence = 0.0;
    double search_steer_radps = deg2rad(5.0);
    double search_s = 30.0;  // give up after this long without a goal estimate
    // Verification before the stop (0: off): the stop rule holds only once a confident match of a view
    // measured where it was taken (MatchResult::carried false), within verify_back_m of the goal estimate,
    // agreed with the estimate within kVerifyAgreeM. Arriving without one the robot backs up verify_back_m
    // along the goal's axis at kVerifySpeedMps and approaches again, at most kVerifyTries times. The
    // flow-grid pathway's: its far matches are biased sideways by 0.1 to 0.4 m, its near ones are not,
    // and a robot standing at the goal measures no depth.
    double verify_back_m = 0.0;
    // Obstacle stop (grid pathways, MatchResult::clear_ahead_m): no forward motion while the free path
    // ahead (within obstacle_half_width_m of the robot's axis: the grid matcher measures it), less the
    // odometry driven since that grid, is below obstacle_stop_m (0: off); blocked for obstacle_wait_s
    // ends the run. A reading taken more than kObstacleTurnRad ago in heading is void.
    double obstacle_stop_m = 0.5;
    double obstacle_half_width_m = 0.3;
    double obstacle_wait_s = 5.0;
    // While searching (no goal estimate) an obstacle stop also turns the robot in place at this rate
    // towards the freer side of the grid (MatchResult::freer_side; left when even), so that the search
    // goes on around it (0: it only waits).
    double obstacle_turn_radps = deg2rad(10.0);
    double no_progress_s = 30.0;
    double progress_m = 0.05;
    double timeout_s = 300.0;
    bool operator==(const Controller&) const = default;
  } controller;
  // A pathway's own values of keys of those three sections ("flow-grid" -> "controller.min_confidence"
  // -> 0.16): its built-in ones (config_pathway_defaults()) with the file's [controller.flow-grid],
  // [matcher.flow-grid] and [representation.flow-grid] on top.
  std::map<std::string, std::map<std::string, double>, std::less<>> pathway_values;
  // This configuration as the pathway sees it: its pathway_values in place of the sections' values.
  DaemonConfig for_pathway(std::string_view pathway) const;

  struct Goal {
    std::string file;  // empty: no goal, the robot stands still
  } goal;
  struct Log {
    std::string level = "info";
    double summary_s = 10.0;  // 0: no periodic summary
  } log;
  struct Watchdog {
    int stall_ms = 1000;  // a thread without progress this long withholds WATCHDOG=1 and stops the robot
  } watchdog;
};

// Throws InputError (one line naming file:line and key) on any problem.
DaemonConfig load_config(const std::filesystem::path& path);
DaemonConfig parse_config(std::string_view text, const std::string& source_name);

// Command-line overrides: what a user changes most. Each is validated like the file's value.
struct Overrides {
  std::optional<std::string> serial;
  std::optional<int> baud;
  std::optional<std::string> source;
  std::optional<std::string> goal;
  std::optional<std::string> log_level;
  std::optional<std::string> state_dir;
};
void apply_overrides(DaemonConfig& config, const Overrides& overrides);

// Every key, in the order of the file, with its default as TOML text ("" for an optional key whose
// default is its preset's), unit, range ("" when any value of the type goes) and doc line.
struct ConfigKey {
  std::string key;  // "controller.stop_position_m"
  std::string value;
  std::string unit;
  std::string range;
  std::string doc;
  std::string section, title;  // "controller", "going to the goal: ..."
};
std::vector<ConfigKey> config_schema();
// The pathways' built-in values of [controller], [matcher] and [representation] keys that differ from
// the sections' own ("flow-grid", "controller.min_confidence", "0.16", why).
struct PathwayDefault {
  std::string pathway, key, value, doc;
};
std::vector<PathwayDefault> config_pathway_defaults();
// Every key's value in `config` as TOML text ("" for an unset optional key), by key.
std::map<std::string, std::string> config_values(const DaemonConfig& config);
// The reference tables of docs/configuration.md (markdown, one table per section).
std::string config_reference();

robot::ArcosClientOptions pioneer_options(const DaemonConfig& config);
MotorOptions motor_options(const DaemonConfig& config);
gpu::ContextOptions gpu_options(const DaemonConfig& config);
// robot.state_dir, else $STATE_DIRECTORY (its first entry), else empty.
std::filesystem::path state_dir(const DaemonConfig& config);
// The marker a run that enabled the motors leaves until it ends cleanly.
std::filesystem::path motors_marker(const std::filesystem::path& state_dir);

}  // namespace mrnav::pipeline
