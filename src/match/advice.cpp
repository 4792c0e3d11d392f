#include "mrnav/match/advice.hpp"

#include <cmath>
#include <algorithm>
#include <array>
#include <limits>
#include <set>

#include <Eigen/Dense>
#include <fmt/core.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"

namespace mrnav::match {

namespace fs = std::filesystem;

nlohmann::json lines_to_json(std::span<const Line> lines, int width, int height) {
  nlohmann::json j;
  if (width > 0) j["width"] = width;
  if (height > 0) j["height"] = height;
  j["lines"] = nlohmann::json::array();
  for (const Line& l : lines) {
    nlohmann::json o = {{"x1", l.x1}, {"y1", l.y1}, {"x2", l.x2}, {"y2", l.y2}, {"length", l.length},
                        {"polarity", l.polarity}};
    if (l.pixels > 0)
      o.update({{"contrast", l.contrast}, {"residual", l.residual}, {"width", l.width}, {"pixels", l.pixels}});
    j["lines"].push_back(std::move(o));
  }
  return j;
}

LineFile parse_lines_json(const std::string& text, const std::string& source) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {  // parse_error, and out_of_range for a number past a double
    throw InputError(fmt::format("{}: not JSON: {}", source, e.what()));
  }
  if (!j.is_object() || !j.contains("lines") || !j["lines"].is_array())
    throw InputError(fmt::format("{}: expected an object with a \"lines\" array", source));
  LineFile f;
  auto size = [&](const char* key) {
    if (!j.contains(key)) return 0;
    const auto& v = j[key];
    if (!v.is_number_integer() || v.get<int64_t>() < 1 || v.get<int64_t>() > 65535)
      throw InputError(fmt::format("{}: {}: expected an integer in [1, 65535]", source, key));
    return int(v.get<int64_t>());
  };
  f.width = size("width"), f.height = size("height");
  static const std::set<std::string> known = {"x1", "y1", "x2", "y2", "polarity", "contrast", "length",
                                              "residual", "width", "pixels"};
  int idx = 0;
  for (const auto& o : j["lines"]) {
    const std::string where = fmt::format("{}: lines[{}]", source, idx++);
    if (!o.is_object()) throw InputError(where + ": expected an object with x1 y1 x2 y2");
    for (const auto& [key, _] : o.items())
      if (!known.contains(key))
        throw InputError(fmt::format("{}: unknown key \"{}\" (known: x1 y1 x2 y2 polarity contrast length "
                                     "residual width pixels)", where, key));
    auto num = [&](const char* key, std::optional<double> fallback) {
      if (!o.contains(key)) {
        if (fallback) return *fallback;
        throw InputError(fmt::format("{}.{}: missing", where, key));
      }
      if (!o[key].is_number()) throw InputError(fmt::format("{}.{}: not a number", where, key));
      const double v = o[key].get<double>();
      if (!std::isfinite(v) || std::abs(v) > 1e6) throw InputError(fmt::format("{}.{}: {} is not a finite pixel value", where, key, v));
      return v;
    };
    const double x1 = num("x1", {}), y1 = num("y1", {}), x2 = num("x2", {}), y2 = num("y2", {});
    const double pol = num("polarity", 0.0);
    if (pol != -1 && pol != 0 && pol != 1) throw InputError(fmt::format("{}.polarity: {} is not -1, 0 or 1", where, pol));
    Line l = make_line(x1, y1, x2, y2, int(pol));
    if (l.length <= 0) throw InputError(where + ": zero length (x1,y1 == x2,y2)");
    l.contrast = float(num("contrast", 0.0));
    l.residual = float(num("residual", 0.0));
    l.width = float(num("width", 0.0));
    l.pixels = int(num("pixels", 0.0));
    f.lines.push_back(l);
  }
  return f;
}

LineFile read_lines_json(const fs::path& path) { return parse_lines_json(io::read_text(path), path.string()); }

void write_lines_json(const fs::path& path, std::span<const Line> lines, int width, int height) {
  const std::string text = lines_to_json(lines, width, height).dump(1) + "\n";
  io::write_file_atomic(path, text.data(), text.size());
}

OccupancyGrid read_grid_png(const fs::path& path, double cell_m, std::optional<Eigen::Vector2d> origin_m) {
  if (!(cell_m >= 0.005 && cell_m <= 1.0))
    throw InputError(fmt::format("{}: cell size {} m is out of range [0.005, 1]", path.string(), cell_m));
  const ImageU8 pic = io::read_gray(path);
  // As large as a sketch's grid may be (load_goal): 4000 cells is 40 m at 1 cm, 4 km at 1 m.
  constexpr int kMaxCells = 4000;
  if (pic.width() > kMaxCells || pic.height() > kMaxCells)
    throw InputError(fmt::format("{}: {}x{} pixels: a map is at most {}x{} cells", path.string(), pic.width(), pic.height(),
                                 kMaxCells, kMaxCells));
  GridGeometry g;
  g.cell = cell_m;
  g.nx = pic.height();  // picture rows run along x (forward up)
  g.ny = pic.width();   // picture columns along y (left on the left)
  g.x0 = origin_m ? origin_m->x() : 0.0;
  g.y0 = origin_m ? origin_m->y() : -0.5 * g.ny * cell_m;
  OccupancyGrid grid(g);
  int occupied = 0;
  for (int r = 0; r < pic.height(); ++r)
    for (int c = 0; c < pic.width(); ++c) {
      const uint8_t v = pic(c, r);
      const int ix = g.nx - 1 - r, iy = g.ny - 1 - c;
      grid.occupied(ix, iy) = v <= 63;
      grid.seen(ix, iy) = v <= 63 || v >= 192;
      occupied += v <= 63;
    }
  if (occupied == 0) throw InputError(fmt::format("{}: no occupied cells (ink <= 63) in the map", path.string()));
  return grid;
}

OccupancyGrid read_grid_json(const fs::path& path) {
  const std::string src = path.string();
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(io::read_text(path));
  } catch (const nlohmann::json::exception& e) {  // parse_error, and out_of_range for a number past a double
    throw InputError(fmt::format("{}: not JSON: {}", src, e.what()));
  }
  if (!j.is_object()) throw InputError(src + ": expected an object with image and cell_m");
  for (const auto& [key, _] : j.items())
    if (key != "image" && key != "cell_m" && key != "origin_m")
      throw InputError(fmt::format("{}: unknown key \"{}\" (known: image cell_m origin_m)", src, key));
  if (!j.contains("image") || !j["image"].is_string()) throw InputError(src + ": image: missing (a PNG path)");
  if (!j.contains("cell_m") || !j["cell_m"].is_number()) throw InputError(src + ": cell_m: missing (metres per pixel)");
  const double cell = j["cell_m"].get<double>();
  if (!(cell >= 0.005 && cell <= 1.0))
    throw InputError(fmt::format("{}: cell_m: {} is out of range [0.005, 1]", src, cell));
  std::optional<Eigen::Vector2d> origin;
  if (j.contains("origin_m")) {
    const auto& o = j["origin_m"];
    if (!o.is_array() || o.size() != 2 || !o[0].is_number() || !o[1].is_number())
      throw InputError(src + ": origin_m: expected [x0, y0] in metres");
    origin = Eigen::Vector2d(o[0].get<double>(), o[1].get<double>());
    if (!(origin->cwiseAbs().maxCoeff() <= 1e4))
      throw InputError(fmt::format("{}: origin_m: [{}, {}] is out of range (within 10000 m)", src, origin->x(), origin->y()));
  }
  fs::path image = j["image"].get<std::string>();
  if (image.is_relative()) image = path.parent_path() / image;
  return read_grid_png(image, cell, origin);
}

ImageU8 grid_to_picture(const OccupancyGrid& grid) {
  const GridGeometry& g = grid.geo;
  ImageU8 pic(g.ny, g.nx, 128);
  for (int ix = 0; ix < g.nx; ++ix)
    for (int iy = 0; iy < g.ny; ++iy)
      pic(g.ny - 1 - iy, g.nx - 1 - ix) = grid.occupied(ix, iy) ? 0 : grid.seen(ix, iy) ? 255 : 128;
  return pic;
}

void write_grid_png(const fs::path& path, const OccupancyGrid& grid) { io::write_png(path, grid_to_picture(grid)); }

}  // namespace mrnav::match

// ---------------------------------------------------------------------------------------------------
// Sketch and landmark advice.

namespace mrnav::match {

namespace {

using nlohmann::json;

// Strict reading of one JSON object of an advice file: every key known, every value checked, every
// error naming the file and the element ("lab.json: landmarks[3].size: expected ...").
class Obj {
 public:
  // `top`: the file's own object ("lab.json: units_m"); otherwise an element ("lab.json: rects[0].size").
  Obj(const json& j, std::string where, std::initializer_list<const char*> known, bool top = false)
      : j_(j), where_(std::move(where)), sep_(top ? ": " : ".") {
    if (!j_.is_object()) throw InputError(where_ + ": expected an object");
    for (const auto& [key, _] : j_.items()) {
      bool ok = key == "comment";
      for (const char* k : known) ok = ok || key == k;
      if (!ok) {
        std::string list;
        for (const char* k : known) list += fmt::format("{}{}", list.empty() ? "" : " ", k);
        throw InputError(fmt::format("{}: unknown key \"{}\" (known: {} comment)", where_, key, list));
      }
    }
  }
  bool has(const char* key) const { return j_.contains(key); }
  std::string at(const char* key) const { return fmt::format("{}{}{}", where_, sep_, key); }
  const json& get(const char* key) const {
    if (!j_.contains(key)) throw InputError(at(key) + ": missing");
    return j_[key];
  }
  double number(const char* key, double lo, double hi) const {
    const json& v = get(key);
    if (!v.is_number()) throw InputError(at(key) + ": expected a number");
    const double d = v.get<double>();
    if (!std::isfinite(d) || d < lo || d > hi)
      throw InputError(fmt::format("{}: {:g} is out of range [{:g}, {:g}]", at(key), d, lo, hi));
    return d;
  }
  double number_or(const char* key, double fallback, double lo, double hi) const {
    return has(key) ? number(key, lo, hi) : fallback;
  }
  // Two finite numbers, each within +-limit (positive: in (0, limit]).
  Eigen::Vector2d pair(const char* key, double limit, bool positive) const {
    const json& v = get(key);
    const char* what = positive ? "expected two positive numbers" : "expected two numbers [x, y]";
    if (!v.is_array() || v.size() != 2 || !v[0].is_number() || !v[1].is_number()) throw InputError(fmt::format("{}: {}", at(key), what));
    const Eigen::Vector2d p(v[0].get<double>(), v[1].get<double>());
    for (int i = 0; i < 2; ++i) {
      if (!std::isfinite(p[i]) || (positive && !(p[i] > 0))) throw InputError(fmt::format("{}: {}", at(key), what));
      if (std::abs(p[i]) > limit)
        throw InputError(fmt::format("{}: {:g} is beyond the limit of {:g} ({:g} m)", at(key), p[i], limit, kAdviceMaxExtentM));
    }
    return p;
  }
  std::string string(const char* key) const {
    const json& v = get(key);
    if (!v.is_string()) throw InputError(at(key) + ": expected a string");
    return v.get<std::string>();
  }
  const json& array(const char* key) const {
    const json& v = get(key);
    if (!v.is_array()) throw InputError(at(key) + ": expected an array");
    if (v.size() > kAdviceMaxShapes) throw InputError(fmt::format("{}: {} entries, at most {}", at(key), v.size(), kAdviceMaxShapes));
    return v;
  }

 private:
  const json& j_;
  std::string where_;
  const char* sep_;
};

double height_of(const Obj& o) {
  return o.number_or("height_m", std::numeric_limits<double>::quiet_NaN(), 0.01, 20.0);
}

Advice parse_sketch(const json& j, const std::string& src) {
  const Obj top(j, src, {"format", "version", "units_m", "y_axis", "goal", "rects", "segments"}, true);
  if (top.has("version") && top.number("version", 1, 1e6) != 1) throw InputError(src + ": version: this mrnav reads version 1");
  Advice a;
  a.source = src;
  a.kind = "sketch";
  a.units_m = top.number("units_m", 1e-4, 100.0);
  const double limit = kAdviceMaxExtentM / a.units_m;  // in sketch units
  bool down = false;
  if (top.has("y_axis")) {
    const std::string y = top.string("y_axis");
    if (y != "up" && y != "down") throw InputError(fmt::format("{}: \"{}\": expected \"up\" or \"down\"", top.at("y_axis"), y));
    down = y == "down";
  }
  // A y-down drawing (picture coordinates) is the mirror image: flip y and the sense of angles.
  const double sy = down ? -1.0 : 1.0;
  auto flip = [&](Eigen::Vector2d p) { return Eigen::Vector2d(p.x(), sy * p.y()); };
  const Obj g(top.get("goal"), top.at("goal"), {"at", "heading_deg"});
  const Eigen::Vector2d ga = flip(g.pair("at", limit, false));
  a.goal = {ga.x(), ga.y(), wrap_angle(sy * deg2rad(g.number("heading_deg", -360, 360)))};
  if (top.has("rects")) {
    const json& rs = top.array("rects");
    for (size_t i = 0; i < rs.size(); ++i) {
      const Obj r(rs[i], fmt::format("{}: rects[{}]", src, i), {"name", "centre", "size", "yaw_deg", "height_m"});
      AdviceShape s;
      s.kind = AdviceShape::Kind::Rect;
      s.name = r.has("name") ? r.string("name") : fmt::format("rects[{}]", i);
      s.centre = flip(r.pair("centre", limit, false));
      s.size = r.pair("size", limit, true);
      s.yaw = sy * deg2rad(r.number_or("yaw_deg", 0.0, -360, 360));
      s.height_m = height_of(r);
      a.shapes.push_back(std::move(s));
    }
  }
  if (top.has("segments")) {
    const json& ss = top.array("segments");
    for (size_t i = 0; i < ss.size(); ++i) {
      const std::string where = fmt::format("{}: segments[{}]", src, i);
      const Obj r(ss[i], where, {"name", "from", "to", "height_m"});
      AdviceShape s;
      s.kind = AdviceShape::Kind::Segment;
      s.name = r.has("name") ? r.string("name") : fmt::format("segments[{}]", i);
      s.from = flip(r.pair("from", limit, false));
      s.to = flip(r.pair("to", limit, false));
      if ((s.to - s.from).norm() * a.units_m < 1e-3) throw InputError(where + ": from and to are the same point");
      s.height_m = height_of(r);
      a.shapes.push_back(std::move(s));
    }
  }
  if (a.shapes.empty()) throw InputError(src + ": nothing drawn: expected \"rects\" or \"segments\"");
  if (a.shapes.size() > kAdviceMaxShapes)
    throw InputError(fmt::format("{}: {} shapes, at most {}", src, a.shapes.size(), kAdviceMaxShapes));
  return a;
}

// Walls not given on one side end this far to that side of the goal.
constexpr double kOpenWallHalfM = 5.0;

Advice parse_landmarks(const json& j, const std::string& src) {
  const Obj top(j, src, {"format", "version", "landmarks", "walls"}, true);
  if (top.has("version") && top.number("version", 1, 1e6) != 1) throw InputError(src + ": version: this mrnav reads version 1");
  Advice a;
  a.source = src;
  a.kind = "landmarks";
  a.units_m = 1.0;
  a.goal = {0, 0, 0};
  const json& ls = top.array("landmarks");
  std::vector<std::string> names;
  for (size_t i = 0; i < ls.size(); ++i) {
    const std::string where = fmt::format("{}: landmarks[{}]", src, i);
    const Obj l(ls[i], where, {"name", "size", "at", "from", "yaw_deg", "height_m"});
    AdviceShape s;
    s.kind = AdviceShape::Kind::Rect;
    s.name = l.string("name");
    if (s.name.empty()) throw InputError(l.at("name") + ": empty");
    if (std::find(names.begin(), names.end(), s.name) != names.end())
      throw InputError(fmt::format("{}: \"{}\" is named twice", l.at("name"), s.name));
    s.size = l.pair("size", kAdviceMaxExtentM, true);
    s.centre = l.pair("at", kAdviceMaxExtentM, false);
    if (l.has("from")) {
      const std::string from = l.string("from");
      const auto it = std::find(names.begin(), names.end(), from);
      if (it == names.end())
        throw InputError(fmt::format("{}: \"{}\" is not a landmark listed before this one", l.at("from"), from));
      s.centre += a.shapes[size_t(it - names.begin())].centre;
      if (s.centre.cwiseAbs().maxCoeff() > kAdviceMaxExtentM)
        throw InputError(fmt::format("{}: the landmark ends up beyond {:g} m of the goal", where, kAdviceMaxExtentM));
    }
    s.yaw = deg2rad(l.number_or("yaw_deg", 0.0, -360, 360));
    s.height_m = height_of(l);
    names.push_back(s.name);
    a.shapes.push_back(std::move(s));
  }
  if (top.has("walls")) {
    const Obj w(top.get("walls"), top.at("walls"), {"ahead", "behind", "left", "right"});
    const double nan = std::numeric_limits<double>::quiet_NaN();
    const double ahead = w.number_or("ahead", nan, 0.05, kAdviceMaxExtentM), behind = w.number_or("behind", nan, 0.05, kAdviceMaxExtentM);
    const double left = w.number_or("left", nan, 0.05, kAdviceMaxExtentM), right = w.number_or("right", nan, 0.05, kAdviceMaxExtentM);
    const double xa = std::isnan(ahead) ? kOpenWallHalfM : ahead, xb = std::isnan(behind) ? -kOpenWallHalfM : -behind;
    const double yl = std::isnan(left) ? kOpenWallHalfM : left, yr = std::isnan(right) ? -kOpenWallHalfM : -right;
    auto wall = [&](const char* name, Eigen::Vector2d p, Eigen::Vector2d q) {
      AdviceShape s;
      s.kind = AdviceShape::Kind::Segment;
      s.name = name, s.from = p, s.to = q;
      a.shapes.push_back(std::move(s));
    };
    if (!std::isnan(ahead)) wall("wall ahead", {xa, yr}, {xa, yl});
    if (!std::isnan(behind)) wall("wall behind", {xb, yr}, {xb, yl});
    if (!std::isnan(left)) wall("wall left", {xb, yl}, {xa, yl});
    if (!std::isnan(right)) wall("wall right", {xb, yr}, {xa, yr});
  }
  if (a.shapes.empty()) throw InputError(src + ": landmarks: empty (at least one landmark or wall)");
  return a;
}

}  // namespace

bool is_advice_json(const json& j) {
  return j.is_object() && j.contains("format") && j["format"].is_string() &&
         (j["format"] == "mrnav-sketch" || j["format"] == "mrnav-landmarks");
}

Advice parse_advice_json(const std::string& text, const std::string& source) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {  // parse_error, and out_of_range for a number past a double (1e400)
    throw InputError(fmt::format("{}: not JSON: {}", source, e.what()));
  }
  if (!is_advice_json(j))
    throw InputError(source + ": format: expected \"mrnav-sketch\" or \"mrnav-landmarks\"");
  return j["format"] == "mrnav-sketch" ? parse_sketch(j, source) : parse_landmarks(j, source);
}

Advice read_advice_json(const fs::path& path) { return parse_advice_json(io::read_text(path), path.string()); }

json advice_to_json(const Advice& a) {
  // Landmarks are written as a sketch in the goal's frame (both load as the same outlines).
  // Degrees to 1e-6 (a yaw read in whole degrees comes back as 10.999999999999998 otherwise).
  auto deg = [](double rad) { return std::round(rad2deg(rad) * 1e6) / 1e6; };
  auto pt = [](const Eigen::Vector2d& p) { return json::array({p.x(), p.y()}); };
  json j = {{"format", "mrnav-sketch"}, {"version", 1}, {"units_m", a.units_m},
            {"goal", {{"at", pt(a.goal.translation())}, {"heading_deg", deg(a.goal.theta)}}}};
  json rects = json::array(), segs = json::array();
  for (const AdviceShape& s : a.shapes) {
    json o = {{"name", s.name}};
    if (s.kind == AdviceShape::Kind::Rect) {
      o.update({{"centre", pt(s.centre)}, {"size", pt(s.size)}, {"yaw_deg", deg(s.yaw)}});
    } else {
      o.update({{"from", pt(s.from)}, {"to", pt(s.to)}});
    }
    if (std::isfinite(s.height_m)) o["height_m"] = s.height_m;
    (s.kind == AdviceShape::Kind::Rect ? rects : segs).push_back(std::move(o));
  }
  if (!rects.empty()) j["rects"] = std::move(rects);
  if (!segs.empty()) j["segments"] = std::move(segs);
  return j;
}

std::vector<AdviceShape> advice_in_goal_frame(const Advice& a, double scale) {
  const Pose2 inv = a.goal.inverse();
  const double k = a.units_m * scale;
  auto map = [&](const Eigen::Vector2d& p) -> Eigen::Vector2d { return k * (inv * p); };
  std::vector<AdviceShape> out;
  out.reserve(a.shapes.size());
  for (AdviceShape s : a.shapes) {
    s.centre = map(s.centre), s.size *= k, s.yaw = wrap_angle(s.yaw - a.goal.theta);
    s.from = map(s.from), s.to = map(s.to);
    out.push_back(std::move(s));
  }
  return out;
}

namespace {

// The corners of a rectangle, counter-clockwise.
std::array<Eigen::Vector2d, 4> corners(const AdviceShape& s) {
  const Eigen::Vector2d ex(std::cos(s.yaw), std::sin(s.yaw)), ey(-std::sin(s.yaw), std::cos(s.yaw));
  const Eigen::Vector2d hx = 0.5 * s.size.x() * ex, hy = 0.5 * s.size.y() * ey;
  return {s.centre - hx - hy, s.centre + hx - hy, s.centre + hx + hy, s.centre - hx + hy};
}

void draw_segment(OccupancyGrid& g, const Eigen::Vector2d& p, const Eigen::Vector2d& q) {
  const int steps = std::max(1, int(std::ceil(2.0 * (q - p).norm() / g.geo.cell)));
  for (int i = 0; i <= steps; ++i) {
    const Eigen::Vector2d r = p + (q - p) * (double(i) / steps);
    const int ix = g.geo.ix_of(r.x()), iy = g.geo.iy_of(r.y());
    if (g.geo.contains(ix, iy)) g.occupied(ix, iy) = 1;
  }
}

}  // namespace

OccupancyGrid advice_grid(const Advice& a, const GridGeometry& geo, double scale) {
  OccupancyGrid g(geo);
  std::fill(g.seen.pixels().begin(), g.seen.pixels().end(), uint8_t(1));
  for (const AdviceShape& s : advice_in_goal_frame(a, scale)) {
    if (s.kind == AdviceShape::Kind::Segment) {
      draw_segment(g, s.from, s.to);
      continue;
    }
    const auto c = corners(s);
    for (int i = 0; i < 4; ++i) draw_segment(g, c[size_t(i)], c[size_t((i + 1) % 4)]);
  }
  return g;
}

std::vector<double> advice_scales(double max_error, double step) {
  std::vector<double> s;
  const int n = int(std::floor(max_error / step + 1e-9));
  for (int i = -n; i <= n; ++i) s.push_back(1.0 + i * step);
  return s;
}

Expected<AdviceMatch> match_advice(const Advice& a, const OccupancyGrid& current, const GridMatchParams& params,
                                   std::span<const double> scales) {
  std::optional<AdviceMatch> best;
  std::string error = "no scales";
  for (size_t i = 0; i < scales.size(); ++i) {
    const GridMatcher m(advice_grid(a, current.geo, scales[i]), params);
    auto r = m.match(current);
    if (!r) {
      error = r.error().what;
      continue;
    }
    if (!best || r->score > best->match.score) best = AdviceMatch{std::move(*r), scales[i], i};
  }
  if (!best) return fail(error);
  return *best;
}

std::optional<AdviceFit> fit_advice(const Advice& a, std::span<const Eigen::Vector2d> points, const Pose2& goal,
                                    double scale, const AdviceFitParams& params) {
  // The outlines as segments in the goal's frame at scale 1; the model maps a sketch point q to
  // F as t + s R(theta) q.
  std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> segs;
  for (const AdviceShape& sh : advice_in_goal_frame(a, 1.0)) {
    if (sh.kind == AdviceShape::Kind::Segment) {
      segs.emplace_back(sh.from, sh.to);
      continue;
    }
    const auto c = corners(sh);
    for (size_t i = 0; i < 4; ++i) segs.emplace_back(c[i], c[(i + 1) % 4]);
  }
  if (segs.empty() || points.size() < 8) return std::nullopt;
  Eigen::Vector4d x(goal.x, goal.y, goal.theta, scale);  // tx, ty, theta, s
  const double sig2 = params.sigma_m * params.sigma_m;
  AdviceFit fit;
  for (int it = 0; it <= params.iterations; ++it) {
    const Eigen::Rotation2Dd rot(x[2]);
    const Eigen::Matrix2d R = rot.toRotationMatrix();
    const Eigen::Matrix2d dR{{-R(1, 0), -R(0, 0)}, {R(0, 0), -R(1, 0)}};  // d R / d theta
    const Eigen::Vector2d t(x[0], x[1]);
    Eigen::Matrix4d H = Eigen::Matrix4d::Zero();
    Eigen::Vector4d g = Eigen::Vector4d::Zero();
    double in = 0, sum_in = 0;
    for (const Eigen::Vector2d& p : points) {
      // The nearest outline point, in sketch coordinates, by the distance in F.
      const Eigen::Vector2d q = R.transpose() * (p - t) / x[3];
      double best = std::numeric_limits<double>::infinity();
      Eigen::Vector2d c{0, 0};
      for (const auto& [u, v] : segs) {
        const Eigen::Vector2d d = v - u;
        const double l2 = d.squaredNorm();
        const double f = l2 > 0 ? std::clamp((q - u).dot(d) / l2, 0.0, 1.0) : 0.0;
        const Eigen::Vector2d cand = u + f * d;
        if (const double e = (q - cand).squaredNorm(); e < best) best = e, c = cand;
      }
      const Eigen::Vector2d P = t + x[3] * (R * c);
      const Eigen::Vector2d e = p - P;
      const double r = e.norm();
      if (r < 2.0 * params.sigma_m) ++in, sum_in += r * r;
      if (r < 1e-9) continue;
      const Eigen::Vector2d n = e / r;  // residual r = n . (p - P(c)), along the current offset
      Eigen::Vector4d J;
      J << -n.x(), -n.y(), -x[3] * n.dot(dR * c), -n.dot(R * c);
      const double w = 1.0 / (1.0 + r * r / sig2);
      H += w * J * J.transpose();
      g += w * J * r;
    }
    fit.inliers = in / double(points.size());
    fit.rms_m = in > 0 ? std::sqrt(sum_in / in) : std::numeric_limits<double>::infinity();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(H.topLeftCorner<2, 2>());
    fit.conditioning = eig.eigenvalues()[0] / double(points.size());
    if (it == params.iterations) break;
    // Levenberg damping keeps a step sane where the points leave a direction unconstrained.
    H.diagonal() += 1e-6 * H.diagonal().cwiseMax(1e-9);
    const Eigen::Vector4d step = H.ldlt().solve(-g);
    if (!step.allFinite()) return std::nullopt;
    x += step;
    x[3] = std::clamp(x[3], params.scale_min, params.scale_max);
    if (step.head<2>().norm() < 1e-4 && std::abs(step[2]) < 1e-5 && std::abs(step[3]) < 1e-5) {
      it = params.iterations - 1;  // converged: one more pass for the statistics
    }
  }
  fit.goal = Pose2{x[0], x[1], wrap_angle(x[2])};
  fit.scale = x[3];
  return fit;
}

OccupancyGrid regrid_to_goal(const OccupancyGrid& current, const Pose2& goal_in_current, const GridGeometry& geo) {
  OccupancyGrid g(geo);
  for (int ix = 0; ix < geo.nx; ++ix)
    for (int iy = 0; iy < geo.ny; ++iy) {
      const Eigen::Vector2d p = goal_in_current * geo.centre(ix, iy);
      const int cx = current.geo.ix_of(p.x()), cy = current.geo.iy_of(p.y());
      if (!current.geo.contains(cx, cy)) continue;
      g.seen(ix, iy) = current.seen(cx, cy);
      g.occupied(ix, iy) = current.occupied(cx, cy);
    }
  return g;
}

}  // namespace mrnav::match
