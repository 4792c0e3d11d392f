// mrnav sim advice: a sketch of a scenario as a person would draw it (nav::sketch_scenario), written as
// a sketch file; with --bench, missions to goals given by such sketches over a range of seeds, and the
// success rate per pathway (docs/advice.md).
#include <filesystem>
#include <memory>
#include <regex>
#include <vector>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/core/stats.hpp"
#include "mrnav/pipeline/config.hpp"
#include "mrnav/gpu/context.hpp"
#include "mrnav/match/advice.hpp"
#include "mrnav/nav/goal.hpp"
#include "mrnav/harness/mission.hpp"
#include "mrnav/pathways/pathways.hpp"
#include "mrnav/sim/scenario.hpp"

namespace mrnav::cli {
namespace {

namespace fs = std::filesystem;

struct AdviceArgs {
  std::vector<std::string> scenarios;
  std::string out, seeds = "1", size, pathways = "depth-grid";
  nav::SketchNoise noise;
  bool bench = false, json = false;
};

// "3" or "1-20".
std::pair<uint64_t, uint64_t> parse_seeds(const std::string& text) {
  std::smatch m;
  if (std::regex_match(text, m, std::regex(R"((\d{1,9}))"))) return {std::stoull(m[1]), std::stoull(m[1])};
  if (std::regex_match(text, m, std::regex(R"((\d{1,9})-(\d{1,9}))")) && std::stoull(m[1]) <= std::stoull(m[2]))
    return {std::stoull(m[1]), std::stoull(m[2])};
  throw InputError(fmt::format("--seeds '{}': expected N or A-B with A <= B", text));
}

void write_advice(const fs::path& path, const match::Advice& a) {
  const std::string text = match::advice_to_json(a).dump(1) + "\n";
  io::write_file_atomic(path, text.data(), text.size());
}

Runner setup(CLI::App& cmd) {
  auto a = std::make_shared<AdviceArgs>();
  cmd.add_option("--scenario", a->scenarios, "Scenario file(s) (config/scenarios/*.toml); several with --bench")->required();
  cmd.add_option("--seed,--seeds", a->seeds, "Sketch seed N, or a range A-B (--bench)")->capture_default_str();
  cmd.add_option("-o,--out", a->out, "Write the sketch here (one seed), or with --bench each seed's to DIR/SCENARIO-SEED.json");
  cmd.add_option("--jitter", a->noise.jitter_m, "Largest displacement of a drawn object, m")->capture_default_str();
  cmd.add_option("--round", a->noise.round_m, "Sizes rounded to this, m")->capture_default_str();
  cmd.add_option("--leave-out", a->noise.leave_out, "Share of the objects left out")->capture_default_str();
  cmd.add_option("--scale-error", a->noise.scale_error, "Largest relative error of the drawing's scale")->capture_default_str();
  cmd.add_flag("--bench", a->bench, "Run a mission from each scenario's start to each seed's sketch, per pathway");
  cmd.add_option("--pathway", a->pathways, "With --bench: pathways, comma-separated (depth-grid,flow-grid,lines)")->capture_default_str();
  cmd.add_option("--size", a->size, "With --bench: working image size WxH (default 320x240)");
  cmd.add_flag("--json", a->json, "With --bench: print one JSON object");
  return [a] {
    const auto& n = a->noise;
    if (!(n.jitter_m >= 0 && n.jitter_m <= 2)) throw InputError(fmt::format("--jitter {}: expected [0, 2] m", n.jitter_m));
    if (!(n.round_m >= 0.01 && n.round_m <= 1)) throw InputError(fmt::format("--round {}: expected [0.01, 1] m", n.round_m));
    if (!(n.leave_out >= 0 && n.leave_out <= 0.9)) throw InputError(fmt::format("--leave-out {}: expected [0, 0.9]", n.leave_out));
    if (!(n.scale_error >= 0 && n.scale_error <= 0.5)) throw InputError(fmt::format("--scale-error {}: expected [0, 0.5]", n.scale_error));
    const auto [first, last] = parse_seeds(a->seeds);
    if (!a->bench) {
      if (a->scenarios.size() != 1 || first != last) throw InputError("without --bench: one --scenario and one --seed");
      if (a->out.empty()) throw InputError("-o FILE: where to write the sketch");
      const sim::Scenario s = sim::load_scenario(a->scenarios[0]);
      write_advice(a->out, nav::sketch_scenario(s, first, n));
      return kExitOk;
    }
    std::vector<std::string> pathways;
    for (size_t p = 0; p <= a->pathways.size();) {
      const size_t q = std::min(a->pathways.find(',', p), a->pathways.size());
      pathways.push_back(a->pathways.substr(p, q - p));
      pathways::check_pathway(pathways.back());
      p = q + 1;
    }
    int w = 0, h = 0;
    if (!a->size.empty()) {
      std::smatch m;
      if (!std::regex_match(a->size, m, std::regex(R"((\d{2,4})x(\d{2,4}))")))
        throw InputError(fmt::format("--size '{}': expected WxH, e.g. 320x240", a->size));
      w = std::stoi(m[1]), h = std::stoi(m[2]);
    }
    const fs::path dir = a->out.empty() ? fs::temp_directory_path() / fmt::format("mrnav-advice-{}", ::getpid()) : fs::path(a->out);
    fs::create_directories(dir);
    const pipeline::DaemonConfig base = pipeline::parse_config("", "built-in defaults");
    gpu::ContextOptions o;
    o.device_name = base.gpu.device;
    gpu::Context ctx(o);
    nlohmann::json rows = nlohmann::json::array();
    for (const std::string& pathway : pathways) {
      int reached = 0, runs = 0;
      std::vector<double> pos;
      for (const std::string& file : a->scenarios) {
        const sim::Scenario s = sim::load_scenario(file);
        const pipeline::DaemonConfig c = harness::mission_config(base, s, w, h);
        for (uint64_t seed = first; seed <= last; ++seed) {
          const fs::path advice = dir / fmt::format("{}-{}.json", fs::path(file).stem().string(), seed);
          write_advice(advice, nav::sketch_scenario(s, seed, n));
          harness::MissionOptions mo;
          mo.pathway = pathway;
          mo.goal_file = advice;
          harness::MissionRunner runner(s, c, mo, &ctx);
          const harness::MissionResult r = runner.run(s.robot.start);
          ++runs, reached += r.reached;
          pos.push_back(r.position_error_m);
          if (!a->json)
            fmt::print("{} {} seed {}: {} (position error {:.3f} m, heading error {:.1f} deg){}\n", pathway,
                       fs::path(file).stem().string(), seed, r.reached ? "reached" : "not reached", r.position_error_m,
                       r.heading_error_deg, r.reached ? "" : ": " + r.stopped);
          std::fflush(stdout);
        }
      }
      const double rate = double(reached) / double(runs);
      if (!a->json)
        fmt::print("{}: {} of {} reached ({:.0f}%), position error median {:.3f} m\n", pathway, reached, runs, 100 * rate,
                   stats::median(pos));
      rows.push_back({{"pathway", pathway}, {"runs", runs}, {"reached", reached}, {"success_rate", rate},
                      {"median_position_error_m", stats::median(pos)}});
    }
    if (a->json) print_json(nlohmann::json{{"seeds", a->seeds}, {"rows", rows}}.dump());
    return kExitOk;
  };
}

Register reg("sim", "advice", "A scenario sketched as a person would (jittered, rounded, incomplete, off scale); "
                              "--bench: missions to such sketches", setup);

}  // namespace
}  // namespace mrnav::cli
