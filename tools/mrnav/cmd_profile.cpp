// mrnav profile: the frame-timing profiler (harness/profile.hpp): per-stage GPU and CPU time, rate, latency,
// the cost of profiling itself; table, JSON, CSV, plot and pictures.
#include <regex>

#include <fmt/core.h>

#include "command.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/pathways/pathways.hpp"
#include "mrnav/harness/profile.hpp"
#include "mrnav/vision/tvl1_params.hpp"

namespace mrnav::cli {
namespace {

struct Args {
  harness::ProfileOptions o;
  std::string size = "320x240", csv, plot, dump, dump_frames, config, goal;
  bool json = false, no_timestamps = false, no_overhead = false;
};

Runner setup(CLI::App& cmd) {
  auto a = std::make_shared<Args>();
  cmd.add_option("--source", a->o.source, "sim:SCENARIO (scripted drive), dir:PATH (unpaced) or v4l2:/dev/videoN")
      ->capture_default_str();
  cmd.add_option("--frames", a->o.frames, "Frames measured with profiling on (as many again off, for the overhead)")
      ->capture_default_str();
  cmd.add_option("--warmup", a->o.warmup, "Frames run first and not measured")->capture_default_str();
  cmd.add_option("--blocks", a->o.blocks, "Blocks per mode in the on/off alternation (ABBA); 0: one frame per block")->capture_default_str();
  cmd.add_option("--size", a->size, "Working image size WxH")->capture_default_str();
  cmd.add_option("--preset", a->o.preset, "TV-L1 preset")
      ->check(CLI::IsMember(vision::TvL1Params::preset_names()))
      ->capture_default_str();
  cmd.add_option("--pathway", a->o.pathway, "flow-grid, depth-grid or lines (default: flow-grid where built, else depth-grid)")
      ->check(CLI::IsMember(pathways::kPathways));
  cmd.add_option("--config", a->config, "mrnavd configuration (default: the built-in defaults)");
  cmd.add_option("--goal", a->goal, "Goal file (default: on sim, recorded at the scenario's goal; else none)");
  cmd.add_option("--speed", a->o.speed_mps, "sim: speed of the scripted drive, m/s")->capture_default_str();
  cmd.add_option("--fps", a->o.fps, "sim: frames per simulated second")->capture_default_str();
  cmd.add_flag("--json", a->json, "Print one JSON object");
  cmd.add_option("--csv", a->csv, "Write one row per measured frame and stage");
  cmd.add_option("--plot", a->plot, "Write the per-stage bars and the frame-time timeline (PNG)");
  cmd.add_option("--dump", a->dump, "Write pictures of every stage for the chosen frames to this directory");
  cmd.add_option("--dump-frames", a->dump_frames, "Frames to picture: 0,10,20 or every:N (default with --dump: every:10)");
  cmd.add_flag("--flow", a->o.flow, "TV-L1 flow on every frame also on a pathway without it (depth-grid, lines; flow-grid has it)");
  cmd.add_flag("--no-timestamps", a->no_timestamps, "No GPU timestamps (the GPU work is one untimed stage)");
  cmd.add_flag("--no-overhead", a->no_overhead, "Skip the profiling-off blocks (no overhead figure)");
  cmd.add_flag("--trace", a->o.trace, "A GPU timestamp after every dispatch: the time per kernel (costs time itself)");
  return [a] {
    std::smatch m;
    if (!std::regex_match(a->size, m, std::regex(R"((\d{1,5})x(\d{1,5}))")))
      throw InputError(fmt::format("--size '{}': expected WxH, e.g. 320x240", a->size));
    harness::ProfileOptions o = a->o;
    o.width = std::stoi(m[1]), o.height = std::stoi(m[2]);
    o.config_file = a->config;
    o.goal_file = a->goal;
    o.timestamps = !a->no_timestamps;
    o.overhead = !a->no_overhead;
    o.dump_dir = a->dump;
    if (!a->dump_frames.empty() && a->dump.empty()) throw InputError("--dump-frames needs --dump DIR");
    if (!a->dump.empty()) o.dump = harness::parse_dump_frames(a->dump_frames.empty() ? "every:10" : a->dump_frames);
    harness::Profiler profiler(o);
    const harness::ProfileReport r = profiler.run();
    if (!a->csv.empty()) harness::write_csv(a->csv, r);
    if (!a->plot.empty()) harness::write_plot(a->plot, r);
    if (a->json) print_json(harness::to_json(r));
    else fmt::print("{}", harness::format_table(r));
    return kExitOk;
  };
}

Register reg(nullptr, "profile", "Frame-timing profiler: per-stage GPU/CPU time, rate, latency, profiling overhead",
             setup);

}  // namespace
}  // namespace mrnav::cli
