// The frame-timing profiler (profile.hpp): setup, the frame loop and the statistics.
#include "mrnav/harness/profile.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <string_view>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/stats.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/pipeline/config.hpp"
#include "mrnav/pipeline/gpu_stage.hpp"
#include "mrnav/pipeline/source.hpp"
#include "mrnav/pipeline/cpu_stage.hpp"
#include "mrnav/gpu/buffer.hpp"
#include "mrnav/gpu/context.hpp"
#include "mrnav/match/flf.hpp"
#include "mrnav/pathways/flow_grid.hpp"
#include "mrnav/pathways/line_pathway.hpp"
#include "mrnav/harness/mission.hpp"
#include "mrnav/pathways/pathways.hpp"
#include "mrnav/sim/renderer.hpp"
#include "mrnav/sim/scenario.hpp"
#include "mrnav/sim/scene.hpp"
#include "mrnav/vision/image_ops.hpp"
#include "mrnav/vision/tvl1.hpp"
#include "mrnav/vision/tvl1_params.hpp"

namespace mrnav::harness {

using namespace pathways;
using namespace nav;

namespace fs = std::filesystem;

const char* to_string(StageKind k) {
  switch (k) {
    case StageKind::Gpu: return "gpu";
    case StageKind::Host: return "host";
    case StageKind::Cpu: return "cpu";
  }
  return "?";
}

Pose2 ScriptedDrive::pose(int64_t frame) const {
  const double dx = goal.x - start.x, dy = goal.y - start.y;
  const double length = std::max(0.5, std::hypot(dx, dy) - margin_m);
  const double heading = std::hypot(dx, dy) > 1e-9 ? std::atan2(dy, dx) : start.theta;
  // Triangle wave over [0, length]: out and back.
  const double travelled = std::fmod(double(frame) * step_m, 2.0 * length);
  const double s = travelled <= length ? travelled : 2.0 * length - travelled;
  return Pose2{start.x + s * std::cos(heading), start.y + s * std::sin(heading), heading};
}

namespace {

constexpr int kCaptureTimeoutMs = 1000;
constexpr int64_t kNoFrameLimitNs = 10'000'000'000;  // a source silent this long is an error
constexpr int kMaxFailures = 3;                        // GPU stage failures in a row before giving up
constexpr int64_t kStallLimitNs = 60'000'000'000;      // one frame's GPU work

void check_size(int w, int h) {
  if (w < 16 || h < 16 || w > 4096 || h > 4096)
    throw InputError(fmt::format("--size {}x{}: width and height must be 16 to 4096", w, h));
}

ImageU8 to_u8(const ImageF& f) {
  ImageU8 out(f.width(), f.height());
  for (size_t i = 0; i < f.size(); ++i) out[i] = static_cast<uint8_t>(std::clamp(std::lround(f[i]), 0L, 255L));
  return out;
}

// --flow: TV-L1 (vision::TvL1Flow, a stream) on level 0 of every frame's pyramid, for a pathway that has
// no optic-flow stages: its marks are timed as the others ("tvl1 pyramid", its own pyramid, and "flow");
// the flow is used only for the pictures.
class FlowExtension final : public pipeline::GpuExtension {
 public:
  explicit FlowExtension(const vision::TvL1Params& p) : params_(p) {}
  const char* name() const override { return "tvl1"; }
  void setup(gpu::Context& ctx, const std::vector<pipeline::LevelSize>& sizes, uint32_t) override {
    ctx_ = &ctx;
    ops_ = std::make_unique<vision::ImageOps>(ctx);
    flow_ = std::make_unique<vision::TvL1Flow>(ctx, *ops_, sizes.at(0).width, sizes.at(0).height, params_);
  }
  void record(gpu::CommandList& cmd, const pipeline::GpuFrame& frame) override {
    has_flow_ = flow_->record_frame(cmd, frame.current->levels.at(0));
  }
  void collect(const pipeline::GpuFrame&, pipeline::GpuOutput&) override {}
  // The last frame's flow (pixels per frame), downloaded: a setup-path read, for the pictures.
  std::optional<FlowField> flow() const {
    if (!has_flow_) return std::nullopt;
    FlowField f(flow_->width(), flow_->height());
    gpu::download(*ctx_, flow_->u(), std::span<float>(f.u.data(), f.u.size()));
    gpu::download(*ctx_, flow_->v(), std::span<float>(f.v.data(), f.v.size()));
    return f;
  }

 private:
  vision::TvL1Params params_;
  gpu::Context* ctx_ = nullptr;
  std::unique_ptr<vision::ImageOps> ops_;
  std::unique_ptr<vision::TvL1Flow> flow_;
  bool has_flow_ = false;
};

}  // namespace

struct Profiler::Impl {
  ProfileOptions opt;
  pipeline::DaemonConfig config;
  MonotonicClock clock;
  std::unique_ptr<gpu::Context> ctx;
  // Source: the simulator's camera on the scripted drive, or a daemon source.
  std::optional<sim::Scenario> scenario;
  std::unique_ptr<sim::Scene> scene;
  std::unique_ptr<sim::Renderer> renderer;
  std::unique_ptr<KinectDepthModel> kinect;
  sim::RenderedFrame rendered;
  ScriptedDrive drive;
  std::unique_ptr<pipeline::FrameSource> source;
  std::string source_text;
  // Pipeline.
  std::optional<Goal> goal;
  std::string goal_text;
  std::string pathway;
  std::unique_ptr<pipeline::FrameStep> step;  // the CPU half runs only where it matches() (a goal)
  bool own_lines = false;  // the profiler groups the lines (grid pathways)
  const FlowExtension* flow_ext = nullptr;  // --flow
  match::FlfParams flf;
  match::FlfGrouper grouper;
  match::LineSet lines;
  // Per frame.
  pipeline::Frame frame;
  pipeline::GpuOutput out;
  robot::RobotState robot;
  uint64_t next_id = 0;

  explicit Impl(const ProfileOptions& o);
  void open_sim(const std::string& path);
  // Captures the next frame into `frame` (and the robot's odometry into `robot`). Returns false when a
  // finite source has ended. Throws Error when the source gives nothing for kNoFrameLimitNs.
  bool capture(int64_t k, ProfileReport& report);
  void dump(int64_t k, ProfileReport& report);
};

Profiler::Impl::Impl(const ProfileOptions& o) : opt(o) {
  if (opt.frames < 1 || opt.frames > 100000) throw InputError(fmt::format("--frames {}: expected 1 to 100000", opt.frames));
  if (opt.warmup < 0 || opt.warmup > 10000) throw InputError(fmt::format("--warmup {}: expected 0 to 10000", opt.warmup));
  if (opt.blocks < 0 || opt.blocks > opt.frames)
    throw InputError(fmt::format("--blocks {}: expected 0 (one frame per block) to the number of frames ({})",
                                 opt.blocks, opt.frames));
  if (opt.blocks == 0) opt.blocks = opt.frames;
  check_size(opt.width, opt.height);
  const auto& presets = vision::TvL1Params::preset_names();
  if (std::find(presets.begin(), presets.end(), opt.preset) == presets.end())
    throw InputError(fmt::format("--preset '{}': expected one of {}", opt.preset, fmt::join(presets, ", ")));
  if (!(opt.speed_mps > 0 && opt.speed_mps <= 2.0)) throw InputError(fmt::format("speed {} m/s: expected (0, 2]", opt.speed_mps));
  if (!(opt.fps > 0 && opt.fps <= 1000)) throw InputError(fmt::format("fps {}: expected (0, 1000]", opt.fps));
  const pipeline::SourceSpec spec = pipeline::parse_source_spec(opt.source);  // InputError for a bad spec

  config = opt.config_file.empty() ? pipeline::parse_config("", "built-in defaults") : pipeline::load_config(opt.config_file);
  config.flow.preset = opt.preset;
  // Every frame a keyframe (the flow-grid pathway's flow, egomotion and depth on every frame): the
  // profile measures what one such frame costs, the pipeline's worst case, on every frame it times.
  config.ego.keyframe_m = config.ego.keyframe_deg = config.ego.keyframe_s = 0.0;
  pathway = opt.pathway.empty() ? "flow-grid" : opt.pathway;
  check_pathway(pathway);
  if (spec.kind == "sim") {
    scenario = sim::load_scenario(spec.arg);
    config = mission_config(std::move(config), *scenario, opt.width, opt.height);
  } else {
    config.pipeline.shape.width = opt.width;
    config.pipeline.shape.height = opt.height;
    config.source.spec = opt.source;
    if (spec.kind == "dir") config.source.fps = 1000.0;  // unpaced: the profile measures the pipeline
  }
  const auto sizes = pipeline::pyramid_sizes(config.pipeline.shape);
  if (sizes.back().width < 4 || sizes.back().height < 4)
    throw InputError(fmt::format("--size {}x{}: {} pyramid levels at zoom {:g} shrink it below 4x4", opt.width,
                                 opt.height, config.pipeline.shape.levels, config.pipeline.shape.zoom));

  ctx = std::make_unique<gpu::Context>(pipeline::gpu_options(config));
  if (!opt.timestamps) ctx->set_timing(false);

  // The goal: a file, or on sim recorded at the scenario's goal as `mrnav sim run` records it.
  if (!opt.goal_file.empty()) {
    goal = load_goal(opt.goal_file, config.representation.cell_m);
    goal_text = fmt::format("{} ({})", opt.goal_file.string(), goal->pathways());
  } else if (scenario) {
    MissionOptions m;
    m.pathway = pathway;
    m.fps = opt.fps;
    MissionRunner recorder(*scenario, config, m, ctx.get());
    goal = recorder.goal();
    goal_text = fmt::format("recorded at the scenario's goal ({:.2f}, {:.2f}, {:.1f} deg): {}", scenario->robot.goal.x,
                            scenario->robot.goal.y, rad2deg(scenario->robot.goal.theta), goal->pathways());
  } else {
    goal_text = "none";
  }

  flf = flf_params(config);
  pipeline::Pathway parts;
  if (goal) {
    parts = make_pathway(pathway, config, *goal).parts;
  } else {
    for (auto& e : all_gpu_extensions(config))
      if (std::string_view(e->name()) != "flf") parts.gpu.push_back(std::move(e));
  }
  auto& extensions = parts.gpu;
  // The line pixels on every pathway; the line pathway's matcher groups its own lines.
  const bool has_flf = std::any_of(extensions.begin(), extensions.end(),
                                   [](const auto& e) { return std::string_view(e->name()) == "flf"; });
  if (!has_flf) extensions.push_back(std::make_unique<FlfExtension>(flf));
  if (opt.flow && pathway != "flow-grid") {  // flow-grid runs TV-L1 itself
    auto e = std::make_unique<FlowExtension>(flow_params(config));
    flow_ext = e.get();
    extensions.push_back(std::move(e));
  }
  own_lines = !(goal && pathway == "lines");
  step = std::make_unique<pipeline::FrameStep>(*ctx, config.pipeline.shape, config.camera.intrinsics, std::move(parts),
                                               clock);
  // The profile measures slow devices too (a CPU device may take seconds a frame): only a
  // GPU that stops altogether is an error here.
  step->gpu().set_stall_limit_ns(kStallLimitNs);

  if (scenario) {
    open_sim(spec.arg);
  } else {
    source = pipeline::open_source(config.source, clock);
    source_text = source->describe();
  }
}

void Profiler::Impl::open_sim(const std::string& path) {
  const sim::Scenario& s = *scenario;
  scene = std::make_unique<sim::Scene>(s);
  renderer = std::make_unique<sim::Renderer>(
      *scene, config.camera.intrinsics.scaled(config.pipeline.shape.width, config.pipeline.shape.height),
      sim::RenderOptions{s.render.supersample, s.render.threads, s.noise, s.seed});
  if (pathway == "depth-grid") kinect = std::make_unique<KinectDepthModel>(config.source.kinect.max_depth_m);
  drive = ScriptedDrive{s.robot.start, s.robot.goal, opt.speed_mps / opt.fps};
  source_text = fmt::format("sim {} (scripted drive towards the goal and back at {:g} m/s, {:g} frames/s)", path,
                            opt.speed_mps, opt.fps);
}

bool Profiler::Impl::capture(int64_t k, ProfileReport& report) {
  if (renderer) {
    const Pose2 pose = drive.pose(k);
    renderer->render(sim::camera_pose(pose, scenario->camera.mount), uint64_t(k + 1), false, rendered);
    const int w = rendered.grey.width(), h = rendered.grey.height();
    frame.shape(w, h, vision::PixelFormat::Grey, w);
    std::memcpy(frame.pixels.data(), rendered.grey.data(), size_t(w) * size_t(h));
    frame.dropped_before = 0;
    if (kinect) kinect->apply(rendered.depth, frame.depth_m);
    // Captured now: the simulation of the camera and the Kinect is the source's time, not latency.
    frame.stamp = {++next_id, monotonic_ns()};
    if (kinect) frame.depth_t_ns = frame.stamp.t_ns;
    // Exact odometry: the pose relative to the start, one SIP per frame at its capture time.
    const Pose2 before = drive.pose(std::max<int64_t>(0, k - 1));
    robot.t_ns = frame.stamp.t_ns;
    robot.sips = uint64_t(k + 1);
    robot.odometry = drive.start.inverse() * pose;
    const double moved = std::hypot(pose.x - before.x, pose.y - before.y);
    const bool forward = std::cos(pose.theta) * (pose.x - before.x) + std::sin(pose.theta) * (pose.y - before.y) >= 0;
    robot.v_mps = (forward ? 1.0 : -1.0) * moved * opt.fps;
    robot.w_radps = 0.0;
    return true;
  }
  const int64_t t0 = monotonic_ns();
  while (true) {
    const pipeline::CaptureResult r = source->capture(frame, kCaptureTimeoutMs);
    switch (r.status) {
      case pipeline::CaptureStatus::Frame:
        frame.stamp.id = ++next_id;
        report.dropped += frame.dropped_before;
        return true;
      case pipeline::CaptureStatus::End: spdlog::info("source: {}", r.message); return false;
      case pipeline::CaptureStatus::Error:
        ++report.errors;
        spdlog::warn("source: {}", r.message);
        break;
      case pipeline::CaptureStatus::NoDevice: spdlog::warn("source: {}", r.message); break;
      case pipeline::CaptureStatus::Timeout: break;
    }
    if (monotonic_ns() - t0 > kNoFrameLimitNs)
      throw Error(fmt::format("{}: no frame within {} s", source_text, kNoFrameLimitNs / 1'000'000'000));
  }
}

void Profiler::Impl::dump(int64_t k, ProfileReport& report) {
  const std::vector<ImageF> pyramid = step->gpu().download_pyramid();
  const ImageU8 input = to_u8(pyramid.at(0));
  PictureInputs in;
  in.input = &input;
  in.caption = fmt::format("pathway {}", pathway);
  std::optional<FlowField> flow;
  if (flow_ext) flow = flow_ext->flow();
  if (flow) in.flow = &*flow;
  // Lines: the profiler's own grouping (grid pathways) with the goal's lines beside them.
  if (own_lines) {
    in.lines = &lines;
    if (goal && goal->lines) in.goal_lines = &goal->lines->lines.lines;
  }
  // The frame step's: the sensor's depth (depth-grid) as inverse depth, the optic-flow pathway's flow,
  // translational flow and fused inverse depth, what the matcher built (the grid with the goal's at the
  // recovered pose; the lines and their matches).
  step->add_pictures(out, in);
  if (in.goal_lines && goal && !goal->view.empty()) in.goal_view = &goal->view;
  for (auto& p : write_pictures(opt.dump_dir, k, in)) report.pictures.push_back(std::move(p));
}

Profiler::Profiler(const ProfileOptions& options) : impl_(std::make_unique<Impl>(options)) {}
Profiler::~Profiler() = default;

ProfileReport Profiler::run() {
  Impl& m = *impl_;
  const ProfileOptions& o = m.opt;
  ProfileReport r;
  r.device = m.ctx->device_name();
  r.device_type = m.ctx->device_type();
  r.source = m.source_text;
  r.pathway = m.pathway;
  r.preset = o.preset;
  r.goal = m.goal_text;
  r.width = m.config.pipeline.shape.width;
  r.height = m.config.pipeline.shape.height;
  r.timestamps = o.timestamps && m.ctx->has_timestamps();
  r.warmup = o.warmup;
  if (!m.step->matches()) {
    r.not_run.push_back("matcher: no goal (give --goal FILE, e.g. one recorded with mrnav sim run --record-goal)");
    r.not_run.push_back("controller: no goal, so no offset to steer by");
    r.not_run.push_back("grid: built by the grid matcher, which needs a goal");
  }
  if (!r.timestamps)
    r.not_run.push_back(o.timestamps ? fmt::format("GPU timestamps: {} has none; GPU work is one untimed stage", r.device)
                                     : "GPU timestamps: off (--no-timestamps); GPU work is one untimed stage");
  r.trace = o.trace && r.timestamps;
  if (o.trace && !r.timestamps) r.not_run.push_back("trace: needs GPU timestamps");
  m.step->gpu().set_trace(r.trace);

  // Block schedule: ABBA pairs of (on, off) blocks after the warm-up.
  struct Block {
    bool on;
    int frames;
  };
  std::vector<Block> schedule;
  for (int b = 0; b < o.blocks; ++b) {
    const int n = o.frames / o.blocks + (b < o.frames % o.blocks ? 1 : 0);
    if (!o.overhead) {
      schedule.push_back({true, n});
      continue;
    }
    const bool on_first = b % 2 == 0;
    schedule.push_back({on_first, n});
    schedule.push_back({!on_first, n});
  }

  std::vector<double> on_frame_ms, off_frame_ms, latency;
  double on_wall_s = 0.0;
  r.frames.reserve(size_t(o.frames));
  r.samples.reserve(size_t(o.frames) * 32);
  // Stage lookup by (name, kind): a short linear list, appended on first sight.
  auto stage_index = [&](std::string_view name, StageKind kind) {
    for (size_t i = 0; i < r.stages.size(); ++i)
      if (r.stages[i].kind == kind && r.stages[i].name == name) return int(i);
    StageStats s;
    s.name = std::string(name);
    s.kind = kind;
    r.stages.push_back(std::move(s));
    return int(r.stages.size() - 1);
  };
  auto add_sample = [&](FrameRecord& fr, std::string_view name, StageKind kind, double ms) {
    const int idx = stage_index(name, kind);
    // The same stage twice in a frame (a repeated name) adds up.
    for (size_t i = fr.first; i < fr.first + fr.count; ++i)
      if (r.samples[i].stage == idx) {
        r.samples[i].ms += float(ms);
        return;
      }
    r.samples.push_back({idx, float(ms)});
    ++fr.count;
  };

  int64_t k = 0;
  int failures = 0;
  bool ended = false;
  pipeline::StageTimes own;  // the profiler's own CPU stage ("lines")
  auto one_frame = [&](bool on, bool measured) -> bool {
    if (!m.capture(k, r)) return false;
    m.step->gpu().set_timing(on);
    if (!o.timestamps) m.ctx->set_timing(false);
    m.step->cpu().set_timing(on);
    own.clear();
    own.set_enabled(on);
    const uint64_t submits0 = m.ctx->submissions(), waits0 = m.ctx->host_waits();
    const int64_t t0 = monotonic_ns();
    auto g = m.step->process(m.frame, m.out, m.renderer ? &m.robot : nullptr);  // odometry: sim only
    const int64_t t_gpu = monotonic_ns();
    if (!g) {
      ++r.errors;
      spdlog::warn("gpu stage: {}", g.error());
      if (++failures >= kMaxFailures) throw Error(fmt::format("the GPU stage failed {} frames in a row: {}", failures, g.error()));
      ++k;
      return true;
    }
    failures = 0;
    if (m.own_lines) {
      const int64_t t = own.begin();
      group_lines(m.grouper, m.out, m.flf, m.config.matcher.line_max_lines, m.lines);
      own.end("lines", t);
    }
    if (m.step->matches()) m.step->decide(m.out, m.robot);  // the command (not sent): in hand at t1
    const int64_t t1 = monotonic_ns();
    const double frame_ms = ns_to_ms(t1 - t0);
    if (measured) (on ? on_frame_ms : off_frame_ms).push_back(frame_ms);
    if (measured && on) {
      FrameRecord fr;
      fr.frame = k;
      fr.id = m.frame.stamp.id;
      fr.frame_ms = frame_ms;
      fr.latency_ms = ns_to_ms(t1 - m.frame.stamp.t_ns);
      fr.submissions = uint32_t(m.ctx->submissions() - submits0);
      fr.host_waits = uint32_t(m.ctx->host_waits() - waits0);
      fr.first = r.samples.size();
      latency.push_back(fr.latency_ms);
      const auto host = m.out.host_stages.items();
      size_t h = 0;
      // The host's parts before the submit, then the GPU's marks, then the read-back.
      for (; h < host.size() && (std::string_view(host[h].name) == "upload" || std::string_view(host[h].name) == "record"); ++h)
        add_sample(fr, host[h].name, StageKind::Host, host[h].cpu_ms);
      if (r.timestamps) {
        for (const auto& st : m.out.gpu_stages) add_sample(fr, st.name, StageKind::Gpu, st.gpu_ms);
      } else {
        // No marks: the GPU stage's wall time less the host's parts, as one stage.
        add_sample(fr, "gpu (untimed)", StageKind::Gpu, std::max(0.0, ns_to_ms(t_gpu - t0) - m.out.host_stages.total()));
      }
      for (; h < host.size(); ++h) add_sample(fr, host[h].name, StageKind::Host, host[h].cpu_ms);
      for (const auto& t : own.items()) add_sample(fr, t.name, StageKind::Cpu, t.cpu_ms);
      if (m.step->matches())
        for (const auto& t : m.step->cpu().last_times().items()) add_sample(fr, t.name, StageKind::Cpu, t.cpu_ms);
      r.frames.push_back(fr);
      for (const auto& d : m.out.gpu_dispatches) {
        auto it = std::find_if(r.dispatches.begin(), r.dispatches.end(), [&](const DispatchStats& x) { return x.name == d.name; });
        if (it == r.dispatches.end()) it = r.dispatches.insert(r.dispatches.end(), DispatchStats{.name = d.name});
        it->per_frame += 1.0;  // totals here, per frame below
        it->mean_ms += d.gpu_ms;
        it->max_ms = std::max(it->max_ms, d.gpu_ms);
      }
    }
    if (!o.dump_dir.empty() && o.dump.wants(k)) m.dump(k, r);
    ++k;
    return true;
  };

  for (int i = 0; i < o.warmup && !ended; ++i) ended = !one_frame(true, false);
  auto& ov = r.profiling;
  for (const Block& b : schedule) {
    const std::vector<double>& times = b.on ? on_frame_ms : off_frame_ms;
    const size_t before = times.size();
    const auto w0 = std::chrono::steady_clock::now();
    for (int i = 0; i < b.frames && !ended; ++i) ended = !one_frame(b.on, true);
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
    if (b.on) on_wall_s += wall;
    if (times.size() > before) {
      const double block_mean = stats::mean(std::vector<double>(times.begin() + ptrdiff_t(before), times.end()));
      (b.on ? ov.on_block_fps : ov.off_block_fps).push_back(1000.0 / block_mean);
    }
    if (ended) break;
  }
  m.step->gpu().set_timing(o.timestamps);
  r.validation = m.ctx->validation_enabled();
  r.validation_errors = m.ctx->validation_errors();
  if (r.frames.empty()) throw Error(fmt::format("{}: no frame was measured", r.source));

  // Statistics.
  const size_t n_frames = r.frames.size();
  std::vector<std::vector<double>> per_stage(r.stages.size());
  for (const auto& s : r.samples) per_stage[size_t(s.stage)].push_back(s.ms);
  for (size_t i = 0; i < r.stages.size(); ++i) {
    StageStats& s = r.stages[i];
    const pipeline::Percentiles p = pipeline::percentiles(per_stage[i]);
    if (s.kind == StageKind::Gpu) s.gpu_ms = p, s.has_gpu = true;
    else s.cpu_ms = p, s.has_cpu = true;
    double sum = 0;
    for (double x : per_stage[i]) sum += x;
    s.mean_ms = sum / double(n_frames);
    s.frames = int(per_stage[i].size());
    r.sum_of_stages_ms += s.mean_ms;
  }
  for (DispatchStats& d : r.dispatches) {
    d.per_frame /= double(n_frames);
    d.mean_ms /= double(n_frames);
    r.dispatch_sum_ms += d.mean_ms;
  }
  std::sort(r.dispatches.begin(), r.dispatches.end(),
            [](const DispatchStats& a, const DispatchStats& b) { return a.mean_ms > b.mean_ms; });
  std::vector<double> fms;
  for (const auto& f : r.frames) fms.push_back(f.frame_ms);
  r.frame_ms = pipeline::percentiles(fms);
  r.frame_mean_ms = stats::mean(fms);
  for (const auto& f : r.frames) {
    r.submissions_per_frame += double(f.submissions) / double(n_frames);
    r.host_waits_per_frame += double(f.host_waits) / double(n_frames);
    r.most_submissions = std::max(r.most_submissions, f.submissions);
    r.most_host_waits = std::max(r.most_host_waits, f.host_waits);
  }
  r.latency_ms = pipeline::percentiles(latency);
  r.unaccounted_ms = r.frame_mean_ms - r.sum_of_stages_ms;
  r.fps = r.frame_mean_ms > 0 ? 1000.0 / r.frame_mean_ms : 0.0;
  r.wall_fps = on_wall_s > 0 ? double(n_frames) / on_wall_s : 0.0;

  ov.blocks = o.blocks;
  ov.on_frames = int(on_frame_ms.size());
  ov.off_frames = int(off_frame_ms.size());
  ov.measured = o.overhead && !off_frame_ms.empty();
  ov.on_fps = r.fps;
  if (ov.measured) {
    ov.off_fps = 1000.0 / stats::mean(off_frame_ms);
    ov.overhead_pct = 100.0 * (ov.off_fps - ov.on_fps) / ov.off_fps;
    ov.on_p50_ms = stats::percentile(on_frame_ms, 50);
    ov.off_p50_ms = stats::percentile(off_frame_ms, 50);
    ov.overhead_p50_pct = 100.0 * (ov.on_p50_ms - ov.off_p50_ms) / ov.on_p50_ms;
  }
  return r;
}

}  // namespace mrnav::harness
