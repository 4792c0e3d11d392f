// mrnav sim bench --rooms A-B: every generated room x start x pathway as its own `mrnav sim run` process
// (J side by side), then per pathway the success rate, errors, time to goal, collisions and the failures
// grouped by cause with the rooms of each group (docs/rooms.md).
#include "sim_bench.hpp"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <regex>
#include <sstream>
#include <thread>
#include <vector>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/core/stats.hpp"
#include "mrnav/harness/mission.hpp"
#include "mrnav/pathways/pathways.hpp"
#include "mrnav/sim/generator.hpp"
#include "mrnav/sim/scenario.hpp"

namespace mrnav::cli {
namespace fs = std::filesystem;

namespace {

// Starts beyond a room's own: up to this far from it, and this far off its heading, drawn from the room
// seed (harness::sweep_starts), so that every run of the benchmark uses the same ones.
constexpr double kStartRadiusM = 0.5;
constexpr double kStartHeadingDeg = 15.0;

struct Mission {
  uint64_t room = 0;
  int start = 1;  // 1-based
  Pose2 pose;
  std::string pathway;
  bool changed = false;
  bool noisy = false;  // the room has camera or odometry errors
  fs::path scenario;
  // Filled by the run.
  nlohmann::json result;
  std::string error;  // the process gave no result: its last line of standard error
};

std::pair<uint64_t, uint64_t> parse_rooms(const std::string& text) {
  std::smatch m;
  if (!std::regex_match(text, m, std::regex(R"((\d{1,15})(?:-(\d{1,15}))?)")))
    throw InputError(fmt::format("--rooms '{}': expected A-B or A (room seeds)", text));
  const uint64_t a = std::stoull(m[1]), b = m[2].matched ? std::stoull(m[2]) : a;
  if (b < a || b - a >= 100000) throw InputError(fmt::format("--rooms '{}': expected A <= B, at most 100000 rooms", text));
  return {a, b};
}

std::string shell_quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::string last_line(const fs::path& p) {
  std::ifstream in(p);
  std::string line, last;
  while (std::getline(in, line))
    if (!line.empty()) last = line;
  return last;
}

// The failure's cause without its numbers, so that runs failing the same way fall in one group.
std::string cause_of(const Mission& m) {
  const auto without_numbers = [](const std::string& text) {
    return std::regex_replace(text, std::regex(R"([-+]?[0-9]*\.?[0-9]+)"), "#");
  };
  if (!m.error.empty()) {
    // "exit N: mrnav: what went wrong": the run's own message names the cause.
    const std::string why = std::regex_replace(m.error, std::regex(R"(^exit -?[0-9]+: (mrnav: )?)"), "");
    return "run failed: " + without_numbers(why);
  }
  const std::string stopped = m.result.value("stopped", std::string());
  static const std::pair<const char*, const char*> known[] = {
      {"collided", "collided"},
      {"no confident match", "no confident match of the goal"},
      {"no progress", "no progress"},
      {"timed out", "timed out"},
      {"blocked", "blocked by an obstacle"},
      {"stopped ", "stopped outside the tolerance"},
      {"no outcome", "no outcome in the time limit"},
  };
  for (const auto& [prefix, name] : known)
    if (stopped.rfind(prefix, 0) == 0) return name;
  return without_numbers(stopped);
}

std::string rerun_hint(const RoomBenchArgs& a, const Mission& m) {
  std::string s = fmt::format("mrnav sim generate --seed {} --style {} -o room-{}.toml && mrnav sim run --scenario "
                              "room-{}.toml --pathway {}",
                              m.room, a.style, m.room, m.room, m.pathway);
  if (m.start > 1) s += fmt::format(" --start {:.4f},{:.4f},{:.4f}", m.pose.x, m.pose.y, rad2deg(m.pose.theta));
  if (!a.size.empty()) s += " --size " + a.size;
  if (m.changed) s += fmt::format(" --changed-room {}", m.room);
  return s;
}

void run_one(const std::string& exe, const RoomBenchArgs& a, const fs::path& dir, size_t index, Mission& m) {
  const fs::path out = dir / fmt::format("run-{}.json", index), err = dir / fmt::format("run-{}.log", index);
  std::string cmd = fmt::format("{} sim run --scenario {} --pathway {} --start {:.6f},{:.6f},{:.6f} --json", shell_quote(exe),
                                shell_quote(m.scenario.string()), m.pathway, m.pose.x, m.pose.y, rad2deg(m.pose.theta));
  if (!a.size.empty()) cmd += " --size " + shell_quote(a.size);
  if (!a.config.empty()) cmd += " --config " + shell_quote(a.config);
  if (m.changed) cmd += fmt::format(" --changed-room {}", m.room);
  cmd += fmt::format(" >{} 2>{}", shell_quote(out.string()), shell_quote(err.string()));
  const int status = std::system(cmd.c_str());
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  const std::string line = last_line(out);
  if ((code == 0 || code == 1) && !line.empty()) {
    try {
      m.result = nlohmann::json::parse(line);
      return;
    } catch (const std::exception&) {
    }
  }
  const std::string why = last_line(err);
  m.error = fmt::format("exit {}: {}", code, why.empty() ? "(nothing on standard error)" : why);
}

double pct(const std::vector<double>& v, double p) { return v.empty() ? 0.0 : stats::percentile(v, p); }

}  // namespace

void add_room_bench_options(CLI::App& cmd, RoomBenchArgs& a) {
  cmd.add_option("--rooms", a.rooms, "Generated-room benchmark over room seeds A-B (docs/rooms.md: 1-199 development, "
                                     "1000-1099 held out); without it: the renderer-cost bench");
  cmd.add_option("--starts", a.starts, "--rooms: starts per room (the room's own, then jittered from the room seed)")
      ->capture_default_str();
  cmd.add_option("--pathway", a.pathway, "--rooms: flow-grid, depth-grid, lines or all")->capture_default_str();
  cmd.add_option("--jobs", a.jobs, "--rooms: missions side by side")->capture_default_str();
  cmd.add_option("--size", a.size, "--rooms: working image size WxH of every mission (sim run --size)");
  cmd.add_option("--config", a.config, "--rooms: mrnavd configuration of every mission (sim run --config)");
  cmd.add_option("--style", a.style, "--rooms: office, corridor, hall or any")->capture_default_str();
  cmd.add_option("--dir", a.dir, "--rooms: keep the room files and every run's output here (default: a temporary "
                                 "folder, removed at the end)");
  cmd.add_flag("--changed", a.changed, "--rooms: also run every mission in the changed room (sim run --changed-room)");
}

int run_room_bench(const RoomBenchArgs& a) {
  const auto [first, last] = parse_rooms(a.rooms);
  if (a.starts < 1 || a.starts > 100) throw InputError(fmt::format("--starts {}: expected 1 to 100", a.starts));
  if (a.jobs < 1 || a.jobs > 64) throw InputError(fmt::format("--jobs {}: expected 1 to 64", a.jobs));
  std::vector<std::string> pathways;
  if (a.pathway == "all") pathways = pathways::kPathways;
  else pathways::check_pathway(a.pathway), pathways = {a.pathway};
  const sim::RoomStyle style = sim::room_style(a.style);
  const std::string exe = fs::read_symlink("/proc/self/exe").string();

  const bool keep = !a.dir.empty();
  const fs::path dir = keep ? fs::path(a.dir) : fs::temp_directory_path() / fmt::format("mrnav-bench-{}", ::getpid());
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw InputError(fmt::format("--dir {}: {}", dir.string(), ec.message()));

  std::vector<Mission> missions;
  for (uint64_t room = first; room <= last; ++room) {
    const fs::path file = dir / fmt::format("room-{}.toml", room);
    const std::string text = sim::generate_room(room, style);
    io::write_file_atomic(file, text.data(), text.size());
    const sim::Scenario s = sim::load_scenario(file);
    std::vector<Pose2> starts{s.robot.start};
    if (a.starts > 1) {
      const auto more = harness::sweep_starts(s, a.starts - 1, kStartRadiusM, kStartHeadingDeg, room);
      starts.insert(starts.end(), more.begin(), more.end());
    }
    const bool noisy = s.noise.image_sigma > 0 || s.noise.vignetting > 0 || s.noise.brightness > 0 ||
                       s.robot.odometry_noise > 0 || s.robot.slip > 0;
    for (const bool changed : {false, true}) {
      if (changed && !a.changed) continue;
      for (const std::string& p : pathways)
        for (size_t k = 0; k < starts.size(); ++k)
          missions.push_back({room, int(k) + 1, starts[k], p, changed, noisy, file, {}, {}});
    }
  }

  std::atomic<size_t> next{0};
  std::mutex print;
  auto worker = [&] {
    for (size_t i = next++; i < missions.size(); i = next++) {
      Mission& m = missions[i];
      run_one(exe, a, dir, i, m);
      if (a.json) continue;
      std::lock_guard lock(print);
      const std::string what = m.error.empty()
                                   ? (m.result.value("reached", false)
                                          ? fmt::format("reached, {:.3f} m, {:.1f} deg, {:.1f} s",
                                                        m.result.value("position_error_m", 0.0),
                                                        m.result.value("heading_error_deg", 0.0),
                                                        m.result.value("sim_time_s", 0.0))
                                          : m.result.value("stopped", std::string()))
                                   : m.error;
      fmt::print("[{}/{}] room {} start {} {}{}: {}\n", i + 1, missions.size(), m.room, m.start, m.pathway,
                 m.changed ? " (changed room)" : "", what);
      std::fflush(stdout);
    }
  };
  std::vector<std::thread> threads;
  for (int j = 0; j < a.jobs; ++j) threads.emplace_back(worker);
  for (auto& t : threads) t.join();

  nlohmann::json report{{"rooms", a.rooms}, {"starts", a.starts}, {"style", a.style}, {"size", a.size}, {"results", nlohmann::json::array()}};
  if (!a.json)
    fmt::print("\nrooms {} ({}), {} start{} each{}\n", a.rooms, a.style, a.starts, a.starts > 1 ? "s" : "",
               a.size.empty() ? "" : ", size " + a.size);
  for (const bool changed : {false, true}) {
    if (changed && !a.changed) continue;
    for (const std::string& p : pathways) {
      std::vector<const Mission*> ms;
      for (const Mission& m : missions)
        if (m.pathway == p && m.changed == changed) ms.push_back(&m);
      int reached = 0, collided = 0, noisy = 0, noisy_reached = 0;
      std::vector<double> pos, head, time;
      std::map<std::string, std::vector<const Mission*>> failures;
      for (const Mission* m : ms) {
        const bool ok = m->error.empty() && m->result.value("reached", false);
        reached += ok;
        noisy += m->noisy, noisy_reached += m->noisy && ok;
        if (m->error.empty()) {
          pos.push_back(m->result.value("position_error_m", 0.0));
          head.push_back(m->result.value("heading_error_deg", 0.0));
          if (m->result.value("collisions", 0) > 0) ++collided;
          if (ok) time.push_back(m->result.value("sim_time_s", 0.0));
        }
        if (!ok) failures[cause_of(*m)].push_back(m);
      }
      const int n = int(ms.size()), clean = n - noisy, clean_reached = reached - noisy_reached;
      const std::string name = changed ? p + " (changed room)" : p;
      nlohmann::json jp{{"pathway", p},
                        {"changed_room", changed},
                        {"missions", n},
                        {"reached", reached},
                        {"success_rate", n ? double(reached) / n : 0.0},
                        {"noisy_missions", noisy},
                        {"noisy_reached", noisy_reached},
                        {"noise_free_missions", clean},
                        {"noise_free_reached", clean_reached},
                        {"median_position_error_m", pct(pos, 50)},
                        {"p90_position_error_m", pct(pos, 90)},
                        {"median_heading_error_deg", pct(head, 50)},
                        {"p90_heading_error_deg", pct(head, 90)},
                        {"median_time_to_goal_s", pct(time, 50)},
                        {"missions_with_collisions", collided},
                        {"failures", nlohmann::json::array()}};
      if (!a.json) {
        fmt::print("{}: {} of {} reached ({:.1f}%); noisy rooms {} of {}, noise-free {} of {}\n", name, reached, n,
                   n ? 100.0 * reached / n : 0.0, noisy_reached, noisy, clean_reached, clean);
        fmt::print("  position error median {:.3f} m, p90 {:.3f} m; heading error median {:.1f} deg, p90 {:.1f} deg; "
                   "time to goal median {:.1f} s; missions with collisions {}\n",
                   pct(pos, 50), pct(pos, 90), pct(head, 50), pct(head, 90), pct(time, 50), collided);
      }
      for (const auto& [cause, group] : failures) {
        nlohmann::json jg{{"cause", cause}, {"missions", nlohmann::json::array()}};
        std::string rooms;
        for (const Mission* m : group) {
          jg["missions"].push_back({{"room", m->room},
                                    {"start", m->start},
                                    {"stopped", m->error.empty() ? m->result.value("stopped", std::string()) : m->error},
                                    {"rerun", rerun_hint(a, *m)}});
          rooms += fmt::format("{}{}", rooms.empty() ? "" : " ", m->room) + (a.starts > 1 ? fmt::format("/{}", m->start) : "");
        }
        if (!a.json) fmt::print("  failed ({}) x{}: rooms {}\n    rerun the first: {}\n", cause, group.size(), rooms,
                                rerun_hint(a, *group.front()));
        jp["failures"].push_back(std::move(jg));
      }
      report["results"].push_back(std::move(jp));
    }
  }
  if (a.json) print_json(report.dump());
  if (!keep) fs::remove_all(dir, ec);
  return kExitOk;
}

}  // namespace mrnav::cli
