// mrnav match --goal G --current C: mental rotation between a goal and a current representation.
// G and C are depth images (16-bit PNG; grid pathway), drawn maps (JSON naming a PNG; grid pathway),
// line files (JSON) or images (lines found by the Fast Line Finder).
#include <cstring>
#include <filesystem>
#include <fstream>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/gpu/context.hpp"
#include "mrnav/match/advice.hpp"
#include "mrnav/match/draw.hpp"
#include "mrnav/match/flf.hpp"
#include "mrnav/match/grid_match.hpp"
#include "mrnav/match/pmht.hpp"
#include "mrnav/match/sme.hpp"

namespace mrnav::cli {
namespace {

namespace fs = std::filesystem;

struct Options {
  std::string goal, current, method, png;
  std::vector<double> intrinsics, mount, band;
  double depth_scale = 1000.0;
  match::GridParams grid;
  match::GridMatchParams gm;
  bool json = false;
  bool cpu = false;
  int max_lines = 60;
};

// What a file holds, decided from its content.
struct Input {
  enum Kind { Depth, Map, Lines, Image } kind;
  std::string path;
  match::OccupancyGrid grid;  // Depth, Map
  match::LineSet lines;       // Lines, Image
  ImageU8 image;              // Image
};

// Bit depth of a PNG from its IHDR chunk, 0 when the file is not a PNG.
int png_bit_depth(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  unsigned char h[26] = {};
  if (!in.read(reinterpret_cast<char*>(h), sizeof h)) return 0;
  const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (std::memcmp(h, sig, 8) != 0 || std::memcmp(h + 12, "IHDR", 4) != 0) return 0;
  return h[24];
}

Input load(const std::string& path, const Options& o, const char* role) {
  Input in;
  in.path = path;
  if (!fs::exists(path)) throw InputError(fmt::format("{} {}: no such file", role, path));
  if (fs::path(path).extension() == ".json") {
    const std::string text = io::read_text(path);
    nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
    if (j.is_object() && j.contains("cell_m")) {
      in.kind = Input::Map;
      in.grid = match::read_grid_json(path);
    } else {
      in.kind = Input::Lines;
      in.lines = match::parse_lines_json(text, path).lines;
    }
    return in;
  }
  if (png_bit_depth(path) == 16) {
    in.kind = Input::Depth;
    if (o.intrinsics.size() != 4)
      throw InputError(fmt::format("{} {}: a depth image needs --intrinsics fx,fy,cx,cy", role, path));
    const ImageU16 raw = io::read_u16(path);
    ImageF depth(raw.width(), raw.height());
    for (size_t i = 0; i < raw.size(); ++i) depth[i] = float(raw[i] / o.depth_scale);
    Intrinsics k;
    k.fx = o.intrinsics[0], k.fy = o.intrinsics[1], k.cx = o.intrinsics[2], k.cy = o.intrinsics[3];
    k.width = raw.width(), k.height = raw.height();
    CameraMount mount;
    if (!o.mount.empty()) mount.height = o.mount[0], mount.tilt = deg2rad(o.mount[1]);
    in.grid = match::grid_from_depth(depth, k, mount, o.grid);
    return in;
  }
  in.kind = Input::Image;
  in.image = io::read_gray(path);
  return in;
}

Runner setup(CLI::App& cmd) {
  auto o = std::make_shared<Options>();
  cmd.add_option("--goal", o->goal, "Goal: depth PNG (16-bit), map JSON, line JSON or image")->required();
  cmd.add_option("--current", o->current, "Current view, same kinds")->required();
  cmd.add_option("--method", o->method, "grid, sme or pmht (default: grid for depth/maps, pmht for lines)")
      ->check(CLI::IsMember({"grid", "sme", "pmht"}));
  cmd.add_option("--intrinsics", o->intrinsics, "fx,fy,cx,cy of the depth camera (pixels)")->delimiter(',')->expected(4);
  cmd.add_option("--mount", o->mount, "height_m,tilt_deg of the camera on the robot (default 0.3,0)")
      ->delimiter(',')->expected(2);
  cmd.add_option("--depth-scale", o->depth_scale, "Depth PNG units per metre (1000: mm; TUM: 5000)")
      ->check(CLI::Range(1.0, 1e6))->capture_default_str();
  cmd.add_option("--cell", o->grid.cell, "Grid cell size, metres")->capture_default_str();
  cmd.add_option("--range", o->grid.max_range, "Grid range, metres")->capture_default_str();
  cmd.add_option("--band", o->band, "Height band zmin,zmax above the floor, metres")->delimiter(',')->expected(2);
  cmd.add_option("--max-rotation", o->gm.max_rotation_deg, "Grid search: +- degrees")->capture_default_str();
  cmd.add_option("--max-translation", o->gm.max_translation_m, "Grid search: +- metres")->capture_default_str();
  cmd.add_flag("--brute-force", o->gm.brute_force, "Grid search: score every candidate");
  cmd.add_flag("--cpu", o->cpu, "Find lines of images with the CPU reference (no GPU)");
  cmd.add_option("--max-lines", o->max_lines, "Lines kept from an image (the longest; line files are kept whole)")
      ->check(CLI::Range(2, 100000))->capture_default_str();
  cmd.add_option("--png", o->png, "Write a picture of the match");
  cmd.add_flag("--json", o->json, "Print one JSON object");
  return [o] {
    if (o->band.size() == 2) o->grid.z_min = o->band[0], o->grid.z_max = o->band[1];
    o->grid.validate();
    o->gm.validate();
    Input goal = load(o->goal, *o, "goal"), cur = load(o->current, *o, "current");
    const bool goal_grid = goal.kind == Input::Depth || goal.kind == Input::Map;
    const bool cur_grid = cur.kind == Input::Depth || cur.kind == Input::Map;
    if (goal_grid != cur_grid)
      throw InputError(fmt::format("goal {} is {} but current {} is {}: both must be grids or both lines", goal.path,
                                   goal_grid ? "a grid" : "lines", cur.path, cur_grid ? "a grid" : "lines"));
    const std::string method = !o->method.empty() ? o->method : goal_grid ? "grid" : "pmht";
    if ((method == "grid") != goal_grid)
      throw InputError(fmt::format("--method {} does not fit {} inputs", method, goal_grid ? "grid" : "line"));

    nlohmann::json j = {{"method", method}, {"goal", goal.path}, {"current", cur.path}};
    int status = 0;
    if (goal_grid) {
      const match::GridMatcher matcher(goal.grid, o->gm);
      const int64_t t0 = monotonic_ns();
      const auto m = matcher.match(cur.grid);
      const double ms = double(monotonic_ns() - t0) * 1e-6;
      if (!m) throw Error(m.error().what);
      const Pose2& p = m->goal_in_current;
      j["ms"] = ms;
      j["goal_in_current"] = {{"x", p.x}, {"y", p.y}, {"theta_deg", rad2deg(p.theta)}};
      j["confidence"] = m->confidence;
      j["score"] = m->score;
      j["rival_score"] = m->rival_score;
      j["overlap"] = m->overlap;
      j["points"] = m->points;
      j["evaluations"] = m->evaluations;
      j["brute_force_evaluations"] = m->brute_force_evaluations;
      j["covariance"] = {m->covariance(0, 0), m->covariance(1, 1), m->covariance(2, 2)};
      if (!o->png.empty()) {
        // Goal grid (black occupied, white seen, grey unknown) with the current cells mapped in red.
        const ImageU8 pic = match::grid_to_picture(goal.grid);
        viz::Rgb rgb{std::vector<uint8_t>(pic.size() * 3), pic.width(), pic.height()};
        for (size_t i = 0; i < pic.size(); ++i) rgb.pixels[3 * i] = rgb.pixels[3 * i + 1] = rgb.pixels[3 * i + 2] = pic[i];
        const auto& g = goal.grid.geo;
        for (const auto& q : cur.grid.occupied_points()) {
          const Eigen::Vector2d r = m->current_in_goal * q;
          const int ix = g.ix_of(r.x()), iy = g.iy_of(r.y());
          if (!g.contains(ix, iy)) continue;
          const size_t i = size_t(g.nx - 1 - ix) * size_t(g.ny) + size_t(g.ny - 1 - iy);
          rgb.pixels[3 * i] = 255, rgb.pixels[3 * i + 1] = 30, rgb.pixels[3 * i + 2] = 30;
        }
        io::write_png_rgb(o->png, rgb.width, rgb.height, rgb.pixels.data());
      }
      if (!o->json)
        fmt::print("grid match: goal at x {:.3f} m, y {:.3f} m, heading {:.2f} deg in the current robot frame\n"
                   "  confidence {:.3f} (score {:.3f}, rival {:.3f}), overlap {:.2f}, {} points, {} evaluations "
                   "(brute force {}), {:.2f} ms\n",
                   p.x, p.y, rad2deg(p.theta), m->confidence, m->score, m->rival_score, m->overlap, m->points,
                   m->evaluations, m->brute_force_evaluations, ms);
    } else {
      // Images become line sets (the FLF on the GPU unless --cpu).
      std::unique_ptr<gpu::Context> ctx;
      for (Input* in : {&goal, &cur}) {
        if (in->kind != Input::Image) continue;
        if (o->cpu) {
          in->lines = match::detect_lines_cpu(in->image, {});
        } else {
          if (!ctx) ctx = std::make_unique<gpu::Context>(gpu::ContextOptions{.quiet = true});
          match::FlfDetector det(*ctx, {}, in->image.width(), in->image.height());
          if (auto r = det.detect(in->image, in->lines); !r) throw Error(r.error().what);
        }
        // The detector lists lines longest first; the rest of an image's lines are mostly texture.
        if (in->lines.size() > size_t(o->max_lines)) in->lines.resize(size_t(o->max_lines));
      }
      const int64_t t0 = monotonic_ns();
      const match::LineMatch m = method == "sme" ? match::match_sme(goal.lines, cur.lines)
                                                 : match::match_lines(goal.lines, cur.lines);
      const double ms = double(monotonic_ns() - t0) * 1e-6;
      const auto& t = m.goal_to_current;
      j["ms"] = ms;
      j["goal_lines"] = goal.lines.size();
      j["current_lines"] = cur.lines.size();
      j["goal_to_current"] = {{"theta_deg", rad2deg(t.theta)}, {"scale", t.scale}, {"tx", t.tx}, {"ty", t.ty}};
      j["confidence"] = m.confidence;
      j["inliers"] = m.inliers;
      j["residual_px"] = m.residual_px;
      j["structural_score"] = m.structural_score;
      j["iterations"] = m.iterations;
      j["correspondences"] = nlohmann::json::array();
      for (const auto& c : m.correspondences)
        j["correspondences"].push_back({{"goal", c.goal}, {"current", c.current}, {"weight", c.weight}});
      if (!o->png.empty()) {
        // The current view (its image, else black) with its lines in blue and the goal mapped in red.
        ImageU8 bg = cur.kind == Input::Image ? cur.image : ImageU8(640, 480, 0);
        match::DrawStyle blue{.by_direction = false, .colour = {70, 110, 255}, .thickness = 1, .ticks = false};
        viz::Rgb pic = match::draw_lines(bg, cur.lines, blue);
        match::LineSet mapped;
        for (const auto& l : goal.lines) mapped.push_back(t(l));
        match::DrawStyle red{.by_direction = false, .colour = {255, 50, 50}, .thickness = 1, .ticks = false};
        match::draw_lines_over(pic, mapped, red);
        io::write_png_rgb(o->png, pic.width, pic.height, pic.pixels.data());
      }
      if (m.inliers < 2) status = kExitFailed;
      if (!o->json)
        fmt::print("{} match: goal -> current rotation {:.2f} deg, scale {:.4f}, translation ({:.1f}, {:.1f}) px\n"
                   "  confidence {:.3f}, {} correspondences, {} inliers, residual {:.2f} px, {} + {} lines, "
                   "{:.2f} ms{}\n",
                   method, rad2deg(t.theta), t.scale, t.tx, t.ty, m.confidence, m.correspondences.size(), m.inliers,
                   m.residual_px, goal.lines.size(), cur.lines.size(), ms, status ? " (no match)" : "");
    }
    if (o->json) print_json(j.dump());
    return status;
  };
}

Register reg(nullptr, "match", "Mental rotation: recover the transform between a goal and the current view", setup);

}  // namespace
}  // namespace mrnav::cli
