#include "mrnav/nav/goal.hpp"

#include <cmath>
#include <set>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"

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
  if (lines) add("lines");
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

json parse_file(const fs::path& path) {
  try {
    return json::parse(io::read_text(path));
  } catch (const json::parse_error& e) {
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
  auto file = [&](const std::string& name) { return fs::path(name).is_relative() ? dir / name : fs::path(name); };
  if (top.has("pose")) {
    const json& p = j["pose"];
    if (!p.is_array() || p.size() != 3 || !p[0].is_number() || !p[1].is_number() || !p[2].is_number())
      throw InputError(src + ": pose: expected [x, y, heading_deg]");
    g.world_pose = Pose2{p[0].get<double>(), p[1].get<double>(), deg2rad(p[2].get<double>())};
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
  if (top.has("view")) g.view = io::read_gray(file(top.string("view")));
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
  if (j.is_object() && j.contains("format")) {
    if (j["format"] != "mrnav-goal")
      throw InputError(fmt::format("{}: format: expected \"mrnav-goal\"", path.string()));
    return load_recorded(path, j);
  }
  Goal g;
  g.source = path;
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
  throw InputError(fmt::format("{}: not a goal: expected a recorded goal (\"format\": \"mrnav-goal\"), a line file "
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
