#pragma once
// A simulator scenario: the room, its surfaces and textures, boxes and panels, the camera and its mount,
// the robot (start, goal, Pioneer 3-DX limits, odometry errors), sensor noise and the seed. Read from a
// TOML file (config/scenarios/*.toml, every key documented in lab-6m.toml) through mrnav::config, so an
// unknown key or a value out of range is one InputError naming the file, the line, the key and the range.
//
// Units in the files: metres, degrees (keys ending in _deg), seconds; in this struct: metres, radians,
// seconds. World frame: the floor, x forward, y left, z up (geometry.hpp).
#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "mrnav/core/geometry.hpp"

namespace mrnav::sim {

using Rgb = std::array<double, 3>;  // linear 0..1

enum class TextureKind { Solid, Noise, Tiles, Checker, Poster, Image };

// How a surface looks. Procedural kinds are a deterministic function of the seed; every kind adds
// `grain` (fine noise, so that optic flow has something to track everywhere).
struct TextureSpec {
  TextureKind kind = TextureKind::Noise;
  Rgb colour{0.7, 0.7, 0.7};
  Rgb colour2{0.4, 0.4, 0.4};
  double scale = 0.2;     // feature size, m: noise wavelength, tile or checker size, poster blob size
  double contrast = 0.5;  // 0..1: how far the pattern swings between colour and colour2
  double grain = 0.06;    // 0..1: amplitude of the fine noise (a few texels)
  double joint = 0.006;   // tiles: grout width, m (drawn in colour2)
  std::optional<uint64_t> seed;       // default: derived from the scenario seed and the surface
  std::filesystem::path image;        // kind = Image: any OpenCV-readable picture, tiled over the surface
  double image_width = 1.0;           // kind = Image: physical width of one copy of the picture, m
};

// Dark bands along a face's borders (box outlines, panel frames): strong straight edges for the lines.
struct Outline {
  double width = 0.0;  // m; 0 = none
  Rgb colour{0.08, 0.08, 0.08};
};

// Named room surfaces. Wall "+x" is the wall at x = x_max (facing -x), and so on.
enum class RoomSurface { Floor, Ceiling, WallPosX, WallNegX, WallPosY, WallNegY };

// A picture painted onto a room surface: poster, door, whiteboard, window, rug.
// centre: for walls (along, height) where `along` is the world coordinate along the wall (y on the x
// walls, x on the y walls); for the floor and ceiling (x, y).
struct Decal {
  RoomSurface surface = RoomSurface::WallPosX;
  std::array<double, 2> centre{0.0, 1.0};
  std::array<double, 2> size{1.0, 1.0};  // (width, height) on walls, (x extent, y extent) on floor/ceiling
  TextureSpec texture;
  Outline frame;  // frame band inside the decal's rectangle
};

// An axis-aligned box in its own frame, turned by yaw about z, standing at height z (0 = on the floor).
// Panels (thin vertical boards) are boxes whose x size is the thickness.
struct BoxSpec {
  std::string name;
  bool panel = false;  // came from a [[panel]] entry
  std::array<double, 2> centre{0.0, 0.0};  // floor position of the centre, m
  double z = 0.0;                          // bottom height, m
  std::array<double, 3> size{0.5, 0.5, 0.5};
  double yaw = 0.0;  // rad, counter-clockwise; a panel's faces look along its local x
  TextureSpec texture;
  Outline outline;
};

struct RoomSpec {
  double x_min = -2.0, x_max = 10.0, y_min = -4.0, y_max = 4.0;
  double height = 3.0;
  TextureSpec floor, ceiling, walls;
  double skirting_height = 0.1;  // m; 0 = none
  Rgb skirting_colour{0.25, 0.22, 0.2};
};

// Light baked into the textures (view-independent, so brightness constancy holds): ambient, a
// directional light and a point lamp with 1 / (1 + d^2 / r^2) fall-off; both Lambertian.
struct LightingSpec {
  double ambient = 0.55;
  Eigen::Vector3d direction{-0.4, 0.3, 1.0};  // towards the light
  double directional = 0.3;
  Eigen::Vector3d lamp{4.0, 0.0, 2.8};
  double lamp_power = 0.35;
  double lamp_radius = 3.5;
};

// The default camera: 320x240, 60 degree horizontal field of view, square pixels, centred.
Intrinsics default_intrinsics(int width = 320, int height = 240, double hfov = deg2rad(60.0));

struct CameraSpec {
  Intrinsics intrinsics = default_intrinsics();  // pinhole, no distortion
  double fps = 30.0;
  CameraMount mount{0.45, 0.1, 0.0};
};

// Pioneer 3-DX: absolute tops from ARIA's p3dx-sh.p (MaxVelocity 2200 mm/s, MaxRVelocity 500 deg/s);
// accelerations are MobileSim's session defaults (EmulatePioneer.hh: 300 mm/s^2, 100 deg/s^2).
struct RobotSpec {
  Pose2 start{0.0, 0.0, 0.0};
  Pose2 goal{6.0, 0.0, 0.0};
  std::string name = "mrnav-sim";
  std::string subclass = "p3dx-sh";
  double max_vel = 2.2;              // m/s (top; SETV may lower the session maximum)
  double max_rvel = deg2rad(500.0);  // rad/s
  double trans_accel = 0.3, trans_decel = 0.3;                // m/s^2
  double rot_accel = deg2rad(100.0), rot_decel = deg2rad(100.0);  // rad/s^2
  double watchdog = 2.0;    // s without a client packet before the robot halts
  double sip_period = 0.1;  // s between standard SIPs
  double odometry_noise = 0.0;  // relative error of each wheel's distance, std dev, drawn every SIP period
  double slip = 0.0;            // the ground moves (1 - slip) of what the encoders count
  double battery = 13.0;        // V, reported in the SIP
};

// Image effects applied after rendering (all zero = a perfect camera).
struct NoiseSpec {
  double image_sigma = 0.0;  // Gaussian noise, grey levels (0..255 scale)
  double vignetting = 0.0;   // fraction of brightness lost in the image corners (cos^4-like, radial^2)
  double brightness = 0.0;   // per-frame gain drawn uniformly in [1 - b, 1 + b]
  // Auto exposure (docs/simulator.md): the camera's gain g follows the scene's brightness by a
  // first-order loop on log g, as a camera's exposure control does: after frame k, whose mean grey
  // level is m_k, g_{k+1} = g_k (target / m_k)^(1 / frames), clamped to [1/16, 16]; g_0 = 1. On a
  // static scene without clipping, log(m / target) decays as (1 - 1/frames)^k (time constant `frames`).
  bool auto_exposure = false;
  double auto_exposure_target = 110.0;  // grey level 0..255
  double auto_exposure_frames = 6.0;    // the loop's time constant, frames
};

// The Kinect v1 depth camera's errors on top of the renderer's exact depth (docs/simulator.md; all off
// = ideal depth). Every simulated depth frame also goes through the Kinect's 11-bit raw disparity and
// the Kinect source's table (pathways::KinectDepthModel): the disparity quantisation and the range limits
// (0.305 m to source.kinect.max_depth_m) are always there.
struct KinectSpec {
  bool noise = false;   // disparity noise: the depth's std dev grows with the square of depth
  bool edges = false;   // no reading at depth edges nor in the IR projector's shadow
  bool dark = false;    // no reading on dark surfaces
  bool offset = false;  // depth as the IR camera sees it, beside the colour camera
  // Disparity noise in the device's own pixels (640 wide, focal length kKinectFocalPx): 0.07 px gives
  // the depth std dev z^2 * 0.07 / (580 * 0.075) = 1.6 mm at 1 m and 4 cm at 5 m (Khoshelham and
  // Elberink, "Accuracy and Resolution of Kinect Depth Data", 2012).
  double disparity_sigma_px = 0.07;
  double edge_jump = 0.1;     // relative depth step between neighbouring pixels that makes an edge
  double dark_level = 12.0;   // grey level (before the camera's gain) below which no reading
  // Kinect v1 as seen from behind, left to right: IR camera, colour camera, IR projector. The IR
  // camera sits 2.5 cm left of the colour camera, the projector 7.5 cm right of the IR camera.
  double ir_offset_m = 0.025;
  double baseline_m = 0.075;
};

struct RenderSpec {
  int supersample = 2;    // samples per pixel along each axis at geometric edges
  double texel = 0.01;    // texture resolution, m per texel
  int threads = 1;        // renderer threads (results do not depend on it)
};

struct Scenario {
  std::filesystem::path source;  // the file it came from (for messages and relative paths)
  uint64_t seed = 1;
  RoomSpec room;
  LightingSpec lighting;
  std::vector<Decal> decals;
  std::vector<BoxSpec> boxes;  // boxes and panels
  CameraSpec camera;
  RobotSpec robot;
  NoiseSpec noise;
  KinectSpec kinect;
  RenderSpec render;
};

// Reads a scenario file. A file may start from another with `base = "other.toml"` (relative to its own
// directory): every key it gives replaces the base's value; a [[box]], [[panel]] or [[decal]] list
// given replaces the base's whole list. Throws InputError for any problem, naming file, key and range.
Scenario load_scenario(const std::filesystem::path& path);
// The same from text (source_name is used in messages; `base` is resolved from base_dir).
Scenario parse_scenario(std::string_view text, const std::string& source_name,
                        const std::filesystem::path& base_dir = {});

}  // namespace mrnav::sim
