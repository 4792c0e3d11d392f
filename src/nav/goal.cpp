#include "mrnav/nav/goal.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <set>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/pipeline/source.hpp"
#include "mrnav/sim/random.hpp"

namespace mrnav::nav {

namespace fs = std::filesystem;
using nlohmann::json;

const GoalGrid* Goal::grid(const std::string& pathway) const {
  if (pathway == "depth-grid" && depth_grid) return &*depth_grid;
  if (pathway == "flow-grid" && flow_grid) return &*flow_grid;
  return nullptr;
}

std::string Goal::pathways() const {
  std::string s;
  auto add = [&](const char* name) { s += s.empty() ? name : fmt::format(", {}", name); };
  if (depth_grid) add("depth-grid");
  if (flow_grid) add("flow-grid");
  if (lines || advice) add("lines");
  return s.empty() ? "none" : s;
}

namespace {

// Strict readers of one JSON object: every key must be known, every value of its type.
class Fields {
 public:
  Fields(const json& j, std::string where, std::set<std::string> known) : j_(j), where_(std::move(where)) {
    if (!j_.is_object()) throw InputError(fmt::format("{}: expected an object", where_));
    for (const auto& [key, _] : j_.items())
      if (!known.contains(key)) {
        std::string list;
        for (const auto& k : known) list += (list.empty() ? "" : " ") + k;
        throw InputError(fmt::format("{}: unknown key \"{}\" (known: {})", where_, key, list));
      }
  }
  bool has(const char* key) const { return j_.contains(key); }
  double number(const char* key, double lo, double hi) const {
    if (!j_.contains(key)) throw InputError(fmt::format("{}.{}: missing", where_, key));
    const json& v = j_[key];
    if (!v.is_number()) throw InputError(fmt::format("{}.{}: expected a number", where_, key));
    const double d = v.get<double>();
    if (!(d >= lo && d <= hi)) throw InputError(fmt::format("{}.{}: {} is out of range [{:g}, {:g}]", where_, key, d, lo, hi));
    return d;
  }
  std::string string(const char* key) const {
    if (!j_.contains(key) || !j_[key].is_string()) throw InputError(fmt::format("{}.{}: expected a file name", where_, key));
    return j_[key].get<std::string>();
  }
  const json& object(const char* key) const {
    if (!j_.contains(key) || !j_[key].is_object()) throw InputError(fmt::format("{}.{}: expected an object", where_, key));
    return j_[key];
  }
  std::string where(const char* key) const { return fmt::format("{}.{}", where_, key); }

 private:
  const json& j_;
  std::string where_;
};

// A goal file's JSON is at most this large (a recorded goal is a few kB; a line file with 100 000
// lines is 15 MB): a bigger one is not a goal, and is refused before it is read into memory.
constexpr uintmax_t kMaxGoalFileBytes = 64u << 20;

// A file a goal names (its view, maps and lines): a regular file (not /dev/zero, not a FIFO) of at most
// kMaxGoalFileBytes. Returns the path.
fs::path bounded_file(const fs::path& path, const std::string& where) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw InputError(fmt::format("{}: {}: no such file", where, path.string()));
  if (const uintmax_t n = fs::file_size(path, ec); !ec && n > kMaxGoalFileBytes)
    throw InputError(fmt::format("{}: {}: {} bytes: a goal's files are at most {} MiB", where, path.string(), n,
                                 kMaxGoalFileBytes >> 20));
  return path;
}

json parse_file(const fs::path& path) {
  std::error_code ec;
  if (const uintmax_t n = fs::file_size(path, ec); !ec && n > kMaxGoalFileBytes)
    throw InputError(fmt::format("{}: {} bytes: a goal file is at most {} MiB", path.string(), n, kMaxGoalFileBytes >> 20));
  try {
    return json::parse(io::read_text(path));
  } catch (const json::exception& e) {  // parse_error, and out_of_range for a number past a double (1e400)
    throw InputError(fmt::format("{}: not JSON: {}", path.string(), e.what()));
  }
}

double residual_of(const Fields& f) {
  return f.has("residual") ? f.number("residual", 0.0, 1e6) : std::numeric_limits<double>::quiet_NaN();
}

// [[z1, z2] or null, ...], one per goal line, depths in (0, 100] m.
std::vector<EndDepths> end_depths_of(const json& a, const std::string& where, size_t lines) {
  if (!a.is_array() || a.size() != lines)
    throw InputError(fmt::format("{}: expected an array of {} entries (one per line), [z1, z2] or null", where, lines));
  std::vector<EndDepths> out;
  for (size_t i = 0; i < a.size(); ++i) {
    const json& e = a[i];
    if (e.is_null()) {
      out.push_back({std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::quiet_NaN()});
      continue;
    }
    if (!e.is_array() || e.size() != 2 || !e[0].is_number() || !e[1].is_number())
      throw InputError(fmt::format("{}[{}]: expected [z1, z2] in metres or null", where, i));
    const double z1 = e[0].get<double>(), z2 = e[1].get<double>();
    if (!(z1 > 0 && z1 <= 100 && z2 > 0 && z2 <= 100))
      throw InputError(fmt::format("{}[{}]: [{}, {}]: depths must lie in (0, 100] m", where, i, z1, z2));
    out.push_back({float(z1), float(z2)});
  }
  return out;
}

Goal load_recorded(const fs::path& path, const json& j) {
  const std::string src = path.string();
  const Fields top(j, src, {"format", "version", "pose", "camera", "view", "pathways"});
  const double version = top.number("version", 1, 1e6);
  if (version != kGoalVersion)
    throw InputError(fmt::format("{}: version {:g}: this mrnav reads goal files of version {}", src, version, kGoalVersion));
  Goal g;
  g.source = path;
  g.kind = "recorded";
  const fs::path dir = path.parent_path();
  auto file = [&](const std::string& name) {
    const fs::path p = fs::path(name).is_relative() ? dir / name : fs::path(name);
    return bounded_file(p, src);
  };
  if (top.has("pose")) {
    const json& p = j["pose"];
    if (!p.is_array() || p.size() != 3 || !p[0].is_number() || !p[1].is_number() || !p[2].is_number())
      throw InputError(src + ": pose: expected [x, y, heading_deg]");
    // Within 10 km and one turn either way.
    const double x = p[0].get<double>(), y = p[1].get<double>(), heading = p[2].get<double>();
    if (!(std::abs(x) <= 1e4 && std::abs(y) <= 1e4 && std::abs(heading) <= 360))
      throw InputError(fmt::format("{}: pose: [{}, {}, {}] is out of range (x, y within 10000 m, heading within 360 deg)",
                                   src, x, y, heading));
    g.world_pose = Pose2{x, y, deg2rad(heading)};
  }
  if (top.has("camera")) {
    const Fields c(top.object("camera"), top.where("camera"), {"width", "height", "fx", "fy", "cx", "cy", "mount"});
    Intrinsics k;
    k.width = int(c.number("width", 1, 65535));
    k.height = int(c.number("height", 1, 65535));
    k.fx = c.number("fx", 1e-3, 1e6), k.fy = c.number("fy", 1e-3, 1e6);
    k.cx = c.number("cx", -1e5, 1e5), k.cy = c.number("cy", -1e5, 1e5);
    g.intrinsics = k;
    if (c.has("mount")) {
      const Fields m(c.object("mount"), c.where("mount"), {"height_m", "forward_m", "tilt_deg"});
      g.mount = CameraMount{m.number("height_m", 0, 10), m.number("forward_m", -10, 10), deg2rad(m.number("tilt_deg", -90, 90))};
    }
  }
  if (top.has("view")) {
    g.view = io::read_gray(file(top.string("view")));
    if (const std::string why = pipeline::frame_size_problem(g.view.width(), g.view.height()); !why.empty())
      throw InputError(fmt::format("{}: view: {}: {}", src, top.string("view"), why));
  }
  const Fields ps(top.object("pathways"), top.where("pathways"), {"depth-grid", "flow-grid", "lines"});
  for (const char* name : {"depth-grid", "flow-grid"}) {
    if (!ps.has(name)) continue;
    const Fields e(j["pathways"][name], ps.where(name), {"map", "residual"});
    GoalGrid gg{match::read_grid_json(file(e.string("map"))), residual_of(e)};
    (std::string(name) == "depth-grid" ? g.depth_grid : g.flow_grid) = std::move(gg);
  }
  if (ps.has("lines")) {
    const Fields e(j["pathways"]["lines"], ps.where("lines"), {"lines", "residual", "end_depths_m"});
    g.lines = GoalLines{match::read_lines_json(file(e.string("lines"))), residual_of(e), {}};
    if (e.has("end_depths_m")) g.lines->end_depths = end_depths_of(j["pathways"]["lines"]["end_depths_m"],
                                                                   e.where("end_depths_m"), g.lines->lines.lines.size());
  }
  if (!g.depth_grid && !g.flow_grid && !g.lines) throw InputError(src + ": pathways: no representation recorded");
  return g;
}

}  // namespace

Goal load_goal(const fs::path& path, double advice_cell_m) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw InputError(fmt::format("goal {}: no such file", path.string()));
  std::string ext = path.extension().string();
  for (char& ch : ext) ch = char(std::tolower(static_cast<unsigned char>(ch)));
  if (ext == ".png" || ext == ".pgm") {
    Goal g;
    g.source = path;
    g.kind = "advice-map";
    GoalGrid gg{match::read_grid_png(path, advice_cell_m)};
    g.depth_grid = gg;
    g.flow_grid = std::move(gg);
    return g;
  }
  const json j = parse_file(path);
  if (j.is_object() && j.contains("format") && !match::is_advice_json(j)) {
    if (j["format"] != "mrnav-goal")
      throw InputError(fmt::format("{}: format: expected \"mrnav-goal\", \"mrnav-sketch\" or \"mrnav-landmarks\"", path.string()));
    return load_recorded(path, j);
  }
  Goal g;
  g.source = path;
  if (match::is_advice_json(j)) {
    match::Advice a = match::parse_advice_json(j.dump(), path.string());
    g.kind = "advice-" + a.kind;
    // The outlines at scale 1 on a grid covering them at the largest searched scale, 1 m to spare.
    double reach = 1.0;
    for (const match::AdviceShape& s : match::advice_in_goal_frame(a, 1.25))
      for (const Eigen::Vector2d& p : {s.centre, s.from, s.to}) reach = std::max(reach, p.cwiseAbs().maxCoeff() + 0.5 * s.size.norm());
    match::GridGeometry geo;
    geo.cell = advice_cell_m;
    geo.x0 = geo.y0 = -(reach + 1.0);
    geo.nx = geo.ny = int(std::ceil(2.0 * (reach + 1.0) / advice_cell_m));
    if (geo.nx > 4000) throw InputError(fmt::format("{}: the advice spans {:.0f} m: too large for a grid of {:g} m cells", path.string(), 2 * reach, advice_cell_m));
    GoalGrid gg{match::advice_grid(a, geo, 1.0)};
    g.depth_grid = gg;
    g.flow_grid = std::move(gg);
    g.advice = std::move(a);
    return g;
  }
  if (j.is_object() && j.contains("lines")) {
    g.kind = "advice-lines";
    g.lines = GoalLines{match::parse_lines_json(j.dump(), path.string()), std::numeric_limits<double>::quiet_NaN(), {}};
    return g;
  }
  if (j.is_object() && j.contains("image")) {
    g.kind = "advice-map";
    GoalGrid gg{match::read_grid_json(path)};
    g.depth_grid = gg;
    g.flow_grid = std::move(gg);
    return g;
  }
  throw InputError(fmt::format("{}: not a goal: expected a recorded goal (\"format\": \"mrnav-goal\"), a sketch or "
                               "landmark file (\"format\": \"mrnav-sketch\" / \"mrnav-landmarks\"), a line file "
                               "(\"lines\") or a map file (\"image\", \"cell_m\")",
                               path.string()));
}

void save_goal(const fs::path& path, const Goal& goal) {
  const fs::path dir = path.parent_path().empty() ? fs::path(".") : path.parent_path();
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw Error(fmt::format("goal {}: cannot create {}: {}", path.string(), dir.string(), ec.message()));
  const std::string stem = path.stem().string();
  json j = {{"format", "mrnav-goal"}, {"version", kGoalVersion}};
  if (goal.world_pose) j["pose"] = {goal.world_pose->x, goal.world_pose->y, rad2deg(goal.world_pose->theta)};
  if (goal.intrinsics) {
    const Intrinsics& k = *goal.intrinsics;
    j["camera"] = {{"width", k.width}, {"height", k.height}, {"fx", k.fx}, {"fy", k.fy}, {"cx", k.cx}, {"cy", k.cy}};
    if (goal.mount)
      j["camera"]["mount"] = {{"height_m", goal.mount->height}, {"forward_m", goal.mount->forward},
                              {"tilt_deg", rad2deg(goal.mount->tilt)}};
  }
  if (!goal.view.empty()) {
    const std::string name = stem + ".view.png";
    io::write_png(dir / name, goal.view);
    j["view"] = name;
  }
  j["pathways"] = json::object();
  auto residual = [](json& e, double r) {
    if (std::isfinite(r)) e["residual"] = r;
  };
  for (const char* name : {"depth-grid", "flow-grid"}) {
    const GoalGrid* gg = goal.grid(name);
    if (!gg) continue;
    const std::string png = fmt::format("{}.{}.png", stem, name), desc = fmt::format("{}.{}.json", stem, name);
    match::write_grid_png(dir / png, gg->grid);
    const json m = {{"image", png}, {"cell_m", gg->grid.geo.cell}, {"origin_m", {gg->grid.geo.x0, gg->grid.geo.y0}}};
    const std::string text = m.dump(1) + "\n";
    io::write_file_atomic(dir / desc, text.data(), text.size());
    json e = {{"map", desc}};
    residual(e, gg->residual);
    j["pathways"][name] = std::move(e);
  }
  if (goal.lines) {
    const std::string name = stem + ".lines.json";
    match::write_lines_json(dir / name, goal.lines->lines.lines, goal.lines->lines.width, goal.lines->lines.height);
    json e = {{"lines", name}};
    residual(e, goal.lines->residual);
    if (!goal.lines->end_depths.empty()) {
      if (goal.lines->end_depths.size() != goal.lines->lines.lines.size())
        throw Error(fmt::format("goal {}: {} line end depths for {} lines", path.string(), goal.lines->end_depths.size(),
                                goal.lines->lines.lines.size()));
      json d = json::array();
      for (const EndDepths& z : goal.lines->end_depths)
        d.push_back(std::isfinite(z[0]) && std::isfinite(z[1]) ? json{z[0], z[1]} : json(nullptr));
      e["end_depths_m"] = std::move(d);
    }
    j["pathways"]["lines"] = std::move(e);
  }
  if (j["pathways"].empty()) throw Error(fmt::format("goal {}: nothing to save (no representation)", path.string()));
  const std::string text = j.dump(1) + "\n";
  io::write_file_atomic(path, text.data(), text.size());
}

}  // namespace mrnav::nav

namespace mrnav::nav {

GoalLines advice_lines(const match::Advice& advice, const Intrinsics& k, const CameraMount& mount, double scale) {
  const Eigen::Isometry3d cam_from_robot = mount.robot_from_camera().inverse();
  const Eigen::Vector2d eye(mount.forward, 0.0);
  GoalLines out;
  out.lines.width = k.width, out.lines.height = k.height;
  constexpr double kNear = 0.2;  // m: edges nearer the camera than this are cut there
  // One 3-D edge (robot frame) clipped to the space in front of the camera and to the image.
  auto add = [&](const Eigen::Vector3d& p, const Eigen::Vector3d& q) {
    Eigen::Vector3d a = cam_from_robot * p, b = cam_from_robot * q;
    if (a.z() < kNear && b.z() < kNear) return;
    if (a.z() < kNear) a = a + (b - a) * ((kNear - a.z()) / (b.z() - a.z()));
    if (b.z() < kNear) b = b + (a - b) * ((kNear - b.z()) / (a.z() - b.z()));
    // Clip in the image by sampling the segment (Liang-Barsky on a projected segment is not linear in
    // depth; 64 steps along it are plenty for a goal description).
    constexpr int kSteps = 64;
    int first = -1, last = -1;
    for (int i = 0; i <= kSteps; ++i) {
      const Eigen::Vector2d uv = k.project(a + (b - a) * (double(i) / kSteps));
      const bool in = uv.x() >= 0 && uv.y() >= 0 && uv.x() <= k.width - 1 && uv.y() <= k.height - 1;
      if (in && first < 0) first = i;
      if (in) last = i;
    }
    if (first < 0 || last == first) return;
    const Eigen::Vector3d c = a + (b - a) * (double(first) / kSteps), d = a + (b - a) * (double(last) / kSteps);
    const Eigen::Vector2d u = k.project(c), v = k.project(d);
    match::Line l = match::make_line(u.x(), u.y(), v.x(), v.y(), 0);
    if (l.length < 8.0) return;
    out.lines.lines.push_back(l);
    out.end_depths.push_back({float(c.z()), float(d.z())});
  };
  for (const match::AdviceShape& s : match::advice_in_goal_frame(advice, scale)) {
    const double h = s.height_m;
    if (s.kind == match::AdviceShape::Kind::Segment) {
      add({s.from.x(), s.from.y(), 0.0}, {s.to.x(), s.to.y(), 0.0});
      continue;
    }
    const Eigen::Vector2d ex(std::cos(s.yaw), std::sin(s.yaw)), ey(-std::sin(s.yaw), std::cos(s.yaw));
    const Eigen::Vector2d hx = 0.5 * s.size.x() * ex, hy = 0.5 * s.size.y() * ey;
    const std::array<Eigen::Vector2d, 4> c = {s.centre - hx - hy, s.centre + hx - hy, s.centre + hx + hy, s.centre - hx + hy};
    std::array<bool, 4> corner_seen{};
    for (int i = 0; i < 4; ++i) {
      const Eigen::Vector2d& p = c[size_t(i)];
      const Eigen::Vector2d& q = c[size_t((i + 1) % 4)];
      // The corners run counter-clockwise, so a face's outward normal is its edge turned clockwise.
      const Eigen::Vector2d e = q - p, normal(e.y(), -e.x());
      if (normal.dot(0.5 * (p + q) - eye) >= 0.0) continue;  // faces away from the camera
      corner_seen[size_t(i)] = corner_seen[size_t((i + 1) % 4)] = true;
      add({p.x(), p.y(), 0.0}, {q.x(), q.y(), 0.0});
      if (std::isfinite(h)) add({p.x(), p.y(), h}, {q.x(), q.y(), h});
    }
    if (std::isfinite(h))
      for (int i = 0; i < 4; ++i)
        if (corner_seen[size_t(i)]) add({c[size_t(i)].x(), c[size_t(i)].y(), 0.0}, {c[size_t(i)].x(), c[size_t(i)].y(), h});
  }
  if (out.lines.lines.size() < 4) {
    out.lines.lines.clear();
    out.end_depths.clear();
  }
  return out;
}

match::Advice sketch_scenario(const sim::Scenario& sc, uint64_t seed, const SketchNoise& n) {
  using sim::rnd::hash;
  using sim::rnd::uniform;
  auto u = [&](uint64_t what, uint64_t i) { return uniform(hash({seed, 0x534B45ull, what, i})); };
  auto round_to = [](double v, double step) { return step * std::round(v / step); };
  // The drawing's frame: turned and shifted at random, in centimetres that are off by the scale error.
  const double scale = 1.0 + n.scale_error * (2.0 * u(1, 0) - 1.0);
  const Pose2 sketch_from_world{200.0 * (2.0 * u(2, 0) - 1.0), 200.0 * (2.0 * u(3, 0) - 1.0), wrap_angle(2.0 * kPi * u(4, 0))};
  const double units_per_m = 100.0 * scale;
  auto to_sketch = [&](Eigen::Vector2d p) -> Eigen::Vector2d {
    const Pose2 r{0, 0, sketch_from_world.theta};
    return r * (units_per_m * p) + sketch_from_world.translation();
  };
  match::Advice a;
  a.source = fmt::format("{} (sketched, seed {})", sc.source.string(), seed);
  a.kind = "sketch";
  a.units_m = 0.01;
  const Eigen::Vector2d g = to_sketch(sc.robot.goal.translation());
  a.goal = {g.x(), g.y(), wrap_angle(sc.robot.goal.theta + sketch_from_world.theta)};
  // Objects left out: the round(leave_out * N) with the smallest draws.
  const size_t nobj = sc.boxes.size();
  std::vector<size_t> order(nobj);
  for (size_t i = 0; i < nobj; ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t x, size_t y) { return u(5, x) < u(5, y); });
  const size_t omit = size_t(std::lround(n.leave_out * double(nobj)));
  std::vector<bool> left_out(nobj, false);
  for (size_t i = 0; i < omit; ++i) left_out[order[i]] = true;
  for (size_t i = 0; i < nobj; ++i) {
    if (left_out[i]) continue;
    const sim::BoxSpec& b = sc.boxes[i];
    const double r = n.jitter_m * std::sqrt(u(6, i)), phi = 2.0 * kPi * u(7, i);
    const Eigen::Vector2d centre(b.centre[0] + r * std::cos(phi), b.centre[1] + r * std::sin(phi));
    match::AdviceShape s;
    s.kind = match::AdviceShape::Kind::Rect;
    s.name = b.name.empty() ? fmt::format("object {}", i + 1) : b.name;
    s.centre = to_sketch(centre);
    // A person rounds sizes (a panel's thickness up to the rounding step) and angles.
    const double sx = std::max(n.round_m, round_to(b.size[0], n.round_m)), sy = std::max(n.round_m, round_to(b.size[1], n.round_m));
    s.size = Eigen::Vector2d(sx, sy) * units_per_m;
    s.yaw = wrap_angle(round_to(b.yaw, deg2rad(15.0)) + sketch_from_world.theta);
    s.height_m = std::max(n.round_m, round_to(b.size[2], n.round_m));
    a.shapes.push_back(std::move(s));
  }
  // The walls where they are (the room's shape is what a plan gets right; its scale is off with the rest).
  const sim::RoomSpec& room = sc.room;
  const double x0 = room.x_min, x1 = room.x_max, y0 = room.y_min, y1 = room.y_max;
  const std::array<Eigen::Vector2d, 4> c = {Eigen::Vector2d(x0, y0), Eigen::Vector2d(x1, y0), Eigen::Vector2d(x1, y1), Eigen::Vector2d(x0, y1)};
  const char* names[] = {"right wall", "far wall", "left wall", "near wall"};
  for (int i = 0; i < 4; ++i) {
    match::AdviceShape s;
    s.kind = match::AdviceShape::Kind::Segment;
    s.name = names[i];
    s.from = to_sketch(c[size_t(i)]);
    s.to = to_sketch(c[size_t((i + 1) % 4)]);
    a.shapes.push_back(std::move(s));
  }
  // Whole units, as a drawing would give them.
  for (match::AdviceShape& s : a.shapes) {
    for (Eigen::Vector2d* p : {&s.centre, &s.size, &s.from, &s.to}) *p = p->array().round().matrix();
    s.yaw = deg2rad(std::round(rad2deg(s.yaw)));
  }
  a.goal = {std::round(a.goal.x), std::round(a.goal.y), deg2rad(std::round(rad2deg(a.goal.theta)))};
  return a;
}

}  // namespace mrnav::nav
