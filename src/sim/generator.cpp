#include "mrnav/sim/generator.hpp"

#include <algorithm>
#include <cmath>
#include <deque>
#include <random>
#include <vector>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"
#include "mrnav/sim/random.hpp"
#include "mrnav/sim/robot_model.hpp"

namespace mrnav::sim {
namespace {

// Draws from std::mt19937_64 (its sequence is fixed by the standard) through transforms written here,
// so that a room is the same on every standard library.
class Draw {
 public:
  Draw(uint64_t seed, uint64_t stream) : engine_(rnd::hash({seed, stream})) {}
  double uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  // An integer in [lo, hi], each equally likely.
  int integer(int lo, int hi) { return std::min(hi, lo + static_cast<int>(uniform() * (hi - lo + 1))); }
  bool chance(double p) { return uniform() < p; }
  double angle_deg(double half_range_deg) { return deg2rad(uniform(-half_range_deg, half_range_deg)); }

 private:
  std::mt19937_64 engine_;
};

// Clearance the generator keeps between the start-goal segment (and the start and goal) and every box:
// the footprint's circumscribed radius (it may turn anywhere) and 0.3 m for steering.
double path_clearance() {
  const Footprint f;
  return std::hypot(std::max(f.front, f.rear), f.half_width) + 0.3;
}

// --- the scenario as TOML text

std::string num(double v) { return fmt::format("{:.3f}", std::abs(v) < 5e-4 ? 0.0 : v); }

std::string rgb(const Rgb& c) { return fmt::format("[{}, {}, {}]", num(c[0]), num(c[1]), num(c[2])); }

std::string texture_toml(const TextureSpec& t) {
  static const char* const kinds[] = {"solid", "noise", "tiles", "checker", "poster", "image"};
  std::string s = fmt::format("{{ kind = \"{}\", colour = {}, colour2 = {}, scale = {}, contrast = {}, grain = {}",
                              kinds[static_cast<int>(t.kind)], rgb(t.colour), rgb(t.colour2), num(t.scale),
                              num(t.contrast), num(t.grain));
  if (t.kind == TextureKind::Tiles) s += fmt::format(", joint = {}", num(t.joint));
  return s + " }";
}

std::string surface_name(RoomSurface s) {
  switch (s) {
    case RoomSurface::Floor: return "floor";
    case RoomSurface::Ceiling: return "ceiling";
    case RoomSurface::WallPosX: return "+x";
    case RoomSurface::WallNegX: return "-x";
    case RoomSurface::WallPosY: return "+y";
    case RoomSurface::WallNegY: return "-y";
  }
  return "+x";
}

std::string pose_toml(const Pose2& p) { return fmt::format("[{}, {}, {}]", num(p.x), num(p.y), num(rad2deg(p.theta))); }

std::string to_toml(const Scenario& s, RoomStyle asked, RoomStyle drawn) {
  std::string o;
  o += fmt::format("# Generated room {} (style {}): mrnav sim generate --seed {} --style {}\n", s.seed,
                   room_style_name(drawn), s.seed, room_style_name(asked));
  o += "# The distributions it is drawn from: docs/rooms.md; every key: config/scenarios/lab-6m.toml.\n\n";
  o += fmt::format("seed = {}\n\n", s.seed);
  const RoomSpec& r = s.room;
  o += fmt::format("[room]\nx = [{}, {}]\ny = [{}, {}]\nheight = {}\nskirting_height = {}\nskirting_colour = {}\n",
                   num(r.x_min), num(r.x_max), num(r.y_min), num(r.y_max), num(r.height), num(r.skirting_height),
                   rgb(r.skirting_colour));
  o += fmt::format("floor = {}\nwalls = {}\nceiling = {}\n\n", texture_toml(r.floor), texture_toml(r.walls),
                   texture_toml(r.ceiling));
  const LightingSpec& l = s.lighting;
  o += fmt::format("[lighting]\nambient = {}\ndirection = [{}, {}, {}]\ndirectional = {}\nlamp = [{}, {}, {}]\n"
                   "lamp_power = {}\nlamp_radius = {}\n\n",
                   num(l.ambient), num(l.direction.x()), num(l.direction.y()), num(l.direction.z()), num(l.directional),
                   num(l.lamp.x()), num(l.lamp.y()), num(l.lamp.z()), num(l.lamp_power), num(l.lamp_radius));
  for (const Decal& d : s.decals)
    o += fmt::format("[[decal]]\nsurface = \"{}\"\ncentre = [{}, {}]\nsize = [{}, {}]\ntexture = {}\nframe = {}\n"
                     "frame_colour = {}\n\n",
                     surface_name(d.surface), num(d.centre[0]), num(d.centre[1]), num(d.size[0]), num(d.size[1]),
                     texture_toml(d.texture), num(d.frame.width), rgb(d.frame.colour));
  for (const BoxSpec& b : s.boxes) {
    if (b.panel)
      o += fmt::format("[[panel]]\nname = \"{}\"\ncentre = [{}, {}]\nwidth = {}\nheight = {}\nthickness = {}\n",
                       b.name, num(b.centre[0]), num(b.centre[1]), num(b.size[1]), num(b.size[2]), num(b.size[0]));
    else
      o += fmt::format("[[box]]\nname = \"{}\"\ncentre = [{}, {}]\nsize = [{}, {}, {}]\n", b.name, num(b.centre[0]),
                       num(b.centre[1]), num(b.size[0]), num(b.size[1]), num(b.size[2]));
    o += fmt::format("yaw_deg = {}\ntexture = {}\noutline = {}\n\n", num(rad2deg(b.yaw)), texture_toml(b.texture),
                     num(b.outline.width));
  }
  const Intrinsics& k = s.camera.intrinsics;
  const double hfov_deg = rad2deg(2.0 * std::atan(0.5 * k.width / k.fx));
  o += fmt::format("[camera]\nwidth = {}\nheight = {}\nhfov_deg = {}\nfps = {}\n\n", k.width, k.height, num(hfov_deg),
                   num(s.camera.fps));
  o += fmt::format("[mount]\nheight = {}\nforward = {}\ntilt_deg = {}\n\n", num(s.camera.mount.height),
                   num(s.camera.mount.forward), num(rad2deg(s.camera.mount.tilt)));
  o += fmt::format("[robot]\nstart = {}\ngoal = {}\nodometry_noise = {}\nslip = {}\n\n", pose_toml(s.robot.start),
                   pose_toml(s.robot.goal), num(s.robot.odometry_noise), num(s.robot.slip));
  o += fmt::format("[noise]\nimage_sigma = {}\nvignetting = {}\nbrightness = {}\n", num(s.noise.image_sigma),
                   num(s.noise.vignetting), num(s.noise.brightness));
  return o;
}

// --- the draws (docs/rooms.md lists them)

Rgb tint(Draw& d, double level, double spread) {
  Rgb c{};
  for (double& v : c) v = std::clamp(level * (1.0 + d.uniform(-spread, spread)), 0.0, 1.0);
  return c;
}

enum class Surface { Floor, Walls, Ceiling, Box, Panel, Rug };

TextureSpec random_texture(Draw& d, Surface where) {
  TextureSpec t;
  // Kind weights per surface, in the order solid, noise, tiles, checker, poster.
  std::array<double, 5> w{};
  switch (where) {
    case Surface::Floor: w = {0.2, 0.3, 0.35, 0.15, 0.0}; break;
    case Surface::Walls: w = {0.25, 0.45, 0.15, 0.0, 0.15}; break;
    case Surface::Ceiling: w = {0.3, 0.5, 0.2, 0.0, 0.0}; break;
    case Surface::Box: w = {0.1, 0.5, 0.0, 0.15, 0.25}; break;
    case Surface::Panel: w = {0.1, 0.3, 0.0, 0.1, 0.5}; break;
    case Surface::Rug: w = {0.0, 0.3, 0.0, 0.4, 0.3}; break;
  }
  const TextureKind kinds[] = {TextureKind::Solid, TextureKind::Noise, TextureKind::Tiles, TextureKind::Checker,
                               TextureKind::Poster};
  double u = d.uniform(), acc = 0.0;
  t.kind = TextureKind::Noise;
  for (size_t i = 0; i < w.size(); ++i) {
    acc += w[i];
    if (u < acc) {
      t.kind = kinds[i];
      break;
    }
  }
  const double level = where == Surface::Floor ? d.uniform(0.25, 0.7) : d.uniform(0.3, 0.9);
  t.colour = tint(d, level, 0.15);
  t.colour2 = tint(d, level * d.uniform(0.45, 0.85), 0.15);
  t.contrast = d.chance(0.3) ? d.uniform(0.05, 0.2) : d.uniform(0.3, 0.85);  // one in three low-contrast
  t.grain = d.uniform(0.02, 0.15);
  switch (t.kind) {
    case TextureKind::Tiles: t.scale = d.uniform(0.2, 0.6), t.joint = d.uniform(0.003, 0.01); break;
    case TextureKind::Checker: t.scale = d.uniform(0.1, 0.5); break;
    case TextureKind::Poster: t.scale = d.uniform(0.08, 0.25); break;
    default: t.scale = d.uniform(0.1, 1.0); break;
  }
  return t;
}

// Distance from point p to the rectangle (centre c, half sizes hx, hy, turned by yaw).
double distance_to_rect(const Eigen::Vector2d& p, const Eigen::Vector2d& c, double hx, double hy, double yaw) {
  const Eigen::Vector2d q = Eigen::Rotation2Dd(-yaw) * (p - c);
  return std::hypot(std::max(std::abs(q.x()) - hx, 0.0), std::max(std::abs(q.y()) - hy, 0.0));
}

bool rect_inside_room(const RoomSpec& r, const Eigen::Vector2d& c, double hx, double hy, double yaw, double margin) {
  for (double sx : {-1.0, 1.0})
    for (double sy : {-1.0, 1.0}) {
      const Eigen::Vector2d p = c + Eigen::Rotation2Dd(yaw) * Eigen::Vector2d(sx * hx, sy * hy);
      if (p.x() < r.x_min + margin || p.x() > r.x_max - margin || p.y() < r.y_min + margin || p.y() > r.y_max - margin)
        return false;
    }
  return true;
}

// Whether a box keeps `clearance` from every point of the segment start -> goal.
bool clear_of_path(const BoxSpec& b, const Pose2& start, const Pose2& goal, double clearance) {
  const Eigen::Vector2d a(start.x, start.y), g(goal.x, goal.y), c(b.centre[0], b.centre[1]);
  const int n = std::max(2, static_cast<int>(std::ceil((g - a).norm() / 0.05)));
  for (int i = 0; i <= n; ++i)
    if (distance_to_rect(a + (g - a) * (double(i) / n), c, 0.5 * b.size[0], 0.5 * b.size[1], b.yaw) < clearance)
      return false;
  return true;
}

void draw_wall_decal(Draw& d, const RoomSpec& r, Decal& decal, double width, double height, double centre_height) {
  const RoomSurface walls[] = {RoomSurface::WallPosX, RoomSurface::WallNegX, RoomSurface::WallPosY,
                               RoomSurface::WallNegY};
  decal.surface = walls[d.integer(0, 3)];
  const bool x_wall = decal.surface == RoomSurface::WallPosX || decal.surface == RoomSurface::WallNegX;
  const double lo = x_wall ? r.y_min : r.x_min, hi = x_wall ? r.y_max : r.x_max;
  width = std::min(width, 0.8 * (hi - lo));
  height = std::min(height, r.height - 0.1);
  decal.size = {width, height};
  decal.centre = {d.uniform(lo + 0.5 * width + 0.05, hi - 0.5 * width - 0.05),
                  std::clamp(centre_height, 0.5 * height + 0.01, r.height - 0.5 * height - 0.05)};
}

Scenario draw_room(uint64_t seed, uint64_t stream, RoomStyle& style) {
  Draw d(seed, stream);
  if (style == RoomStyle::Any) style = std::array{RoomStyle::Office, RoomStyle::Corridor, RoomStyle::Hall}[d.integer(0, 2)];
  Scenario s;
  s.seed = seed;
  RoomSpec& r = s.room;
  double length = 0, width = 0;
  switch (style) {
    case RoomStyle::Office: length = d.uniform(5, 9), width = d.uniform(4, 7), r.height = d.uniform(2.4, 3.2); break;
    case RoomStyle::Corridor: length = d.uniform(8, 15), width = d.uniform(3, 4), r.height = d.uniform(2.4, 3.0); break;
    default: length = d.uniform(9, 15), width = d.uniform(7, 10), r.height = d.uniform(3, 4); break;
  }
  r.x_min = 0, r.x_max = length, r.y_min = -0.5 * width, r.y_max = 0.5 * width;
  r.floor = random_texture(d, Surface::Floor);
  r.walls = random_texture(d, Surface::Walls);
  r.ceiling = random_texture(d, Surface::Ceiling);
  r.skirting_height = d.chance(0.7) ? d.uniform(0.05, 0.15) : 0.0;
  r.skirting_colour = tint(d, d.uniform(0.1, 0.5), 0.15);

  LightingSpec& l = s.lighting;
  l.ambient = d.uniform(0.35, 0.8);
  l.direction = {d.uniform(-1, 1), d.uniform(-1, 1), d.uniform(0.5, 1.5)};
  l.directional = d.uniform(0, 0.4);
  l.lamp = {d.uniform(r.x_min, r.x_max), d.uniform(r.y_min, r.y_max), r.height - 0.2};
  l.lamp_power = d.uniform(0, 0.6);
  l.lamp_radius = d.uniform(2, 6);

  // Start and goal: 3 to 8 m apart along a line at any angle, each 0.8 m from the walls; the start faces
  // up to 20 degrees off the line, the goal up to 30 degrees, and the goal looks at least 1.5 m to a wall.
  const double margin = 0.8;
  for (int i = 0;; ++i) {
    if (i > 10000) throw Error(fmt::format("generate: room {}: no start and goal fit the room", seed));
    const double dist = d.uniform(3, 8), phi = d.uniform(-kPi, kPi);
    const Pose2 a{d.uniform(r.x_min + margin, r.x_max - margin), d.uniform(r.y_min + margin, r.y_max - margin),
                  wrap_angle(phi + d.angle_deg(20))};
    const Pose2 g{a.x + dist * std::cos(phi), a.y + dist * std::sin(phi), wrap_angle(phi + d.angle_deg(30))};
    if (g.x < r.x_min + margin || g.x > r.x_max - margin || g.y < r.y_min + margin || g.y > r.y_max - margin) continue;
    const Scenario empty = [&] {
      Scenario e;
      e.room = r;
      return e;
    }();
    if (CollisionWorld(empty).ray({g.x, g.y}, {std::cos(g.theta), std::sin(g.theta)}, 100.0) < 1.5) continue;
    s.robot.start = a, s.robot.goal = g;
    break;
  }
  const Pose2& start = s.robot.start;
  const Pose2& goal = s.robot.goal;

  // Boxes and panels: half of them in the goal's view, 1 to 4 m ahead of it (what a goal view is of),
  // the rest anywhere; none within path_clearance() of the start-goal segment.
  const int n = d.integer(3, 12);
  for (int i = 0; i < n; ++i) {
    const bool panel = d.chance(0.35), in_view = i < (n + 1) / 2;
    BoxSpec b;
    b.panel = panel;
    b.name = fmt::format("{} {}", panel ? "panel" : "box", i + 1);
    if (panel)
      b.size = {d.uniform(0.02, 0.05), d.uniform(0.6, 1.6), std::min(d.uniform(0.8, 2.0), r.height - 0.1)};
    else
      b.size = {d.uniform(0.3, 1.0), d.uniform(0.3, 1.0), std::min(d.uniform(0.3, 1.6), r.height - 0.1)};
    b.texture = random_texture(d, panel ? Surface::Panel : Surface::Box);
    b.outline.width = d.chance(0.6) ? d.uniform(0.01, 0.04) : 0.0;
    bool placed = false;
    for (int k = 0; k < 100 && !placed; ++k) {
      b.yaw = d.angle_deg(90);
      if (in_view) {
        const double dist = d.uniform(1, 4), a = goal.theta + d.angle_deg(35);
        b.centre = {goal.x + dist * std::cos(a), goal.y + dist * std::sin(a)};
      } else {
        b.centre = {d.uniform(r.x_min, r.x_max), d.uniform(r.y_min, r.y_max)};
      }
      placed = rect_inside_room(r, {b.centre[0], b.centre[1]}, 0.5 * b.size[0], 0.5 * b.size[1], b.yaw, 0.05) &&
               clear_of_path(b, start, goal, path_clearance());
    }
    if (placed) s.boxes.push_back(std::move(b));
  }

  // Decals: 1-3 doors, 0-3 windows, 2-8 posters on the walls, 0-2 rugs on the floor.
  for (int i = 0, k = d.integer(1, 3); i < k; ++i) {
    Decal door;
    const double h = d.uniform(1.9, 2.1);
    draw_wall_decal(d, r, door, d.uniform(0.8, 1.0), h, 0.5 * h);
    door.texture = random_texture(d, Surface::Box);
    door.frame = {d.uniform(0.04, 0.08), tint(d, d.uniform(0.2, 0.95), 0.1)};
    s.decals.push_back(std::move(door));
  }
  for (int i = 0, k = d.integer(0, 3); i < k; ++i) {
    Decal window;
    draw_wall_decal(d, r, window, d.uniform(1.0, 2.5), d.uniform(0.8, 1.5), d.uniform(1.3, 1.8));
    window.texture.kind = TextureKind::Noise;
    window.texture.colour = {d.uniform(0.6, 0.85), d.uniform(0.75, 0.9), d.uniform(0.85, 1.0)};
    window.texture.colour2 = {d.uniform(0.4, 0.6), d.uniform(0.55, 0.75), d.uniform(0.75, 0.95)};
    window.texture.scale = d.uniform(0.3, 1.0);
    window.texture.contrast = d.uniform(0.2, 0.6);
    window.texture.grain = d.uniform(0.01, 0.05);
    window.frame = {d.uniform(0.04, 0.08), tint(d, d.uniform(0.7, 0.95), 0.05)};
    s.decals.push_back(std::move(window));
  }
  for (int i = 0, k = d.integer(2, 8); i < k; ++i) {
    Decal poster;
    draw_wall_decal(d, r, poster, d.uniform(0.5, 1.4), d.uniform(0.5, 1.1), d.uniform(1.2, 1.8));
    poster.texture.kind = TextureKind::Poster;
    poster.texture.colour = tint(d, d.uniform(0.2, 0.95), 0.2);
    poster.texture.scale = d.uniform(0.08, 0.2);
    poster.texture.contrast = d.uniform(0.5, 0.95);
    poster.texture.grain = d.uniform(0.02, 0.1);
    poster.frame.width = d.uniform(0.0, 0.04);
    s.decals.push_back(std::move(poster));
  }
  for (int i = 0, k = d.integer(0, 2); i < k; ++i) {
    Decal rug;
    rug.surface = RoomSurface::Floor;
    rug.size = {d.uniform(1.0, 2.5), d.uniform(0.8, 2.0)};
    rug.centre = {d.uniform(r.x_min + 0.5 * rug.size[0], r.x_max - 0.5 * rug.size[0]),
                  d.uniform(r.y_min + 0.5 * rug.size[1], r.y_max - 0.5 * rug.size[1])};
    rug.texture = random_texture(d, Surface::Rug);
    rug.frame = {d.uniform(0.0, 0.08), tint(d, d.uniform(0.1, 0.6), 0.2)};
    s.decals.push_back(std::move(rug));
  }

  // Camera, mount and sensor errors: three rooms in four are noisy, the rest noise-free (so that the
  // benchmark can compare the two).
  s.camera.intrinsics = default_intrinsics(320, 240, deg2rad(d.uniform(50, 75)));
  s.camera.mount.height = d.uniform(0.3, 0.6);
  s.camera.mount.tilt = deg2rad(d.uniform(0, 10));  // down
  if (d.chance(0.75)) {
    s.noise.image_sigma = d.uniform(0, 3);
    s.noise.vignetting = d.uniform(0, 0.4);
    s.noise.brightness = d.uniform(0, 0.08);
    s.robot.odometry_noise = d.uniform(0, 0.03);
    s.robot.slip = d.uniform(0, 0.05);
  }
  return s;
}

}  // namespace

RoomStyle room_style(std::string_view name) {
  if (name == "office") return RoomStyle::Office;
  if (name == "corridor") return RoomStyle::Corridor;
  if (name == "hall") return RoomStyle::Hall;
  if (name == "any") return RoomStyle::Any;
  throw InputError(fmt::format("room style '{}': expected office, corridor, hall or any", name));
}

std::string room_style_name(RoomStyle style) {
  switch (style) {
    case RoomStyle::Office: return "office";
    case RoomStyle::Corridor: return "corridor";
    case RoomStyle::Hall: return "hall";
    case RoomStyle::Any: return "any";
  }
  return "any";
}

std::string generate_room(uint64_t seed, RoomStyle style) {
  for (uint64_t stream = 0; stream < 100; ++stream) {
    RoomStyle drawn = style;
    const Scenario s = draw_room(seed, stream, drawn);
    const std::string text = to_toml(s, style, drawn);
    if (has_free_path(parse_scenario(text, fmt::format("generated room {}", seed)))) return text;
  }
  throw Error(fmt::format("generate: room {}: no draw with a free path from start to goal", seed));
}

bool has_free_path(const Scenario& s, double cell_m) {
  const CollisionWorld world(s);
  if (!world.collision(s.robot.start).empty() || !world.collision(s.robot.goal).empty()) return false;
  const RoomSpec& r = s.room;
  const int nx = std::max(1, static_cast<int>(std::ceil((r.x_max - r.x_min) / cell_m)));
  const int ny = std::max(1, static_cast<int>(std::ceil((r.y_max - r.y_min) / cell_m)));
  auto cell_of = [&](const Pose2& p) {
    const int i = std::clamp(static_cast<int>((p.x - r.x_min) / cell_m), 0, nx - 1);
    const int j = std::clamp(static_cast<int>((p.y - r.y_min) / cell_m), 0, ny - 1);
    return j * nx + i;
  };
  const int from = cell_of(s.robot.start), to = cell_of(s.robot.goal);
  // 0 unknown, 1 free, 2 blocked, 3 visited.
  std::vector<uint8_t> state(size_t(nx) * size_t(ny), 0);
  auto free_cell = [&](int c) {
    if (state[size_t(c)] == 0) {
      const double x = r.x_min + (c % nx + 0.5) * cell_m, y = r.y_min + (c / nx + 0.5) * cell_m;
      bool free = true;
      for (int k = 0; k < 8 && free; ++k) free = world.collision({x, y, k * kPi / 4}).empty();
      state[size_t(c)] = free ? 1 : 2;
    }
    return state[size_t(c)] != 2;
  };
  std::deque<int> queue{from};
  state[size_t(to)] = 1;  // the goal pose itself is free (checked above)
  state[size_t(from)] = 3;
  while (!queue.empty()) {
    const int c = queue.front();
    queue.pop_front();
    if (c == to) return true;
    const int i = c % nx, j = c / nx;
    for (int dj = -1; dj <= 1; ++dj)
      for (int di = -1; di <= 1; ++di) {
        const int a = i + di, b = j + dj;
        if ((di == 0 && dj == 0) || a < 0 || b < 0 || a >= nx || b >= ny) continue;
        const int n = b * nx + a;
        if (state[size_t(n)] == 3 || !free_cell(n)) continue;
        state[size_t(n)] = 3;
        queue.push_back(n);
      }
  }
  return false;
}

Scenario changed_room(const Scenario& s, uint64_t seed) {
  Draw d(seed, 0x6368616e6765ull);
  Scenario c = s;
  const RoomSpec& r = c.room;
  LightingSpec& l = c.lighting;
  const double shift = d.uniform(0, 1.5), a = d.uniform(-kPi, kPi);
  l.lamp.x() = std::clamp(l.lamp.x() + shift * std::cos(a), r.x_min, r.x_max);
  l.lamp.y() = std::clamp(l.lamp.y() + shift * std::sin(a), r.y_min, r.y_max);
  l.lamp_power *= d.uniform(0.5, 0.9);
  l.ambient = std::clamp(l.ambient * d.uniform(0.7, 1.3), 0.0, 2.0);
  if (c.boxes.empty()) return c;
  for (int k = 0; k < 50; ++k) {
    Scenario t = c;
    const size_t i = size_t(d.integer(0, int(t.boxes.size()) - 1));
    if (d.chance(1.0 / 3.0)) {
      t.boxes.erase(t.boxes.begin() + std::ptrdiff_t(i));
    } else {
      const double m = d.uniform(0, 0.5), b = d.uniform(-kPi, kPi);
      t.boxes[i].centre[0] += m * std::cos(b);
      t.boxes[i].centre[1] += m * std::sin(b);
      const BoxSpec& x = t.boxes[i];
      if (!rect_inside_room(r, {x.centre[0], x.centre[1]}, 0.5 * x.size[0], 0.5 * x.size[1], x.yaw, 0.0)) continue;
    }
    if (has_free_path(t)) return t;
  }
  return c;  // no move keeps the path free: the light changes only
}

}  // namespace mrnav::sim
