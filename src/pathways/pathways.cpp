#include "mrnav/pathways/pathways.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <optional>
#include <unordered_map>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include "mrnav/core/error.hpp"
#include "mrnav/gpu/commands.hpp"
#include "mrnav/gpu/context.hpp"
#include "mrnav/pathways/flow_grid.hpp"
#include "mrnav/pathways/line_pathway.hpp"
#include "mrnav/pipeline/pictured.hpp"

namespace mrnav::pathways {

using namespace nav;

void check_pathway(const std::string& name) {
  if (std::find(kPathways.begin(), kPathways.end(), name) == kPathways.end())
    throw InputError(fmt::format("pathway '{}': expected flow-grid, depth-grid or lines", name));
}

void KinectDepthModel::apply(const ImageF& metres, ImageF& out) const {
  if (!out.same_size(metres)) out = ImageF(metres.width(), metres.height());
  for (size_t i = 0; i < metres.size(); ++i) out[i] = table_(pipeline::kinect_metres_to_raw(metres[i], max_depth_m_));
}

match::GridParams grid_params(const pipeline::DaemonConfig& c) {
  match::GridParams p;
  p.cell = c.representation.cell_m;
  p.max_range = c.representation.range_m;
  p.z_min = c.representation.band_min_m;
  p.z_max = c.representation.band_max_m;
  p.free_needs_depth = c.representation.free_needs_depth;
  return p;
}

match::GridParams flow_grid_params(const pipeline::DaemonConfig& c) { return grid_params(c.for_pathway("flow-grid")); }

match::FlfParams flf_params(const pipeline::DaemonConfig& c) {
  match::FlfParams p;
  p.mag_thresh = c.representation.line_min_gradient;
  p.n_buckets = c.representation.line_buckets;
  p.min_length_px = c.representation.line_min_length_px;
  return p;
}

// ---------------------------------------------------------------------------------------------------
// FLF per-pixel stage as a GPU extension.

FlfExtension::FlfExtension(const match::FlfParams& params) : params_(params) { params_.validate(); }

void FlfExtension::setup(gpu::Context& ctx, const std::vector<pipeline::LevelSize>& sizes, uint32_t) {
  stage_.emplace(ctx, sizes.at(0).width, sizes.at(0).height);
}

void FlfExtension::record(gpu::CommandList& cmd, const pipeline::GpuFrame& frame) {
  stage_->record(cmd, frame.current->levels[0], stage_->max_width(), stage_->max_height(), params_);
  cmd.mark("flf");
}

void FlfExtension::collect(const pipeline::GpuFrame&, pipeline::GpuOutput& out) {
  stage_->read(out.output_of<LinePixels>());
}

// ---------------------------------------------------------------------------------------------------
// Grid pathways.

namespace {

match::GridMatchParams grid_match_params(const pipeline::DaemonConfig& c, bool tracking) {
  match::GridMatchParams p;
  p.max_rotation_deg = tracking ? c.matcher.grid_track_deg : c.matcher.rotation_range_deg;
  p.rotation_step_deg = c.matcher.rotation_step_deg;
  p.max_translation_m = tracking ? c.matcher.grid_track_m : c.matcher.grid_acquire_m;
  p.sigma_m = c.matcher.grid_sigma_m;
  p.unknown_score = c.matcher.grid_unknown_score;
  p.rival_radius_m = c.matcher.grid_rival_m;
  p.rival_rotation_deg = c.matcher.grid_rival_deg;
  return p;
}

// Current occupancy grid from the frame's metric depth (the sensor's, or the optic-flow depth map),
// matched against the goal's grid around the tracked prediction (or over the acquisition window
// without one).
enum class DepthInput { Sensor, Flow };

const char* pathway_of(DepthInput input) { return input == DepthInput::Flow ? "flow-grid" : "depth-grid"; }

match::GridMatchParams acquire_params(const pipeline::DaemonConfig& c, DepthInput input) {
  return grid_match_params(c.for_pathway(pathway_of(input)), false);
}

class GridPathwayMatcher final : public pipeline::Matcher, public pipeline::Pictured {
 public:
  GridPathwayMatcher(std::string name, DepthInput input, const pipeline::DaemonConfig& c,
                     const match::OccupancyGrid& goal, std::shared_ptr<GoalTracker> tracker,
                     const match::Advice* advice = nullptr, double refine_confidence = 0.0)
      : name_(std::move(name)), input_(input), gate_m_(c.controller.gate_m), gate_rad_(c.controller.gate_rad),
        obstacle_half_width_m_(c.controller.obstacle_half_width_m),
        camera_(c.camera.intrinsics), mount_(c.camera.mount), params_(grid_params(c.for_pathway(pathway_of(input)))),
        acquire_p_(acquire_params(c, input)), track_p_(grid_match_params(c.for_pathway(pathway_of(input)), true)),
        max_view_turn_rad_(deg2rad(acquire_params(c, input).max_rotation_deg)), tracker_(std::move(tracker)), goal_(goal),
        refine_confidence_(refine_confidence) {
    params_.validate();
    if (!advice) {
      set_goal(goal);
      return;
    }
    // Advice (match/advice.hpp): its outlines at each searched scale, with the advice's wide kernel.
    advice_ = *advice;
    scales_ = match::advice_scales();
    match::GridMatchParams a = acquire_p_, t = track_p_;
    a.sigma_m = t.sigma_m = std::max(a.sigma_m, match::kAdviceSigmaM);
    for (const double sc : scales_) {
      const match::OccupancyGrid g = match::advice_grid(*advice, goal.geo, sc);
      acquire_.emplace_back(g, a);
      track_.emplace_back(g, t);
    }
    chosen_ = scales_.size() / 2;
  }
  const char* name() const override { return name_.c_str(); }

  pipeline::MatchResult match(const pipeline::GpuOutput& f, const robot::RobotState& robot) override {
    tracker_->observe(robot);
    const bool flow = input_ == DepthInput::Flow;
    // The optic-flow depth belongs to an earlier frame (a keyframe) and comes again until the next
    // keyframe pair: each depth is matched once, at its own frame's time.
    const FlowDepthOutput* fd = flow ? f.output<FlowDepthOutput>() : nullptr;
    if (flow && !fd) return {};
    const pipeline::FrameStamp stamp = flow ? fd->stamp : f.stamp;
    if (flow && (stamp.id == 0 || stamp.id == last_depth_id_)) return {};
    last_depth_id_ = stamp.id;
    last_.reset();
    const ImageF& depth = flow ? fd->depth_m : f.sensor_depth_m;
    if (depth.empty() || !ensure_builder(flow ? fd->intrinsics : camera_.scaled(depth.width(), depth.height())))
      return {};
    const int64_t t_grid = parts().begin();
    auto grid = builder_->from_depth(depth);
    parts().end("grid", t_grid);
    if (!grid) return {};
    // The free path ahead goes with every grid, matched or not: the controller's obstacle stop.
    pipeline::MatchResult r;
    r.stamp = stamp;
    r.clear_ahead_m = grid->clear_ahead(obstacle_half_width_m_, kObstacleCells);
    r.freer_side = grid->freer_side(kFreerSideM);
    last_.emplace(std::move(*grid), r);
    const match::OccupancyGrid* current = &last_->first;
    if (current->occupied_count() == 0) return r;
    // Flow depth carried along a turn (turning in place measures none) is the old view's, rotated by
    // the egomotion, and its grid matches confidently but off: no match from it (FlowGridMatcher.
    // MarksMatchesOfCarriedDepth, ClosedLoop.FlowGridReachesTheGoalFromTurnedSweepStarts).
    if (flow && fd->carried_turn_rad > kMaxCarriedTurnRad) return r;
    // The global optimum over the acquisition window, every frame; with a tracked goal also the optimum
    // near its prediction. The tracked one is reported unless the global one lies elsewhere and is
    // clearly the better match: then it is reported, as a vote against the estimate (GoalTracker), so
    // that a wrong estimate is replaced once several views agree on another pose.
    const auto prediction = tracker_->goal_in_robot_at(stamp.t_ns);
    std::optional<match::GridMatch> near;
    if (prediction) {
      // Advice: the scales next to the chosen one as well, so the scale follows as the view grows.
      const size_t lo = chosen_ > 0 ? chosen_ - 1 : 0, hi = std::min(chosen_ + 1, track_.size() - 1);
      size_t best = chosen_;
      for (size_t i = lo; i <= hi; ++i)
        if (auto n = track_[i].match(*current, prediction->inverse()); n && (!near || n->score > near->score)) {
          near = std::move(*n);
          best = i;
        }
      chosen_ = best;
    }
    std::optional<match::GridMatch> m;
    if (flow && near) {
      // Flow depth aliases: a far view's wrong optimum can win by the margin on several views in a row,
      // so the flow pathway keeps to the tracked optimum once it has an estimate (no global search).
      // And a view turned further from the goal's than the acquisition's rotation range shares too
      // little with it to match right, however confident: no match then (the controller drives on
      // odometry; ClosedLoop.FlowGridReachesTheGoalFromTurnedSweepStarts).
      if (std::abs(near->goal_in_current.theta) > max_view_turn_rad_) return r;
      m = std::move(near);
    } else {
      // Without an estimate every scale of an advice goal; with one the chosen scale.
      std::optional<match::GridMatch> global;
      for (size_t i = 0; i < acquire_.size(); ++i) {
        if (prediction && i != chosen_) continue;
        if (auto g = acquire_[i].match(*current); g && (!global || g->score > global->score)) {
          global = std::move(*g);
          if (!prediction) chosen_ = i;
        }
      }
      if (!global) return r;
      m = std::move(*global);
      if (near) {
        const Pose2 d = near->goal_in_current.inverse() * m->goal_in_current;
        const bool elsewhere = std::hypot(d.x, d.y) > gate_m_ || std::abs(d.theta) > gate_rad_;
        if (!elsewhere || m->score <= near->score + kGlobalMargin || m->confidence < near->confidence) m = std::move(near);
      }
    }
    r.valid = true;
    r.carried = flow && (fd->carried_m > kFreshM || fd->carried_turn_rad > kFreshRad);
    r.goal_in_robot = m->goal_in_current;
    r.confidence = m->confidence;
    r.overlap = m->overlap;
    r.residual = 1.0 - m->score;
    last_->second = r;
    if (advice_) {
      fit_to_advice(*current, stamp, r);
      refine(*current, r, prediction);
    }
    return r;
  }

  // The last frame's grid, and the goal's grid at the pose this frame's match recovered.
  void add_pictures(pipeline::PictureInputs& in) const override {
    if (!last_) return;
    in.grid = &last_->first;
    in.goal_grid = &goal_;
    if (last_->second.valid) {
      in.goal_in_robot = last_->second.goal_in_robot;
      in.confidence = last_->second.confidence;
    }
  }

 private:
  // The builder tabulates rays for one depth image size: made again when the size changes (a source
  // whose depth differs from the camera's size); false when the camera cannot be scaled to it.
  bool ensure_builder(const Intrinsics& k) {
    const int w = k.width, h = k.height;
    if (builder_ && builder_->intrinsics().width == w && builder_->intrinsics().height == h) return true;
    if (failed_size_ == std::pair(w, h)) return false;
    try {
      builder_.emplace(k, mount_, params_);
      return true;
    } catch (const std::exception& e) {
      spdlog::warn("{}: no occupancy grid for {}x{} depth: {}", name_, w, h, e.what());
      failed_size_ = {w, h};
      return false;
    }
  }

  void set_goal(const match::OccupancyGrid& goal) {
    acquire_.clear(), track_.clear();
    acquire_.emplace_back(goal, acquire_p_);
    track_.emplace_back(goal, track_p_);
    scales_ = {1.0};
    chosen_ = 0;
    goal_ = goal;
  }

  // Advice: the grid match places the sketch by the outlines of one view and a whole scale step;
  // the sketch fitted to every occupied cell of the last kMapM metres of the approach (odometry frame)
  // from that placement averages the drawn objects' displacements (match::fit_advice). A fit that
  // leaves a direction unconstrained (one wall in view) or explains too little is not used.
  void fit_to_advice(const match::OccupancyGrid& current, const pipeline::FrameStamp& stamp, pipeline::MatchResult& r) {
    const auto odom = tracker_->odometry_at(stamp.t_ns);
    if (!odom) return;
    if (map_odom_) travelled_ += std::hypot(odom->x - map_odom_->x, odom->y - map_odom_->y);
    map_odom_ = *odom;
    const double cell = current.geo.cell;
    auto key = [cell](const Eigen::Vector2d& p) {
      return (int64_t(std::floor(p.x() / cell)) << 32) ^ (int64_t(std::floor(p.y() / cell)) & 0xffffffff);
    };
    for (const Eigen::Vector2d& p : current.occupied_points()) {
      const Eigen::Vector2d q = *odom * p;
      map_[key(q)] = MapCell{q, travelled_};
    }
    std::erase_if(map_, [&](const auto& kv) { return kv.second.at_m < travelled_ - kMapM; });
    if (!r.valid && !fit_) return;
    map_points_.clear();
    for (const auto& [k, c] : map_) map_points_.push_back(c.p);
    // From this frame's grid match where it has one, else from the last fit.
    const Pose2 guess = r.valid ? *odom * r.goal_in_robot : fit_->goal;
    const double scale = fit_ ? fit_->scale : scales_[chosen_];
    const auto f = match::fit_advice(*advice_, map_points_, guess, scale);
    if (!f || f->inliers < kFitMinInliers || f->conditioning < kFitMinConditioning) return;
    fit_ = f;
    r.valid = true;
    r.goal_in_robot = odom->inverse() * f->goal;
    r.confidence = std::max(r.confidence, f->inliers);
    if (last_) last_->second = r;
  }

  // An advice goal is refined with the robot's own view: once kRefineFrames confident matches in a
  // row of depth measured here (not carried) put the goal within kRefineM, the current grid at the
  // tracked estimate becomes the goal grid, matched from then on with the recorded-goal kernel.
  void refine(const match::OccupancyGrid& current, const pipeline::MatchResult& r, const std::optional<Pose2>& prediction) {
    const Pose2 at = prediction.value_or(r.goal_in_robot);
    const bool ok = prediction && r.confidence >= refine_confidence_ && !r.carried &&
                    std::hypot(at.x, at.y) <= kRefineM && std::abs(at.theta) <= deg2rad(kRefineDeg);
    refine_run_ = ok ? refine_run_ + 1 : 0;
    if (refine_run_ < kRefineFrames) return;
    spdlog::info("{}: advice goal refined with the view {:.2f} m from it (scale {:.2f}, confidence {:.2f})", name_,
                 std::hypot(at.x, at.y), scales_[chosen_], r.confidence);
    set_goal(match::regrid_to_goal(current, at, params_.geometry()));
    advice_.reset();
  }

  // Refinement (pathways' tests and docs/advice.md: `mrnav sim advice --bench`) within 1 m and 10 deg
  // of the goal, after 3 confident matches.
  static constexpr double kRefineM = 1.0, kRefineDeg = 10.0;
  static constexpr int kRefineFrames = 3;
  // The advice fit (docs/advice.md; `mrnav sim advice --bench`, development rooms, pins the three):
  // cells seen over the last 2 m of travel, at least half of them on an outline, and points spread
  // enough to fix the goal in both directions (a per-point eigenvalue; one wall alone gives ~0).
  static constexpr double kMapM = 2.0;
  static constexpr double kFitMinInliers = 0.5;
  static constexpr double kFitMinConditioning = 0.02;
  static constexpr double kMaxCarriedTurnRad = 10.0 * kPi / 180.0;  // flow depth turned this far unmeasured: no match
  static constexpr double kFreshM = 0.01, kFreshRad = 1.0 * kPi / 180.0;  // carried less: measured here
  static constexpr double kGlobalMargin = 0.02;  // normalised score by which the global optimum must win
  static constexpr double kFreerSideM = 2.0;     // how far ahead the sides are compared (obstacle turn)
  static constexpr int kObstacleCells = 3;        // occupied cells that make an obstacle (not one stray cell)

  std::string name_;
  DepthInput input_;
  double gate_m_, gate_rad_;
  double obstacle_half_width_m_;
  Intrinsics camera_;
  CameraMount mount_;
  match::GridParams params_;
  std::optional<match::GridBuilder> builder_;
  std::pair<int, int> failed_size_{0, 0};
  uint64_t last_depth_id_ = 0;  // the optic-flow depth last matched
  match::GridMatchParams acquire_p_, track_p_;
  std::vector<match::GridMatcher> acquire_, track_;  // one per scale (one for a recorded goal)
  std::vector<double> scales_;
  size_t chosen_ = 0;  // the scale of the last match
  double max_view_turn_rad_;  // flow: the largest turn between the current and the goal's view that is matched
  std::shared_ptr<GoalTracker> tracker_;
  match::OccupancyGrid goal_;  // a copy: the Goal may not outlive the matcher
  std::optional<match::Advice> advice_;  // until refined
  // The advice fit's map: occupied cells in the odometry frame, each with the path length at which it
  // was last seen; kept for kMapM metres of travel (odometry drifts little over that).
  struct MapCell {
    Eigen::Vector2d p;
    double at_m;
  };
  std::unordered_map<int64_t, MapCell> map_;
  std::vector<Eigen::Vector2d> map_points_;
  std::optional<Pose2> map_odom_;
  double travelled_ = 0.0;
  std::optional<match::AdviceFit> fit_;
  double refine_confidence_;
  int refine_run_ = 0;
  std::optional<std::pair<match::OccupancyGrid, pipeline::MatchResult>> last_;  // for the pictures
};

}  // namespace

NavPathway make_pathway(const std::string& name, const pipeline::DaemonConfig& config, const Goal& goal) {
  check_pathway(name);
  NavPathway p;
  p.name = name;
  p.tracker = std::make_shared<GoalTracker>();
  double residual = std::numeric_limits<double>::quiet_NaN();
  // The pathway's own values of [controller], [matcher] and [representation] ([controller.flow-grid] etc.).
  const pipeline::DaemonConfig pc = config.for_pathway(name);
  ControllerParams cp = controller_params(pc);
  if (name == "depth-grid" || name == "flow-grid") {
    const GoalGrid* g = goal.grid(name);
    if (!g)
      throw InputError(fmt::format("goal {}: has no occupancy grid for the {} pathway (it has: {})",
                                   goal.name(), name, goal.pathways()));
    const bool flow = name == "flow-grid";
    const match::Advice* advice = goal.advice ? &*goal.advice : nullptr;
    p.parts.matcher = std::make_unique<GridPathwayMatcher>(
        name, flow ? DepthInput::Flow : DepthInput::Sensor, config, g->grid, p.tracker, advice,
        pc.matcher.min_confidence);
    if (flow) p.parts.gpu.push_back(std::make_unique<FlowGridExtension>(config));
    residual = g->residual;
  } else {
    Goal with_lines;
    const Goal* lg = &goal;
    if (!goal.lines && goal.advice) {
      // Sketch or landmark advice: its edges as the camera would see them from the goal.
      with_lines = goal;
      const Intrinsics k = config.camera.intrinsics.scaled(config.pipeline.shape.width, config.pipeline.shape.height);
      with_lines.lines = advice_lines(*goal.advice, k, config.camera.mount);
      with_lines.intrinsics = k;
      if (with_lines.lines->lines.lines.empty()) with_lines.lines.reset();
      lg = &with_lines;
    }
    if (!lg->lines)
      throw InputError(fmt::format("goal {}: has no lines for the line pathway (it has: {})", goal.name(),
                                   goal.pathways()));
    p.parts.matcher = make_line_matcher(pc, *lg, p.tracker);
    p.parts.gpu.push_back(std::make_unique<FlfExtension>(flf_params(pc)));
    residual = lg->lines->residual;
  }
  auto controller = std::make_unique<GoToPoseController>(cp, p.tracker, residual);
  p.controller = controller.get();
  p.parts.controller = std::move(controller);
  return p;
}

std::vector<std::unique_ptr<pipeline::GpuExtension>> all_gpu_extensions(const pipeline::DaemonConfig& config) {
  std::vector<std::unique_ptr<pipeline::GpuExtension>> e;
  e.push_back(std::make_unique<FlfExtension>(flf_params(config)));
  e.push_back(std::make_unique<FlowGridExtension>(config));
  return e;
}

Goal goal_from_frames(const pipeline::DaemonConfig& config, const pipeline::GpuOutput& first,
                      const pipeline::GpuOutput* second) {
  Goal g;
  g.intrinsics = first.intrinsics;
  g.mount = config.camera.mount;
  if (!first.sensor_depth_m.empty()) {
    const ImageF& d = first.sensor_depth_m;
    const match::GridBuilder b(config.camera.intrinsics.scaled(d.width(), d.height()), config.camera.mount,
                               grid_params(config));
    auto grid = b.from_depth(d);
    if (!grid) throw Error(fmt::format("goal: no occupancy grid from the depth: {}", grid.error()));
    if (grid->occupied_count() == 0) {
      spdlog::warn("goal: the depth shows nothing in the height band within {:g} m: no depth-grid goal",
                   config.representation.range_m);
    } else {
      g.depth_grid = GoalGrid{std::move(*grid)};
    }
  }
  if (const auto* fd = first.output<FlowDepthOutput>(); fd && !fd->depth_m.empty()) {
    // The optic-flow depth of the goal view: only where the robot drove up to the goal (the depth of a
    // standing camera is empty).
    // With goal_depth_spread each cell carries its depth's spread: the matcher widens far, uncertain
    // cells along their rays (docs/pathways/flow-grid.md, "In generated rooms").
    const match::GridBuilder b(fd->intrinsics, config.camera.mount, flow_grid_params(config));
    auto grid = config.for_pathway("flow-grid").representation.goal_depth_spread
                    ? b.from_depth_with_spread(fd->depth_m, fd->depth_sigma_m)
                    : b.from_depth(fd->depth_m);
    if (grid && grid->occupied_count() > 0) g.flow_grid = GoalGrid{std::move(*grid)};
    else spdlog::warn("goal: no optic-flow depth at the goal (drive up to it to record one): no flow-grid goal");
  }
  if (const auto* lp = first.output<LinePixels>(); lp && !lp->label.empty()) {
    GoalLines gl;
    gl.lines.lines = detect_goal_lines(config, first);
    gl.lines.width = first.width, gl.lines.height = first.height;
    // Where the frame has depth, each line's ends in 3D (the depth image scaled to the frame if need be).
    if (!first.sensor_depth_m.empty()) gl.end_depths = line_end_depths(gl.lines.lines, first.sensor_depth_m, first.width, first.height);
    if (gl.lines.lines.size() < 4) spdlog::warn("goal: only {} lines in the view: no line goal", gl.lines.lines.size());
    else g.lines = std::move(gl);
  }
  if (!g.depth_grid && !g.flow_grid && !g.lines) throw Error("goal: the frame gave no representation (no depth, no lines)");
  if (second) {
    // The residual of a re-capture at the goal: what the stop rule's "as low as at the goal" means.
    for (const std::string name : {"depth-grid", "flow-grid", "lines"}) {
      const GoalGrid* grid = g.grid(name);
      if (name == "lines" ? !g.lines : !grid) continue;
      NavPathway p = make_pathway(name, config, g);
      robot::RobotState still;
      const pipeline::MatchResult m = p.parts.matcher->match(*second, still);
      const double r = m.valid ? m.residual : std::numeric_limits<double>::quiet_NaN();
      if (name == "lines") g.lines->residual = r;
      else (name == "depth-grid" ? g.depth_grid : g.flow_grid)->residual = r;
    }
  }
  return g;
}

Goal record_goal(const pipeline::DaemonConfig& config, const Clock& clock, int frames) {
  if (frames < 2) throw InputError(fmt::format("record goal: {} frames: expected at least 2", frames));
  gpu::Context ctx(pipeline::gpu_options(config));
  const std::unique_ptr<pipeline::FrameSource> source = pipeline::open_source(config.source, clock);
  spdlog::info("record goal: source {}", source->describe());
  pipeline::FrameStep frame_step(ctx, config.pipeline.shape, config.camera.intrinsics,
                              pipeline::Pathway{.gpu = all_gpu_extensions(config)}, clock);
  pipeline::Frame f;
  std::vector<pipeline::GpuOutput> out(2);
  ImageU8 view;
  constexpr int kTimeoutMs = 2000, kMaxTimeouts = 5;
  int got = 0, timeouts = 0;
  while (got < frames) {
    const pipeline::CaptureResult c = source->capture(f, kTimeoutMs);
    if (c.status == pipeline::CaptureStatus::Timeout || c.status == pipeline::CaptureStatus::NoDevice) {
      if (++timeouts >= kMaxTimeouts)
        throw Error(fmt::format("record goal: {}: no frame within {} s{}{}", source->describe(),
                                kTimeoutMs * kMaxTimeouts / 1000, c.message.empty() ? "" : ": ", c.message));
      continue;
    }
    if (c.status == pipeline::CaptureStatus::Error) {
      spdlog::warn("record goal: {}", c.message);
      continue;
    }
    if (c.status == pipeline::CaptureStatus::End) break;
    timeouts = 0;
    std::swap(out[0], out[1]);
    if (auto r = frame_step.process(f, out[1], nullptr); !r) throw Error(fmt::format("record goal: {}", r.error()));
    ++got;
    if (got == frames - 1 && (f.format == vision::PixelFormat::Grey || f.format == vision::PixelFormat::Yuyv)) {
      // The goal image: the grey (or the luma of YUYV) at the source's size.
      const int step = f.format == vision::PixelFormat::Grey ? 1 : 2;
      view = ImageU8(f.width, f.height);
      for (int y = 0; y < f.height; ++y)
        for (int x = 0; x < f.width; ++x) view(x, y) = f.pixels[size_t(y) * size_t(f.row_bytes) + size_t(x * step)];
    }
  }
  if (got < 2)
    throw Error(fmt::format("record goal: {}: {} frame{} before the end of the source, expected at least 2",
                            source->describe(), got, got == 1 ? "" : "s"));
  Goal g = goal_from_frames(config, out[0], &out[1]);
  g.view = std::move(view);
  return g;
}

pipeline::Pathway pathway_for_goal(const pipeline::DaemonConfig& config) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(config.goal.file, ec))
    throw InputError(fmt::format("goal {}: no such file", config.goal.file));
  const Goal goal = load_goal(config.goal.file, config.representation.cell_m);
  pipeline::Pathway p = make_pathway(config.pipeline.pathway, config, goal).parts;
  spdlog::info("goal loaded: {} (pathway {}, matcher {}, controller {})", config.goal.file, config.pipeline.pathway,
               p.matcher->name(), p.controller->name());
  return p;
}

}  // namespace mrnav::pathways
