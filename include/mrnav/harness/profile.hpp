#pragma once
// The frame-timing profiler (`mrnav profile`, README "Profiling"): the daemon core in one thread, frame
// after frame, every stage timed.
//
//   source   sim:SCENARIO: the scenario's camera on a scripted drive (ScriptedDrive: straight from the
//            start towards the goal and back, so that it always translates: optic-flow depth needs
//            motion), odometry exact; or any daemon source (dir:, v4l2:, kinect:) opened as mrnavd
//            opens it (dir: unpaced). The source is not part of the frame's time.
//   GPU      pipeline::GpuStage with the pathway's GPU extensions, the line pixels (FlfExtension) and, with
//            `flow`, TV-L1 on level 0 (a pathway without optic flow; the flow is only pictured): the
//            GPU time of every cmd.mark() (timestamps), the host's CPU time ("upload", "record", the
//            extensions' own parts, "collect"); every frame is a flow-grid keyframe (ego.keyframe_*
//            off): the cost of a frame that runs the flow, egomotion and depth, the worst case
//   CPU      "lines" (FLF grouping: the line representation, built beside the grid pathways' own as the
//            paper's parallel pathways; the line pathway's matcher groups them itself and reports it),
//            then pipeline::CpuStage: the matcher's own parts ("grid"), "matcher", "controller"
//   command  the motor command, computed and not sent (on sim the robot follows the script)
// Without a goal (dir:/v4l2: without --goal) the matcher and controller are not run, and reported so.
//
// Frame time: frame in hand to motor command, one clock pair around the pipeline. A stage's share of it
// is its GPU time for a mark and its CPU time otherwise; the shares add up to the frame time less what
// no stage covers (submit, fence wake-up, glue between stages): "other/unaccounted", reported beside.
// Latency: capture stamp to the motor command. Per-stage statistics are over the frames it ran in;
// mean_ms is over every measured frame, so the means add up.
// Trace (--trace): a timestamp after every dispatch, copy and fill of the GPU stage's command buffer
// (gpu::FrameRing::set_trace), summed per kernel name: where a stage's time goes. Each timestamp waits
// for the work before it, so the trace has a cost of its own; it is in the overhead figure. GPU work an
// extension submits on its own in collect() keeps its stage times and is not traced.
// Overhead: after the warm-up, blocks of frames (by default single frames) alternate between profiling
// on (GPU timestamps, CPU timers, per-frame records) and off (none of them: the frame's clock pair
// only), in ABBA order, so that drift and the scene's changes along the drive fall on both alike; each mode's rate is 1000 / its mean frame time; the same from the
// median frame times is reported beside (on a shared machine a few slow frames move the means).
// The stage list is what the pipeline reports, in order of first appearance: no names are fixed here.
//
// Contract: a Profiler is built and run on one thread; it owns the GPU context and every stage. Setup
// throws InputError (bad source, size, pathway, goal) or Error; run() throws Error when the source gives
// no frames or a stage fails.
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "mrnav/core/geometry.hpp"
#include "mrnav/pipeline/stage_profile.hpp"
#include "mrnav/harness/pictures.hpp"

namespace mrnav::harness {

inline const char* const kDefaultProfileSource = "sim:config/scenarios/lab-6m.toml";

struct ProfileOptions {
  std::string source = kDefaultProfileSource;  // sim:SCENARIO | dir:PATH | v4l2:DEV | kinect:N
  int frames = 60;          // measured frames with profiling on (as many again off, for the overhead)
  int warmup = 5;           // frames run first and not measured (pipelines settle, warm starts)
  int blocks = 0;           // blocks per mode; 0: one frame per block
  bool overhead = true;     // false: profiling-on blocks only
  int width = 320, height = 240;  // working size
  std::string preset = "video";   // TV-L1 preset (config [flow])
  std::string pathway;      // empty: flow-grid
  std::filesystem::path config_file;  // mrnavd configuration; empty: the built-in defaults
  std::filesystem::path goal_file;    // empty: on sim, recorded at the scenario's goal; else none
  bool timestamps = true;   // false: no GPU timestamps (GPU work is then one untimed stage)
  bool trace = false;       // a timestamp after every GPU dispatch too: the time per kernel (ProfileReport::dispatches)
  bool flow = false;        // TV-L1 on every frame also where the pathway has none (flow-grid has it)
  double speed_mps = 0.3;   // sim: the scripted drive
  double fps = 10.0;        // sim: frames per simulated second (the drive's step = speed / fps)
  std::filesystem::path dump_dir;
  DumpSelection dump;
};

// The sim source's scripted motion: from the start along the direction to the goal at `step_m` per
// frame, back and forth between the start and `margin_m` short of the goal, heading kept (the return
// leg is driven backwards, so the motion stays a pure translation).
struct ScriptedDrive {
  Pose2 start, goal;
  double step_m = 0.03;
  double margin_m = 1.0;
  Pose2 pose(int64_t frame) const;
};

enum class StageKind { Gpu, Host, Cpu };  // a timestamp mark; the GPU stage's host side; a CPU stage
const char* to_string(StageKind k);

struct StageStats {
  std::string name;
  StageKind kind = StageKind::Cpu;
  pipeline::Percentiles gpu_ms, cpu_ms;
  bool has_gpu = false, has_cpu = false;
  double mean_ms = 0.0;  // its share of the frame time, per measured frame
  int frames = 0;        // measured frames it ran in
};

// With a trace: one kernel's dispatches (copies and fills as "copy", "fill") over the measured frames.
struct DispatchStats {
  std::string name;
  double per_frame = 0.0;      // dispatches per measured frame
  double mean_ms = 0.0;        // GPU time per measured frame
  double max_ms = 0.0;         // the longest single dispatch
};

struct StageSample {
  int stage;  // index into ProfileReport::stages
  float ms;   // GPU time for a mark, CPU time otherwise
};

struct FrameRecord {
  int64_t frame = 0;  // run index, warm-up included, from 0
  uint64_t id = 0;    // the source's frame id
  double frame_ms = 0.0, latency_ms = 0.0;
  uint32_t submissions = 0, host_waits = 0;  // queue submissions and host waits on a fence in the frame
  size_t first = 0, count = 0;  // its samples in ProfileReport::samples
};

struct ProfileReport {
  std::string device, device_type, source, pathway, preset, goal;
  int width = 0, height = 0;
  bool timestamps = false;
  int warmup = 0;
  std::vector<StageStats> stages;       // in order of first appearance
  bool trace = false;
  std::vector<DispatchStats> dispatches;  // with a trace, longest mean first
  double dispatch_sum_ms = 0.0;         // their mean_ms added up (the GPU stages less the gaps between dispatches)
  std::vector<std::string> not_run;     // "matcher: no goal (...)"
  std::vector<FrameRecord> frames;      // measured frames, profiling on
  std::vector<StageSample> samples;
  pipeline::Percentiles frame_ms, latency_ms;
  double frame_mean_ms = 0.0;
  double sum_of_stages_ms = 0.0;        // the stages' mean shares added up
  double unaccounted_ms = 0.0;          // frame_mean_ms - sum_of_stages_ms
  double fps = 0.0;                     // profiling on: 1000 / frame_mean_ms
  double wall_fps = 0.0;                // measured frames over the wall time, source included
  // GPU round trips of one frame (GPU stage and CPU stage, capture not included): mean and most.
  double submissions_per_frame = 0.0, host_waits_per_frame = 0.0;
  uint32_t most_submissions = 0, most_host_waits = 0;
  struct Overhead {
    bool measured = false;
    int on_frames = 0, off_frames = 0, blocks = 0;
    double on_fps = 0.0, off_fps = 0.0, overhead_pct = 0.0;  // from the mean frame times
    double on_p50_ms = 0.0, off_p50_ms = 0.0, overhead_p50_pct = 0.0;  // from the medians (robust to load spikes)
    std::vector<double> on_block_fps, off_block_fps;
  } profiling;
  uint64_t dropped = 0;                 // frames lost by the source (sequence gaps) or failing capture
  uint64_t errors = 0;
  bool validation = false;              // the Vulkan validation layer was on
  uint64_t validation_errors = 0;
  std::vector<std::filesystem::path> pictures;
};

class Profiler {
 public:
  explicit Profiler(const ProfileOptions& options);
  ~Profiler();
  Profiler(const Profiler&) = delete;
  Profiler& operator=(const Profiler&) = delete;

  ProfileReport run();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The human table: one row per stage (where, p50, p90, p99, max, mean share), then "sum of stages",
// "other/unaccounted" and "frame" side by side, the rates, latency, overhead and what was not run.
std::string format_table(const ProfileReport& r);
// One JSON object (the keys README "Profiling" lists).
std::string to_json(const ProfileReport& r);
// frame,id,mode,stage,where,ms: one row per measured frame and stage, plus its "frame" and "latency" rows.
// Throws Error when the file cannot be written.
void write_csv(const std::filesystem::path& path, const ProfileReport& r);
// Per-stage stacked bar (mean share, and p50 to p99) and the frame-time timeline, one PNG.
void write_plot(const std::filesystem::path& path, const ProfileReport& r);

}  // namespace mrnav::harness
