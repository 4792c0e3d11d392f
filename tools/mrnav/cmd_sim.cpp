// mrnav sim render | pioneer | bench: rendered sequences with exact ground truth on disk, the simulated
// Pioneer on a pty, and the renderer's cost.
#include <pthread.h>
#include <signal.h>

#include <algorithm>
#include <cstdio>
#include <memory>
#include <regex>

#include <fmt/core.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "command.hpp"
#include "sim_bench.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/stats.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/sim/renderer.hpp"
#include "mrnav/sim/scenario.hpp"
#include "mrnav/sim/scene.hpp"
#include "mrnav/sim/sequence.hpp"
#include "mrnav/sim/pioneer_pty.hpp"

namespace mrnav::cli {
namespace {

struct RenderArgs {
  std::string scenario, trajectory = "straight", size, out;
  int frames = 60;
  int threads = 2;
  double speed = 0.5, turn_rate_deg = 15.0;
  bool no_flow_pictures = false, json = false;
};

Runner setup_render(CLI::App& cmd) {
  auto a = std::make_shared<RenderArgs>();
  cmd.add_option("--scenario", a->scenario, "Scenario file (config/scenarios/*.toml)")->required();
  cmd.add_option("--frames", a->frames, "Number of frames")->capture_default_str();
  cmd.add_option("--trajectory", a->trajectory,
                 "straight (along the start heading), arc, or a file of 't x y theta' robot poses")
      ->capture_default_str();
  cmd.add_option("--size", a->size, "Image size WxH (default: the scenario's camera)");
  cmd.add_option("--speed", a->speed, "Speed of the straight and arc trajectories, m/s")->capture_default_str();
  cmd.add_option("--turn-rate", a->turn_rate_deg, "Turn rate of the arc trajectory, deg/s (CCW +)")->capture_default_str();
  cmd.add_option("--threads", a->threads, "Renderer threads (the output does not depend on it)")->capture_default_str();
  cmd.add_flag("--no-flow-pictures", a->no_flow_pictures, "Do not write flow/%06d.png (Middlebury colour wheel)");
  cmd.add_option("--out", a->out, "Output directory")->required();
  cmd.add_flag("--json", a->json, "Print one JSON object");
  return [a] {
    sim::Scenario s = sim::load_scenario(a->scenario);
    sim::SequenceOptions o;
    o.frames = a->frames;
    o.threads = a->threads;
    o.flow_pictures = !a->no_flow_pictures;
    if (a->frames < 1 || a->frames > 1000000) throw InputError(fmt::format("--frames {}: expected 1 to 1000000", a->frames));
    if (a->threads < 1 || a->threads > 64) throw InputError(fmt::format("--threads {}: expected 1 to 64", a->threads));
    if (!(a->speed >= -2.2 && a->speed <= 2.2)) throw InputError(fmt::format("--speed {}: expected -2.2 to 2.2 m/s", a->speed));
    if (!(std::abs(a->turn_rate_deg) <= 500.0))
      throw InputError(fmt::format("--turn-rate {}: expected -500 to 500 deg/s", a->turn_rate_deg));
    o.trajectory.speed = a->speed;
    o.trajectory.turn_rate = deg2rad(a->turn_rate_deg);
    if (a->trajectory == "straight") o.trajectory.kind = sim::TrajectoryKind::Straight;
    else if (a->trajectory == "arc") o.trajectory.kind = sim::TrajectoryKind::Arc;
    else o.trajectory.kind = sim::TrajectoryKind::File, o.trajectory.file = a->trajectory;
    if (!a->size.empty()) {
      std::smatch m;
      if (!std::regex_match(a->size, m, std::regex(R"((\d{1,5})x(\d{1,5}))")))
        throw InputError(fmt::format("--size '{}': expected WxH, e.g. 320x240", a->size));
      o.width = std::stoi(m[1]), o.height = std::stoi(m[2]);
      if (o.width < 16 || o.height < 16 || o.width > 4096 || o.height > 4096)
        throw InputError(fmt::format("--size '{}': width and height must be 16 to 4096", a->size));
    }
    const sim::SequenceSummary r = sim::render_sequence(s, o, a->out);
    if (a->json) {
      nlohmann::json j{{"frames", r.frames},       {"out", a->out},
                       {"render_ms", r.render_ms}, {"flow_ms", r.flow_ms},
                       {"visible_fraction", r.visible_fraction}};
      print_json(j.dump());
    } else {
      fmt::print("wrote {} frames to {}: {:.1f} ms per frame (grey + colour + depth, {} threads), {:.1f} ms per flow, "
                 "{:.1f}% of pixels visible in the next frame\n",
                 r.frames, a->out, r.render_ms, a->threads, r.flow_ms, 100.0 * r.visible_fraction);
    }
    return 0;
  };
}

Register reg_render("sim", "render", "Render a scenario to frames, depth, exact flow, poses and odometry", setup_render);

// mrnav sim bench --scenario F: renderer cost per frame, configurations side by side in one run.
// mrnav sim bench --rooms A-B: the generated-room navigation benchmark (cmd_sim_bench.cpp).
struct BenchArgs {
  std::string scenario;
  int frames = 30;
  bool json = false;
  RoomBenchArgs rooms;
};

Runner setup_bench(CLI::App& cmd) {
  auto a = std::make_shared<BenchArgs>();
  cmd.add_option("--scenario", a->scenario, "Renderer-cost bench of this scenario file");
  cmd.add_option("--frames", a->frames, "Frames per configuration (straight trajectory, 0.5 m/s)")->capture_default_str();
  cmd.add_flag("--json", a->json, "Print one JSON object");
  add_room_bench_options(cmd, a->rooms);
  return [a] {
    if (!a->rooms.rooms.empty()) {
      if (!a->scenario.empty()) throw InputError("sim bench: --scenario (renderer cost) and --rooms (navigation) exclude each other");
      a->rooms.json = a->json;
      return run_room_bench(a->rooms);
    }
    if (a->scenario.empty()) throw InputError("sim bench: give --scenario FILE (renderer cost) or --rooms A-B (navigation)");
    if (a->frames < 2 || a->frames > 100000) throw InputError(fmt::format("--frames {}: expected 2 to 100000", a->frames));
    const sim::Scenario s = sim::load_scenario(a->scenario);
    const int64_t t0 = monotonic_ns();
    const sim::Scene scene(s);
    const double scene_ms = ns_to_ms(monotonic_ns() - t0);
    const auto traj = sim::make_trajectory(s, {}, a->frames);
    struct Config {
      const char* name;
      int supersample, threads;
      bool colour;
    };
    const Config configs[] = {
        {"grey+depth, 1 thread", s.render.supersample, 1, false},
        {"grey+depth, 2 threads", s.render.supersample, 2, false},
        {"grey+depth, no supersampling, 1 thread", 1, 1, false},
        {"grey+colour+depth, 1 thread", s.render.supersample, 1, true},
    };
    nlohmann::json j{{"scenario", a->scenario},
                     {"width", s.camera.intrinsics.width},
                     {"height", s.camera.intrinsics.height},
                     {"scene_ms", scene_ms}};
    if (!a->json)
      fmt::print("{}x{}, {} frames per row; scene build (textures) {:.0f} ms\n", s.camera.intrinsics.width,
                 s.camera.intrinsics.height, a->frames, scene_ms);
    // Round robin over the configurations, frame by frame, so that they share whatever else the machine
    // is doing; the minimum is the least disturbed run.
    std::vector<std::unique_ptr<sim::Renderer>> renderers;
    for (const Config& c : configs)
      renderers.push_back(std::make_unique<sim::Renderer>(scene, s.camera.intrinsics,
                                                          sim::RenderOptions{c.supersample, c.threads, s.noise, s.seed}));
    std::vector<std::vector<double>> ms(std::size(configs));
    sim::RenderedFrame f;
    for (int i = 0; i < a->frames; ++i)
      for (size_t c = 0; c < std::size(configs); ++c) {
        const int64_t t = monotonic_ns();
        renderers[c]->render(sim::camera_pose(traj[size_t(i)].pose, s.camera.mount), uint64_t(i), configs[c].colour, f);
        ms[c].push_back(ns_to_ms(monotonic_ns() - t));
      }
    for (size_t c = 0; c < std::size(configs); ++c) {
      const double mn = *std::min_element(ms[c].begin(), ms[c].end()), med = stats::median(ms[c]);
      j["configs"].push_back({{"name", configs[c].name}, {"min_ms", mn}, {"median_ms", med}});
      if (!a->json) fmt::print("  {:<40} min {:6.2f} ms   median {:6.2f} ms\n", configs[c].name, mn, med);
    }
    {
      sim::Renderer r(scene, s.camera.intrinsics, {s.render.supersample, 1, s.noise, s.seed});
      sim::RenderedFrame frame;
      sim::GroundTruthFlow gt;
      std::vector<double> flow_ms;
      for (int i = 0; i + 1 < a->frames; ++i) {
        const auto T1 = sim::camera_pose(traj[size_t(i)].pose, s.camera.mount);
        const auto T2 = sim::camera_pose(traj[size_t(i) + 1].pose, s.camera.mount);
        r.render(T1, uint64_t(i), false, frame);
        const int64_t t = monotonic_ns();
        sim::ground_truth_flow(scene, s.camera.intrinsics, frame, T1, T2, gt);
        flow_ms.push_back(ns_to_ms(monotonic_ns() - t));
      }
      const double mn = *std::min_element(flow_ms.begin(), flow_ms.end()), med = stats::median(flow_ms);
      j["flow_min_ms"] = mn;
      j["flow_median_ms"] = med;
      if (!a->json) fmt::print("  {:<40} min {:6.2f} ms   median {:6.2f} ms\n", "ground-truth flow, 1 thread", mn, med);
    }
    if (a->json) print_json(j.dump());
    return 0;
  };
}

// mrnav sim pioneer: the simulated Pioneer on a pty, free-running on the monotonic clock until SIGINT or
// SIGTERM.
struct PioneerArgs {
  std::string scenario, link;
  bool json = false;
};

Runner setup_pioneer(CLI::App& cmd) {
  auto a = std::make_shared<PioneerArgs>();
  cmd.add_option("--scenario", a->scenario, "Scenario file (default: the built-in empty room)");
  cmd.add_option("--link", a->link, "Also make this symlink to the pty device (removed at exit)");
  cmd.add_flag("--json", a->json, "Print the device as one JSON object");
  return [a] {
    const sim::Scenario s = a->scenario.empty() ? sim::Scenario{} : sim::load_scenario(a->scenario);
    // Block the signals before the simulator's thread starts, so that only sigwait() below sees them.
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &set, nullptr);
    sim::PioneerPty pioneer(s, a->link);
    MonotonicClock clock;
    pioneer.start(clock);
    if (a->json) {
      print_json(nlohmann::json{{"device", pioneer.device()}, {"link", a->link}}.dump());
    } else {
      fmt::print("{}\n", pioneer.device());
      std::fflush(stdout);
    }
    spdlog::info("sim pioneer '{}' ({}) on {}{}; SIGINT or SIGTERM ends it", s.robot.name, s.robot.subclass,
                 pioneer.device(), a->link.empty() ? "" : fmt::format(" (link {})", a->link));
    int sig = 0;
    sigwait(&set, &sig);
    pioneer.stop();
    const auto st = pioneer.status();
    const auto& c = st.counters;
    spdlog::info("sim pioneer: stopped by signal {} after {:.1f} s: {} bytes in, {} packets, {} rejected "
                 "(checksum {}, count {}, garbage bytes {}, arguments {}), {} ignored, {} SIPs, {} watchdog halts, "
                 "{} collisions; robot at ({:.3f}, {:.3f}, {:.1f} deg)",
                 sig, st.now_ns * 1e-9, c.bytes_received, c.packets, c.rejected(), c.bad_checksum, c.bad_count,
                 c.garbage_bytes, c.bad_arguments, c.ignored, c.sips_sent, c.watchdog_halts, c.collisions,
                 st.true_pose.x, st.true_pose.y, rad2deg(st.true_pose.theta));
    return 0;
  };
}

Register reg_pioneer("sim", "pioneer", "Run the simulated Pioneer (ARCOS) on a pseudo-terminal until SIGINT/SIGTERM",
                     setup_pioneer);

Register reg_bench("sim", "bench", "--rooms A-B: navigation in generated rooms; --scenario F: renderer and ground-truth flow cost",
                   setup_bench);

}  // namespace
}  // namespace mrnav::cli
