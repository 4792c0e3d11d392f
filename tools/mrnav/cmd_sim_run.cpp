// mrnav sim run | sweep: the closed-loop mission in simulation (harness/mission.hpp), one start or many.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <regex>
#include <vector>

#include <fmt/core.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "command.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/stats.hpp"
#include "mrnav/pipeline/config.hpp"
#include "mrnav/harness/mission.hpp"
#include "mrnav/pathways/pathways.hpp"
#include "mrnav/sim/scenario.hpp"

namespace mrnav::cli {
namespace {

// Options shared by run and sweep.
struct MissionArgs {
  std::string scenario, pathway = "depth-grid", config, size, goal, advice, record_goal, plot;
  double fps = 10.0, latency = 0.1;
  int64_t changed_room = -1;  // none
  bool json = false;
};

void add_mission_options(CLI::App& cmd, MissionArgs& a) {
  cmd.add_option("--scenario", a.scenario, "Scenario file (config/scenarios/*.toml)")->required();
  cmd.add_option("--pathway", a.pathway,
                 "flow-grid (optic-flow depth -> grid), depth-grid (Kinect-style depth -> grid) or lines (FLF -> "
                 "SME/PMHT); the demo runs flow-grid")
      ->capture_default_str();
  cmd.add_option("--config", a.config, "mrnavd configuration (controller, matcher, representation, robot limits); "
                                       "default: the built-in defaults, as config/mrnavd.toml documents them");
  cmd.add_option("--size", a.size, "Working image size WxH (default: the config's pipeline size, 320x240)");
  cmd.add_option("--fps", a.fps, "Perception rate, frames per simulated second")->capture_default_str();
  cmd.add_option("--latency", a.latency, "Pipeline latency, capture to command, simulated seconds")->capture_default_str();
  auto* goal = cmd.add_option("--goal", a.goal, "Goal file (recorded goal or advice); default: recorded at the scenario's goal");
  cmd.add_option("--advice", a.advice, "Advice goal: a sketch or landmark file (docs/advice.md)")->excludes(goal);
  cmd.add_option("--record-goal", a.record_goal, "Save the goal the mission uses to this file (goal.json + files beside it)");
  cmd.add_option("--changed-room", a.changed_room, "Change the room between the goal's recording and the drive (lamp "
                                                   "moved and dimmed, ambient light, one object moved or removed; "
                                                   "sim/generator.hpp), drawn from this seed");
  cmd.add_flag("--json", a.json, "Print one JSON object");
}

struct Prepared {
  sim::Scenario scenario;
  pipeline::DaemonConfig config;
  harness::MissionOptions options;
};

Prepared prepare(const MissionArgs& a) {
  Prepared p;
  pathways::check_pathway(a.pathway);
  p.scenario = sim::load_scenario(a.scenario);
  pipeline::DaemonConfig base = a.config.empty() ? pipeline::parse_config("", "built-in defaults") : pipeline::load_config(a.config);
  int w = 0, h = 0;
  if (!a.size.empty()) {
    std::smatch m;
    if (!std::regex_match(a.size, m, std::regex(R"((\d{1,5})x(\d{1,5}))")))
      throw InputError(fmt::format("--size '{}': expected WxH, e.g. 320x240", a.size));
    w = std::stoi(m[1]), h = std::stoi(m[2]);
    if (w < 16 || h < 16 || w > 4096 || h > 4096) throw InputError(fmt::format("--size '{}': width and height must be 16 to 4096", a.size));
  }
  p.config = harness::mission_config(std::move(base), p.scenario, w, h);
  if (!(a.fps > 0 && a.fps <= 1000)) throw InputError(fmt::format("--fps {}: expected (0, 1000]", a.fps));
  if (!(a.latency >= 0 && a.latency <= 5)) throw InputError(fmt::format("--latency {}: expected [0, 5] s", a.latency));
  p.options.pathway = a.pathway;
  p.options.fps = a.fps;
  p.options.latency_s = a.latency;
  p.options.goal_file = a.advice.empty() ? a.goal : a.advice;
  if (!a.advice.empty() && !nav::load_goal(a.advice).advice)
    throw InputError(fmt::format("--advice {}: not a sketch or landmark file (\"format\": \"mrnav-sketch\" or "
                                 "\"mrnav-landmarks\"; use --goal for other goals)", a.advice));
  p.options.record_goal = a.record_goal;
  if (a.changed_room >= 0) p.options.change_seed = uint64_t(a.changed_room);
  else if (a.changed_room != -1) throw InputError(fmt::format("--changed-room {}: expected a seed >= 0", a.changed_room));
  return p;
}

nlohmann::json result_json(const harness::MissionResult& r) {
  return {{"reached", r.reached},
          {"stopped", r.stopped},
          {"pathway", r.pathway},
          {"position_error_m", r.position_error_m},
          {"heading_error_deg", r.heading_error_deg},
          {"sim_time_s", r.sim_time_s},
          {"frames", r.frames},
          {"confident_frames", r.confident_frames},
          {"start", {r.start.x, r.start.y, rad2deg(r.start.theta)}},
          {"goal", {r.goal.x, r.goal.y, rad2deg(r.goal.theta)}},
          {"final", {r.final_pose.x, r.final_pose.y, rad2deg(r.final_pose.theta)}},
          {"collisions", r.collisions},
          {"motor_stops", r.motor_stops},
          {"bytes_to_robot", r.bytes_to_robot},
          {"bytes_from_robot", r.bytes_from_robot},
          {"rejected_by_robot", r.rejected_by_robot},
          {"wall_s", r.wall_s},
          {"cpu_ms_per_frame", r.cpu_ms_per_frame}};
}

std::string outcome_line(const harness::MissionResult& r) {
  if (r.reached)
    return fmt::format("goal reached in {:.1f} s: position error {:.2f} m, heading error {:.1f} deg", r.sim_time_s,
                       r.position_error_m, r.heading_error_deg);
  return fmt::format("goal not reached: {} (position error {:.2f} m, heading error {:.1f} deg, {:.1f} s)", r.stopped,
                     r.position_error_m, r.heading_error_deg, r.sim_time_s);
}

// --- mrnav sim run

struct RunArgs : MissionArgs {
  std::string start, dump;
};

std::optional<Pose2> parse_pose(const std::string& text, const char* option) {
  if (text.empty()) return std::nullopt;
  std::smatch m;
  const std::regex num(R"(\s*([-+]?[0-9]*\.?[0-9]+)\s*,\s*([-+]?[0-9]*\.?[0-9]+)\s*,\s*([-+]?[0-9]*\.?[0-9]+)\s*)");
  if (!std::regex_match(text, m, num)) throw InputError(fmt::format("{} '{}': expected x,y,heading_deg", option, text));
  return Pose2{std::stod(m[1]), std::stod(m[2]), deg2rad(std::stod(m[3]))};
}

Runner setup_run(CLI::App& cmd) {
  auto a = std::make_shared<RunArgs>();
  add_mission_options(cmd, *a);
  cmd.add_option("--start", a->start, "Start pose x,y,heading_deg (world; default: the scenario's)");
  cmd.add_option("--plot", a->plot, "Write the floor plan with the path, start, goal and end (PNG)");
  cmd.add_option("--dump", a->dump, "Write frames.csv (every frame: truth, odometry, match, estimate, command) and, "
                                    "every tenth frame, pictures (camera, depth, grid with the goal's, lines)");
  return [a] {
    Prepared p = prepare(*a);
    const Pose2 start = parse_pose(a->start, "--start").value_or(p.scenario.robot.start);
    harness::MissionRunner runner(p.scenario, p.config, p.options);
    const harness::MissionResult r = runner.run(start, a->dump);
    if (!a->plot.empty()) harness::plot_mission(a->plot, p.scenario, r);
    if (a->json) {
      nlohmann::json j = result_json(r);
      j["scenario"] = a->scenario;
      if (!a->plot.empty()) j["plot"] = a->plot;
      print_json(j.dump());
    } else {
      fmt::print("{}\n", outcome_line(r));
    }
    return r.reached ? kExitOk : kExitFailed;
  };
}

Register reg_run("sim", "run", "Closed-loop mission in simulation: the daemon core drives the simulated Pioneer to the goal",
                 setup_run);

// --- mrnav sim sweep

struct SweepArgs : MissionArgs {
  int starts = 20;
  std::vector<int> only;  // 1-based: run only these starts (empty: all)
  std::string dump;
  double radius = 1.0, heading = 30.0;
  uint64_t seed = 1;
};

Runner setup_sweep(CLI::App& cmd) {
  auto a = std::make_shared<SweepArgs>();
  add_mission_options(cmd, *a);
  cmd.add_option("--starts", a->starts, "Number of seeded start poses")->capture_default_str();
  cmd.add_option("--radius", a->radius, "Largest start offset from the scenario's start, m")->capture_default_str();
  cmd.add_option("--heading", a->heading, "Largest start heading offset, deg")->capture_default_str();
  cmd.add_option("--seed", a->seed, "Seed of the start poses")->capture_default_str();
  cmd.add_option("--plot", a->plot, "Write every path on one floor plan (PNG)");
  cmd.add_option("--run", a->only, "Run only the K-th of the starts (1-based; K,L,... for several), exactly as the whole "
                                   "sweep runs them")->delimiter(',');
  cmd.add_option("--dump", a->dump, "With --run: write frames.csv and pictures of each run, as sim run --dump does, "
                                    "to DIR/run-K");
  return [a] {
    if (a->starts < 1 || a->starts > 10000) throw InputError(fmt::format("--starts {}: expected 1 to 10000", a->starts));
    if (!(a->radius >= 0 && a->radius <= 10)) throw InputError(fmt::format("--radius {}: expected [0, 10] m", a->radius));
    if (!(a->heading >= 0 && a->heading <= 180)) throw InputError(fmt::format("--heading {}: expected [0, 180] deg", a->heading));
    for (const int k : a->only)
      if (k < 1 || k > a->starts) throw InputError(fmt::format("--run {}: expected 1 to --starts ({})", k, a->starts));
    if (!a->dump.empty() && a->only.empty()) throw InputError("--dump: needs --run K (the runs whose frames to write)");
    Prepared p = prepare(*a);
    const auto starts = harness::sweep_starts(p.scenario, a->starts, a->radius, a->heading, a->seed);
    if (int(starts.size()) < a->starts)
      throw InputError(fmt::format("--starts {}: only {} collision-free starts found within {} m", a->starts,
                                   starts.size(), a->radius));
    std::vector<int> numbers = a->only;  // 1-based, in the order given
    if (numbers.empty())
      for (int k = 1; k <= a->starts; ++k) numbers.push_back(k);
    harness::MissionRunner runner(p.scenario, p.config, p.options);
    std::vector<harness::MissionResult> runs;
    nlohmann::json jruns = nlohmann::json::array();
    for (const int k : numbers) {
      const std::filesystem::path dump = a->dump.empty() ? std::filesystem::path() : std::filesystem::path(a->dump) / fmt::format("run-{}", k);
      runs.push_back(runner.run(starts[size_t(k - 1)], dump));
      const auto& r = runs.back();
      if (!a->json)
        fmt::print("run {:2d} start ({:5.2f}, {:5.2f}, {:5.1f} deg): {}\n", k, r.start.x, r.start.y,
                   rad2deg(r.start.theta), outcome_line(r));
      std::fflush(stdout);
      nlohmann::json jr = result_json(r);
      jr["run"] = k;
      jruns.push_back(std::move(jr));
    }
    std::vector<double> pos, head, time;
    int reached = 0;
    for (const auto& r : runs) {
      pos.push_back(r.position_error_m), head.push_back(r.heading_error_deg);
      if (r.reached) ++reached, time.push_back(r.sim_time_s);
    }
    const double rate = double(reached) / double(runs.size());
    const double med_pos = stats::median(pos), med_head = stats::median(head);
    const double p90_pos = stats::percentile(pos, 90), max_pos = *std::max_element(pos.begin(), pos.end());
    if (!a->plot.empty()) harness::plot_sweep(a->plot, p.scenario, runs);
    if (a->json) {
      nlohmann::json j{{"scenario", a->scenario},
                       {"pathway", a->pathway},
                       {"runs", runs.size()},
                       {"reached", reached},
                       {"success_rate", rate},
                       {"median_position_error_m", med_pos},
                       {"p90_position_error_m", p90_pos},
                       {"max_position_error_m", max_pos},
                       {"median_heading_error_deg", med_head},
                       {"median_time_s", time.empty() ? 0.0 : stats::median(time)},
                       {"details", jruns}};
      print_json(j.dump());
    } else {
      fmt::print("{}: {} of {} reached ({:.0f}%); position error median {:.3f} m, p90 {:.3f} m, max {:.3f} m; heading "
                 "error median {:.1f} deg; time to goal median {:.1f} s\n",
                 a->pathway, reached, runs.size(), 100.0 * rate, med_pos, p90_pos, max_pos, med_head,
                 time.empty() ? 0.0 : stats::median(time));
      for (size_t i = 0; i < runs.size(); ++i)
        if (!runs[i].reached)
          fmt::print("  failed: run {} from ({:.2f}, {:.2f}, {:.1f} deg), ended at ({:.2f}, {:.2f}, {:.1f} deg): {}\n", numbers[i],
                     runs[i].start.x, runs[i].start.y, rad2deg(runs[i].start.theta), runs[i].final_pose.x,
                     runs[i].final_pose.y, rad2deg(runs[i].final_pose.theta), runs[i].stopped);
    }
    return kExitOk;
  };
}

Register reg_sweep("sim", "sweep", "Missions from N seeded start poses around the scenario's start: success rate and errors",
                   setup_sweep);

}  // namespace
}  // namespace mrnav::cli
