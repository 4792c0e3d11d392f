// mrnav bench lines: the Fast Line Finder against OpenCV's LSD on the York Urban images (recall of the
// hand-labelled segments and time per image, side by side in one run), then matcher timings (50 lines,
// 200x200 grid).
#include <filesystem>
#include <random>

#include <Eigen/Core>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/core/stats.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/gpu/context.hpp"
#include "mrnav/match/flf.hpp"
#include "mrnav/match/grid_match.hpp"
#include "mrnav/match/peers.hpp"
#include "mrnav/match/pmht.hpp"
#include "mrnav/match/sme.hpp"
#include "mrnav/match/synthetic.hpp"

namespace mrnav::cli {
namespace {

namespace fs = std::filesystem;

fs::path default_data_dir() {
  if (const char* env = std::getenv("MRNAV_DATA"); env && *env) return env;
  for (fs::path p : {fs::path("../shared/data"), fs::read_symlink("/proc/self/exe").parent_path() / "../../../shared/data"})
    if (fs::exists(p / "lines/york-urban")) return fs::weakly_canonical(p);
  return "../shared/data";
}

struct Options {
  std::string data;
  int repeat = 10;
  bool json = false;
  bool no_gpu = false;
  bool sweep = false;
};

struct Row {
  std::string image, detector;
  size_t lines = 0;
  match::Recall recall;
  double ms = 0;  // median wall time per image
};

struct MatcherRow {
  std::string name, size;
  double ms = 0;
  int64_t evaluations = 0;
  std::string note;
};

template <class F>
double median_ms(int repeat, F&& f);

// Matcher timings on synthetic inputs with known answers: 50-line scenes (30% clutter, 20% missing,
// 15% broken) and a 200 x 200 grid (5 cm cells, 10 m ahead, 5 m to each side) of a rendered room.
std::vector<MatcherRow> bench_matchers(int repeat) {
  std::vector<MatcherRow> rows;
  std::mt19937 rng(2013);
  const match::synth::Corruption noisy{.missing = 0.2, .clutter = 0.3, .noise_px = 0.5, .broken = 0.15, .shorten = 0.1};
  std::vector<double> t_sme, t_pmht;
  int ok_sme = 0, ok_pmht = 0, trials = 20;
  size_t measured = 0;
  for (int k = 0; k < trials; ++k) {
    const match::LineSet scene = match::synth::structured_lines(50, 640, 480, rng);
    std::uniform_real_distribution<double> rot(-30, 30), tr(-50, 50), ls(std::log(0.8), std::log(1.25));
    const match::Similarity2 truth =
        match::similarity_about({320, 240}, deg2rad(rot(rng)), std::exp(ls(rng)), tr(rng), tr(rng));
    const auto view = match::synth::make_view(scene, truth, noisy, rng);
    measured += view.lines.size();
    match::LineMatch s, m;
    t_sme.push_back(median_ms(std::max(1, repeat / 5), [&] { s = match::match_sme(scene, view.lines); }));
    t_pmht.push_back(median_ms(std::max(1, repeat / 5), [&] { m = match::match_lines(scene, view.lines); }));
    auto good = [&](const match::Similarity2& e) {
      return std::abs(wrap_angle(e.theta - truth.theta)) < deg2rad(1.0) &&
             (e(Eigen::Vector2d(320, 240)) - truth(Eigen::Vector2d(320, 240))).norm() < 0.02 * 640;
    };
    ok_sme += good(s.goal_to_current), ok_pmht += good(m.goal_to_current);
  }
  const std::string lines = fmt::format("50 goal, ~{} current", measured / size_t(trials));
  rows.push_back({"SME (structure mapping)", lines, stats::median(t_sme), 0,
                  fmt::format("{}/{} within 1 deg and 2%", ok_sme, trials)});
  rows.push_back({"SME + PMHT (EM)", lines, stats::median(t_pmht), 0,
                  fmt::format("{}/{} within 1 deg and 2%", ok_pmht, trials)});

  // Grid: a 10 x 9 m room, the robot 0.8 m behind and 5 degrees off the goal pose.
  const match::synth::World world = match::synth::example_room(7, 10.0, 9.0);
  Intrinsics k;
  k.fx = k.fy = 260, k.cx = 159.5, k.cy = 119.5, k.width = 320, k.height = 240;
  const CameraMount mount{.height = 0.4, .forward = 0.1, .tilt = deg2rad(5.0)};
  match::GridParams gp;
  gp.cell = 0.05, gp.max_range = 10.0, gp.lateral_range = 5.0;
  const Pose2 goal_pose{-3.0, 0.2, 0.05}, cur_pose{-3.8, 0.4, 0.05 + deg2rad(5.0)};
  const auto goal = match::grid_from_depth(match::synth::render_depth(world, goal_pose, mount, k), k, mount, gp);
  const auto cur = match::grid_from_depth(match::synth::render_depth(world, cur_pose, mount, k), k, mount, gp);
  const Pose2 truth = cur_pose.inverse() * goal_pose;
  for (bool brute : {false, true}) {
    match::GridMatchParams mp;
    mp.brute_force = brute;
    const match::GridMatcher matcher(goal, mp);
    Expected<match::GridMatch> m;
    const double ms = median_ms(brute ? 1 : repeat, [&] { m = matcher.match(cur); });
    if (!m) throw Error("grid bench: " + m.error().what);
    const Pose2& p = m->goal_in_current;
    rows.push_back({brute ? "grid correlation, brute force" : "grid correlation, branch and bound",
                    fmt::format("{}x{} grid, {} points", goal.geo.nx, goal.geo.ny, m->points), ms,
                    m->evaluations + m->rival_evaluations,
                    fmt::format("error {:.1f} cm, {:.2f} deg; +-30 deg, +-1.5 m", 100 * std::hypot(p.x - truth.x, p.y - truth.y),
                                rad2deg(std::abs(wrap_angle(p.theta - truth.theta))))});
  }
  return rows;
}

// Success rates over seeded random transforms (issue 5's figure: rotation error below 1 degree and
// translation error below 2% of the scene size), per pathway and condition.
struct SweepRow {
  std::string pathway, condition;
  int trials = 0, ok_a = 0, ok_b = 0;  // lines: SME, SME + PMHT; grid: matcher, (exact == brute force)
  double med_rot_deg = 0, med_trans = 0;  // of the second (lines) / the matcher (grid)
  std::string unit;
};

std::vector<SweepRow> sweep() {
  std::vector<SweepRow> rows;
  struct Level {
    const char* name;
    match::synth::Corruption c;
  };
  const Level levels[] = {
      {"clean (0.3 px noise)", {.noise_px = 0.3}},
      {"10% clutter, 10% missing", {.missing = 0.1, .clutter = 0.1, .noise_px = 0.5, .broken = 0.05, .shorten = 0.05}},
      {"30% clutter, 20% missing", {.missing = 0.2, .clutter = 0.3, .noise_px = 0.5, .broken = 0.15, .shorten = 0.1}},
      {"50% clutter, 30% missing", {.missing = 0.3, .clutter = 0.5, .noise_px = 1.0, .broken = 0.2, .shorten = 0.1}},
  };
  const Eigen::Vector2d centre(320, 240);
  for (const Level& lv : levels) {
    std::mt19937 rng(99);
    SweepRow r{"lines", lv.name};
    std::vector<double> rot, tr;
    for (int k = 0; k < 100; ++k) {
      const match::LineSet scene = k % 2 ? match::synth::structured_lines(30, 640, 480, rng)
                                         : match::synth::random_lines(30, 640, 480, rng);
      std::uniform_real_distribution<double> ur(-45, 45), ut(-60, 60), ls(std::log(0.8), std::log(1.25));
      const match::Similarity2 truth = match::similarity_about(centre, deg2rad(ur(rng)), std::exp(ls(rng)), ut(rng), ut(rng));
      const auto view = match::synth::make_view(scene, truth, lv.c, rng);
      auto err = [&](const match::Similarity2& e) {
        return std::pair{rad2deg(std::abs(wrap_angle(e.theta - truth.theta))), (e(centre) - truth(centre)).norm()};
      };
      const auto [rs, ts] = err(match::match_sme(scene, view.lines).goal_to_current);
      const auto [rp, tp] = err(match::match_lines(scene, view.lines).goal_to_current);
      ++r.trials;
      r.ok_a += rs < 1.0 && ts < 0.02 * 640;
      r.ok_b += rp < 1.0 && tp < 0.02 * 640;
      rot.push_back(rp), tr.push_back(tp);
    }
    r.med_rot_deg = stats::median(rot), r.med_trans = stats::median(tr), r.unit = "px";
    rows.push_back(r);
  }
  // Grid pathway: rendered rooms, the robot 0.3-1.3 m behind the goal and up to 15 degrees off.
  Intrinsics k;
  k.fx = k.fy = 130, k.cx = 79.5, k.cy = 59.5, k.width = 160, k.height = 120;
  const CameraMount mount{.height = 0.4, .forward = 0.1, .tilt = deg2rad(5.0)};
  match::GridParams gp;
  gp.max_range = 5.0;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> ux(-1.0, 0.0), uy(-0.4, 0.4), ut(-0.25, 0.25), step(-0.5, 0.5);
  SweepRow r{"grid", "6 x 5 m rooms, 100 x 200 cells"};
  std::vector<double> rot, tr;
  for (int i = 0; i < 40; ++i) {
    const match::synth::World w = match::synth::example_room(uint32_t(rng()), 6.0, 5.0);
    const Pose2 g{ux(rng), uy(rng), ut(rng)};
    const Pose2 c{g.x - 0.8 + step(rng), g.y + step(rng), g.theta + 0.6 * ut(rng)};
    const auto goal = match::grid_from_depth(match::synth::render_depth(w, g, mount, k), k, mount, gp);
    const auto cur = match::grid_from_depth(match::synth::render_depth(w, c, mount, k), k, mount, gp);
    match::GridMatchParams mp;
    const auto m = match::GridMatcher(goal, mp).match(cur);
    if (!m) continue;
    const Pose2 truth = c.inverse() * g;
    const double et = std::hypot(m->goal_in_current.x - truth.x, m->goal_in_current.y - truth.y);
    const double er = rad2deg(std::abs(wrap_angle(m->goal_in_current.theta - truth.theta)));
    ++r.trials;
    r.ok_a += et < 0.02 * gp.max_range && er < 1.0;
    if (i < 10) {  // brute force on the first ten: the same lattice optimum?
      mp.brute_force = true;
      const auto b = match::GridMatcher(goal, mp).match(cur);
      r.ok_b += b && b->raw_score == m->raw_score && b->rotation_index == m->rotation_index &&
                b->tx_cells == m->tx_cells && b->ty_cells == m->ty_cells;
    }
    rot.push_back(er), tr.push_back(100 * et);
  }
  r.med_rot_deg = stats::median(rot), r.med_trans = stats::median(tr), r.unit = "cm";
  rows.push_back(r);
  return rows;
}

template <class F>
double median_ms(int repeat, F&& f) {
  std::vector<double> t;
  f();  // warm-up (first-touch allocation, JIT)
  for (int k = 0; k < repeat; ++k) {
    const int64_t t0 = monotonic_ns();
    f();
    t.push_back(double(monotonic_ns() - t0) * 1e-6);
  }
  return stats::median(t);
}

Runner setup(CLI::App& cmd) {
  auto o = std::make_shared<Options>();
  cmd.add_option("--data", o->data, "Shared data folder (default $MRNAV_DATA, then ../shared/data)");
  cmd.add_option("--repeat", o->repeat, "Timed runs per image and detector (median reported)")
      ->check(CLI::Range(1, 1000))->capture_default_str();
  cmd.add_flag("--no-gpu", o->no_gpu, "Skip the GPU detector (CPU fallback and LSD only)");
  cmd.add_flag("--sweep", o->sweep, "Also run the match sweep (success rates over seeded transforms)");
  cmd.add_flag("--json", o->json, "Print one JSON object");
  return [o] {
    const fs::path data = o->data.empty() ? default_data_dir() : fs::path(o->data);
    const fs::path york = data / "lines/york-urban";
    if (!fs::is_directory(york)) throw InputError(fmt::format("{}: no York Urban folder (use --data)", york.string()));
    std::vector<fs::path> dirs;
    for (const auto& e : fs::directory_iterator(york))
      if (fs::exists(e.path() / "image.jpg") && fs::exists(e.path() / "lines.csv")) dirs.push_back(e.path());
    std::sort(dirs.begin(), dirs.end());
    if (dirs.empty()) throw InputError(fmt::format("{}: no <image>/image.jpg with lines.csv", york.string()));

    const match::FlfParams params;
    std::unique_ptr<gpu::Context> ctx;
    std::unique_ptr<match::FlfDetector> flf;
    if (!o->no_gpu) {
      ctx = std::make_unique<gpu::Context>(gpu::ContextOptions{.quiet = true});
      flf = std::make_unique<match::FlfDetector>(*ctx, params, 1024, 1024);
    }
    match::LsdDetector lsd;
    std::vector<Row> rows;
    for (const auto& dir : dirs) {
      const ImageU8 img = io::read_gray(dir / "image.jpg");
      const match::LineSet truth = match::read_line_csv(dir / "lines.csv");
      const std::string name = dir.filename().string();
      match::LineSet lines;
      if (flf) {
        Row r{name, fmt::format("FLF ({})", ctx->device_type() == "cpu" ? "lavapipe" : "GPU")};
        std::string err;
        r.ms = median_ms(o->repeat, [&] {
          if (auto res = flf->detect(img, lines); !res) err = res.error().what;
        });
        if (!err.empty()) throw Error("FLF detector: " + err);
        r.lines = lines.size(), r.recall = match::recall(truth, lines);
        rows.push_back(r);
      }
      {
        Row r{name, "FLF (CPU reference)"};
        r.ms = median_ms(std::max(1, o->repeat / 5), [&] { lines = match::detect_lines_cpu(img, params); });
        r.lines = lines.size(), r.recall = match::recall(truth, lines);
        rows.push_back(r);
      }
      {
        Row r{name, "LSD (OpenCV 4.6)"};
        r.ms = median_ms(o->repeat, [&] { lines = lsd.detect(img); });
        r.lines = lines.size(), r.recall = match::recall(truth, lines);
        rows.push_back(r);
      }
    }
    const auto matchers = bench_matchers(o->repeat);
    const auto sweep_rows = o->sweep ? sweep() : std::vector<SweepRow>{};

    if (o->json) {
      nlohmann::json j;
      j["device"] = ctx ? ctx->device_name() : "none";
      for (const Row& r : rows)
        j["lines"].push_back({{"image", r.image}, {"detector", r.detector}, {"lines", r.lines},
                              {"found", r.recall.found}, {"labelled", r.recall.total},
                              {"recall", r.recall.rate()}, {"ms", r.ms}});
      for (const auto& m : matchers)
        j["matchers"].push_back({{"matcher", m.name}, {"size", m.size}, {"ms", m.ms}, {"evaluations", m.evaluations},
                                 {"note", m.note}});
      for (const auto& r : sweep_rows)
        j["sweep"].push_back({{"pathway", r.pathway}, {"condition", r.condition}, {"trials", r.trials},
                              {"ok_a", r.ok_a}, {"ok_b", r.ok_b}, {"median_rotation_error_deg", r.med_rot_deg},
                              {"median_translation_error", r.med_trans}, {"unit", r.unit}});
      print_json(j.dump());
      return 0;
    }
    fmt::print("Lines on York Urban (recall: labelled segments covered >= 80% by detections within 2 px and "
               "3 deg; median of {} runs){}\n",
               o->repeat, ctx ? fmt::format("; device {}", ctx->device_name()) : "");
    fmt::print("{:<10} {:<22} {:>6} {:>12} {:>8} {:>10}\n", "image", "detector", "lines", "found", "recall", "ms/image");
    for (const Row& r : rows)
      fmt::print("{:<10} {:<22} {:>6} {:>6}/{:<5} {:>8.3f} {:>10.2f}\n", r.image, r.detector, r.lines, r.recall.found,
                 r.recall.total, r.recall.rate(), r.ms);
    fmt::print("\nMatchers (one thread, median of {} runs)\n", o->repeat);
    fmt::print("{:<34} {:<22} {:>9} {:>12}  {}\n", "matcher", "input", "ms", "evaluations", "");
    for (const auto& m : matchers)
      fmt::print("{:<34} {:<22} {:>9.3f} {:>12}  {}\n", m.name, m.size, m.ms, m.evaluations, m.note);
    if (!sweep_rows.empty()) {
      fmt::print("\nMatch sweep (success: rotation error < 1 deg and translation error < 2% of the scene; seeded)\n");
      fmt::print("{:<7} {:<32} {:>7} {:>16} {:>18} {:>14} {:>12}\n", "pathway", "condition", "trials", "SME / matcher",
                 "SME+PMHT / exact", "med rot deg", "med trans");
      for (const auto& r : sweep_rows)
        fmt::print("{:<7} {:<32} {:>7} {:>16} {:>18} {:>14.3f} {:>9.2f} {}\n", r.pathway, r.condition, r.trials,
                   fmt::format("{}/{}", r.ok_a, r.trials),
                   r.pathway == "grid" ? fmt::format("{}/10 == brute", r.ok_b) : fmt::format("{}/{}", r.ok_b, r.trials),
                   r.med_rot_deg, r.med_trans, r.unit);
    }
    return 0;
  };
}

Register reg("bench", "lines", "Fast Line Finder vs OpenCV LSD on York Urban; matcher timings", setup);

}  // namespace
}  // namespace mrnav::cli
