#include "mrnav/pathways/flow_grid.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <cstring>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/ego/bases.hpp"
#include "mrnav/ego/pipeline.hpp"
#include "mrnav/gpu/buffer.hpp"
#include "mrnav/gpu/commands.hpp"
#include "mrnav/match/grid.hpp"
#include "mrnav/pathways/pathways.hpp"
#include "mrnav/vision/image_ops.hpp"
#include "mrnav/vision/tvl1.hpp"

namespace mrnav::pathways {

vision::TvL1Params flow_params(const pipeline::DaemonConfig& config) {
  const auto& f = config.flow;
  vision::TvL1Params p = vision::TvL1Params::preset(f.preset);
  if (f.zoom) p.zoom = *f.zoom;
  p.lambda = f.lambda;
  if (f.tau) p.tau = *f.tau;
  if (f.theta) p.theta = *f.theta;
  if (f.epsilon) p.epsilon = *f.epsilon;
  if (f.scales) p.scales = *f.scales;
  if (f.warps) p.warps = {*f.warps};
  if (f.iterations) p.iterations = {*f.iterations};
  if (f.median) p.median_radius = *f.median;
  p.texture = f.texture;
  p.normalize = false;  // a stream's frames share one grey scale
  p.validate();
  return p;
}

namespace {

ego::PipelineParams ego_params(const pipeline::DaemonConfig& c) {
  ego::PipelineParams p;
  p.method = c.ego.method == "two-view" ? ego::MotionMethod::TwoView : ego::MotionMethod::Flow;
  p.estimate_both = false;  // the frame path runs only the estimate it uses
  p.gradient_fallback = false;  // every pair after the first has its flow: no image pyramids
  const ego::Robust robust = c.ego.robust == "tukey" ? ego::Robust::Tukey
                             : c.ego.robust == "huber" ? ego::Robust::Huber
                                                       : ego::Robust::LeastSquares;
  p.gradients.robust = robust;
  p.flow_fit.robust = robust;
  if (c.ego.irls_iterations > 0) p.flow_fit.iterations = c.ego.irls_iterations;
  p.fused_basis = c.ego.fusion;
  // The depth map at the depth grid's resolution (160x120 at 320x240): an occupancy cell 8 m away is
  // one pixel of it, so a coarser map would leave far cells with a single vote.
  p.depth.lowres_factor = 1;
  p.depth.lowres_min_valid = 1;
  // The flow fit's solves on the GPU: a keyframe's fit, subtraction and depth go into the frame's one
  // command buffer (record()), read back after its fence (collect()). Two-view solves on the CPU, after
  // the frame's fence, on the flow left on the device.
  p.gpu_solve = p.method == ego::MotionMethod::Flow;
  return p;
}

// Robot odometry over the last few seconds: SIP poses with their velocities, interpolated between
// SIPs and extrapolated (constant twist) up to kExtrapolateNs past the newest.
class OdometryHistory {
 public:
  void observe(const robot::RobotState& s) {
    if (s.sips == 0 || s.sips == last_sips_) return;
    last_sips_ = s.sips;
    samples_[count_ % kSize] = s;
    ++count_;
  }
  std::optional<Pose2> at(int64_t t) const {
    if (count_ == 0) return std::nullopt;
    const size_t n = std::min(count_, kSize);
    const robot::RobotState& newest = samples_[(count_ - 1) % kSize];
    if (t >= newest.t_ns) {
      const double dt = double(t - newest.t_ns) * 1e-9;
      if (dt > kExtrapolateNs * 1e-9) return std::nullopt;
      const Pose2& p = newest.odometry;
      const double th = p.theta + 0.5 * newest.w_radps * dt;  // midpoint heading of the arc
      return Pose2{p.x + newest.v_mps * dt * std::cos(th), p.y + newest.v_mps * dt * std::sin(th),
                   wrap_angle(p.theta + newest.w_radps * dt)};
    }
    for (size_t k = 1; k < n; ++k) {
      const robot::RobotState& b = samples_[(count_ - k) % kSize];
      const robot::RobotState& a = samples_[(count_ - k - 1) % kSize];
      if (t < a.t_ns) continue;
      const double s = b.t_ns > a.t_ns ? double(t - a.t_ns) / double(b.t_ns - a.t_ns) : 1.0;
      const Pose2& pa = a.odometry;
      const Pose2& pb = b.odometry;
      return Pose2{pa.x + s * (pb.x - pa.x), pa.y + s * (pb.y - pa.y), wrap_angle(pa.theta + s * wrap_angle(pb.theta - pa.theta))};
    }
    return std::nullopt;  // older than the history
  }

 private:
  static constexpr size_t kSize = 64;                  // 6.4 s of SIPs at 10 per second
  static constexpr int64_t kExtrapolateNs = 500'000'000;  // a SIP is due every 100 ms
  std::array<robot::RobotState, kSize> samples_{};
  size_t count_ = 0;
  uint64_t last_sips_ = 0;
};

// Which fused pixels may count as obstacles. A point's height above the floor comes from its depth,
// and a floor pixel whose depth is too short by a fraction e sits at e times the camera height above the
// floor: with the camera 0.4 m up, 40% short puts it in a 0.15 m band, and near the focus of expansion
// flow depth is that poor. So a pixel counts only where its height is in the band at both ends of its
// kSigmas interval of inverse depth (rho +- k sigma): confidently off the floor, not only on average.
//
// And flow smooths across occlusion boundaries, so the depth there lies between the near and the far
// surface: points in the air behind every edge, in the band, that an occupancy grid would take for
// obstacles. A pixel is kept only where its four neighbours are kept and within kEdgeRel of it
// (relative); this also drops isolated pixels.
constexpr double kSigmas = 2.0;
// Shortest camera displacement between two frames that measures depth: half the keyframe distance
// (7.5 cm by default), at least 1 cm (a tenth of a pixel of flow for a point 3 m away 30 degrees off the
// axis at 320x240). The keyframes that time or a turn starts come with shorter baselines: they carry
// the fused depth along but do not measure, since depth from a short baseline is noise that the fusion
// would carry (FlowGrid.MetricObstacleDepthAgreesWithTheTruth, ClosedLoop.FlowGridReachesTheGoal*).
double min_baseline_m(const pipeline::DaemonConfig& c) { return std::max(0.01, 0.5 * c.ego.keyframe_m); }
constexpr float kEdgeRel = 0.05f;

// Beside each kept pixel's depth, its standard deviation from the fused inverse depth's variance:
// z = 1 / rho, so sigma_z = sigma_rho / rho^2 (first order), 0 where no depth.
void obstacle_depth(const ego::DepthState& state, const Intrinsics& k, const CameraMount& mount,
                    const ego::Confident& confident, double band_lo, double band_hi, ImageF& scratch, ImageF& out,
                    ImageF& sigma_out) {
  const int w = k.width, h = k.height;
  if (scratch.width() != w || scratch.height() != h) scratch = ImageF(w, h);
  if (out.width() != w || out.height() != h) out = ImageF(w, h);
  if (sigma_out.width() != w || sigma_out.height() != h) sigma_out = ImageF(w, h);
  const Eigen::Isometry3d t = mount.robot_from_camera();
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const Eigen::Vector4f& e = state[size_t(y) * w + x];
      float z = 0.0f;
      if (confident(e)) {
        const double rho = e[0], sigma = std::sqrt(std::max(0.0f, e[1]));
        const double near_z = 1.0 / (rho + kSigmas * sigma);
        const double far_z = rho > kSigmas * sigma ? 1.0 / (rho - kSigmas * sigma) : 1e6;
        const Eigen::Vector3d ray = k.ray(x, y);
        const double h_near = (t * (near_z * ray)).z(), h_far = (t * (far_z * ray)).z();
        if (std::min(h_near, h_far) >= band_lo && std::max(h_near, h_far) <= band_hi) z = float(1.0 / rho);
      }
      scratch(x, y) = z;
    }
  }
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const float z = scratch(x, y);
      bool keep = z > 0.0f && x > 0 && y > 0 && x + 1 < w && y + 1 < h;
      if (keep) {
        for (const float n : {scratch(x - 1, y), scratch(x + 1, y), scratch(x, y - 1), scratch(x, y + 1)})
          keep = keep && n > 0.0f && std::abs(n - z) <= kEdgeRel * z;
      }
      out(x, y) = keep ? z : 0.0f;
      const Eigen::Vector4f& e = state[size_t(y) * w + x];
      sigma_out(x, y) = keep ? std::sqrt(std::max(0.0f, e[1])) * z * z : 0.0f;
    }
  }
}

}  // namespace

struct FlowGridExtension::State {
  State(gpu::Context& c, int w, int h, const vision::TvL1Params& fp, const CameraFile& camera, ego::Bases bases,
        const ego::PipelineParams& ep)
      : ctx(c), ops(c), flow(c, ops, w, h, fp), pipe(c, ops, camera, std::move(bases), ep) {}
  gpu::Context& ctx;
  vision::ImageOps ops;
  vision::TvL1Flow flow;  // its u() and v() go to the egomotion and depth stage in place
  ego::EgoPipeline pipe;
  bool have_flow = false;  // TV-L1 has made a pair's flow (flow() downloads it)
  bool pair = false;  // this frame's record() recorded a flow
  bool key = false;   // this frame is a keyframe (its record() ran the flow)
  // What record() recorded of the egomotion and depth stage for collect(): whether a pair, or the error.
  std::optional<gpu::Result<bool>> recorded;
  std::optional<ego::PairExtras> pending;  // without the GPU solve: the pair collect() pushes
  bool last_metric = false;  // the recorded pair's scale from odometry, and its displacement
  double last_distance = 0;
  int64_t previous_t_ns = 0;  // the last keyframe's capture time
  OdometryHistory odometry;
  // Keyframes: the last one (its stamp and camera pose), the frame the depth belongs to (the first of
  // the last pair), and the previous frame's pose (to see the robot come to rest).
  bool have_key = false;
  pipeline::FrameStamp key_stamp, depth_stamp;
  std::optional<Pose2> key_pose, depth_pose, previous_pose;
  std::optional<Pose2> measured_pose;  // the camera pose where the depth was last measured (not only carried)
  ImageF depth, depth_sigma;        // the last keyframe pair's outputs, handed out until the next
  std::vector<float> columns;
  bool warned = false;
  CameraMount mount;
  match::GridParams band;  // the flow-grid pathway's obstacle height band
  ImageF scratch;
};

FlowGridExtension::FlowGridExtension(const pipeline::DaemonConfig& config)
    : config_(config), flow_params_(flow_params(config)) {}

FlowGridExtension::~FlowGridExtension() = default;

void FlowGridExtension::setup(gpu::Context& ctx, const std::vector<pipeline::LevelSize>& sizes, uint32_t) {
  const int w = sizes.at(0).width, h = sizes.at(0).height;
  CameraFile camera;
  camera.intrinsics = config_.camera.intrinsics.scaled(w, h);
  camera.mount = config_.camera.mount;
  ego::Bases bases = config_.ego.bases.empty() ? ego::prior_bases(camera.intrinsics, camera.mount)
                                               : ego::load_bases(config_.ego.bases, camera.intrinsics);
  impl_ = std::make_unique<State>(ctx, w, h, flow_params_, camera, std::move(bases), ego_params(config_));
  impl_->mount = camera.mount;
  impl_->band = flow_grid_params(config_);
  spdlog::info("flow-grid: TV-L1 {}x{} (preset {}), egomotion from the flow, scale from {}", w, h,
               config_.flow.preset, config_.ego.scale == "odometry" ? "odometry" : "the bases");
}

bool FlowGridExtension::is_keyframe(const pipeline::GpuFrame& frame) {
  State& s = *impl_;
  if (frame.robot) s.odometry.observe(*frame.robot);
  const std::optional<Pose2> pose = s.odometry.at(frame.stamp.t_ns);
  const std::optional<Pose2> previous = s.previous_pose;
  s.previous_pose = pose;
  const auto& e = config_.ego;
  if (!s.have_key || !pose || !s.key_pose || (e.keyframe_m <= 0 && e.keyframe_deg <= 0 && e.keyframe_s <= 0))
    return true;
  // The camera's displacement: its position on the robot moves with the robot's turn as well.
  const Eigen::Vector2d mount(s.mount.forward, 0.0);
  auto moved = [&](const Pose2& a, const Pose2& b) { return ((b * mount) - (a * mount)).norm(); };
  auto turned = [](const Pose2& a, const Pose2& b) { return std::abs(wrap_angle(b.theta - a.theta)); };
  if (e.keyframe_s > 0 && ns_to_s(frame.stamp.t_ns - s.key_stamp.t_ns) >= e.keyframe_s) return true;
  if (e.keyframe_m > 0 && moved(*s.key_pose, *pose) >= e.keyframe_m) return true;
  if (e.keyframe_deg > 0 && rad2deg(turned(*s.key_pose, *pose)) >= e.keyframe_deg) return true;
  // Come to rest: keyframes until the depth belongs to this pose (the pair of a keyframe here with the
  // last one, then a pair here with no motion, which keeps the depth in this frame's view).
  const bool resting = previous && moved(*previous, *pose) < kRestM && turned(*previous, *pose) < deg2rad(kRestDeg);
  return resting && (!s.depth_pose || moved(*s.depth_pose, *pose) >= kRestM ||
                     turned(*s.depth_pose, *pose) >= deg2rad(kRestDeg));
}

void FlowGridExtension::record(gpu::CommandList& cmd, const pipeline::GpuFrame& frame) {
  State& s = *impl_;
  const gpu::Buffer& level0 = frame.current->levels[0];
  s.key = is_keyframe(frame);
  s.pair = false;
  s.recorded.reset();
  s.pending.reset();
  if (!s.key) return;  // collect() hands out the last keyframe pair's depth again
  // The flow stays on the device, and the egomotion and depth stage reads it in the same command buffer.
  s.pair = s.flow.record_frame(cmd, level0);  // marks "pyramid" (its own) and "flow"
  ego::PairExtras extras;
  s.last_metric = false;
  s.last_distance = 0.0;
  if (s.pair) {
    extras.flow_u = &s.flow.u();
    extras.flow_v = &s.flow.v();
    s.have_flow = true;
    if (config_.ego.scale == "odometry") {
      const auto a = s.odometry.at(s.previous_t_ns);
      const auto b = s.odometry.at(frame.stamp.t_ns);
      if (a && b) {
        // The camera's displacement: its position on the robot moves with the robot's turn as well.
        const Eigen::Vector2d mount(s.mount.forward, 0.0);
        extras.distance = ((*b) * mount - (*a) * mount).norm();
        s.last_metric = true;
        s.last_distance = *extras.distance;
        // A baseline this short measures nothing at the grid's range (and the odometry's extrapolation
        // error is a large part of it while the robot starts, stops or turns in place): keep the depth.
        if (*extras.distance < min_baseline_m(config_)) extras.measure_depth = false;
      }
    }
  }
  s.previous_t_ns = frame.stamp.t_ns;
  // The egomotion and depth stage records behind the flow: its GPU time is the frame's stages
  // ("egomotion", "rotational subtraction", ...), its recording part of the frame's "record", and its
  // read-back in collect() the profile's "ego+depth host".
  if (s.pipe.params().gpu_solve) s.recorded = s.pipe.record_pair(cmd, extras);
  else s.pending = extras;
}

void FlowGridExtension::collect(const pipeline::GpuFrame& frame, pipeline::GpuOutput& out) {
  State& s = *impl_;
  if (!s.key) {
    last_ = {};
    hand_out(out);
    return;
  }
  last_ = {};
  last_.pair = s.pair;
  last_.keyframe = true;
  last_.metric_from_odometry = s.last_metric;
  last_.distance_m = s.last_distance;
  // The pair's depth belongs to its first frame, the last keyframe.
  const pipeline::FrameStamp pair_first = s.key_stamp;
  const std::optional<Pose2> pair_first_pose = s.key_pose;
  s.have_key = true;
  s.key_stamp = frame.stamp;
  s.key_pose = s.previous_pose;

  const int64_t t_finish = parts().begin();
  const gpu::Result<bool> recorded = s.recorded.value_or(gpu::Result<bool>{false});
  gpu::Result<std::optional<ego::PairResult>> r =
      s.pending  ? s.pipe.push(*s.pending)
      : recorded ? gpu::Result<std::optional<ego::PairResult>>{*recorded ? std::optional{s.pipe.finish_pair()}
                                                                          : std::nullopt}
                 : std::unexpected(recorded.error());
  const double push_ms = parts().enabled() ? ns_to_ms(monotonic_ns() - t_finish) : 0.0;
  if (!r) {
    if (!s.warned) spdlog::warn("flow-grid: the egomotion and depth stage failed: {}", r.error().what);
    s.warned = true;
    s.depth = ImageF();
    s.depth_sigma = ImageF();
    s.columns.clear();
    s.depth_stamp = {};
    s.depth_pose.reset();
    s.measured_pose.reset();
    hand_out(out);
    return;
  }
  if (!*r) {  // the first frame: no pair yet
    hand_out(out);
    return;
  }
  if (*r) {
    const ego::PairResult& p = **r;
    last_.depth_updated = p.depth_updated;
    if (p.depth_updated) s.measured_pose = pair_first_pose;
    // Egomotion's GPU passes: from the image gradients and/or the flow fit with its epipolar refinement.
    const double ego_gpu_ms = p.ego_gpu_ms + (p.flow ? p.flow->gpu_ms : 0.0);
    double gpu_ms = ego_gpu_ms;
    if (ego_gpu_ms > 0) out.gpu_stages.push_back({"egomotion", ego_gpu_ms});
    for (const auto& t : p.depth_stages) out.gpu_stages.push_back(t), gpu_ms += t.gpu_ms;
    if (parts().enabled()) parts().add("ego+depth host", std::max(0.0, push_ms - gpu_ms));
    out.gpu_ms = 0.0;
    for (const auto& t : out.gpu_stages) out.gpu_ms += t.gpu_ms;
  }
  const ego::DepthOutputs o = s.pipe.depth().outputs();
  obstacle_depth(s.pipe.depth().fused_copy(), s.pipe.depth().intrinsics(), s.mount, s.pipe.depth().params().confident,
                 s.band.z_min, s.band.z_max, s.scratch, s.depth, s.depth_sigma);
  s.columns.resize(o.columns.size());
  for (size_t i = 0; i < o.columns.size(); ++i) {
    // GridBuilder's column convention: forward distance from the camera along the robot's x axis.
    const Eigen::Vector4f& c = o.columns[i];
    s.columns[i] = c[0] > 0.0f ? std::max(0.0f, c[1] - float(s.mount.forward)) : 0.0f;
  }
  s.depth_stamp = pair_first;
  s.depth_pose = pair_first_pose;
  hand_out(out);
}

void FlowGridExtension::hand_out(pipeline::GpuOutput& out) const {
  const State& s = *impl_;
  FlowDepthOutput& o = out.output_of<FlowDepthOutput>();
  o.depth_m = s.depth;  // same size every time: the copy reuses the output's storage
  o.depth_sigma_m = s.depth_sigma;
  o.intrinsics = s.pipe.depth().intrinsics();
  o.column_depth_m = s.columns;
  o.stamp = s.depth_stamp;
  const bool known = s.depth_pose && s.measured_pose;
  o.carried_turn_rad = known ? std::abs(wrap_angle(s.depth_pose->theta - s.measured_pose->theta)) : 0.0;
  o.carried_m = known ? (s.depth_pose->translation() - s.measured_pose->translation()).norm() : 0.0;
}

void FlowGridExtension::add_pictures(pipeline::PictureInputs& in) const {
  if (!last_.pair) return;
  pictures_.flow = flow();
  pictures_.translational = translational_flow();
  pictures_.inverse_depth = inverse_depth();
  in.flow = &pictures_.flow;
  in.translational_flow = &pictures_.translational;
  if (!pictures_.inverse_depth.empty()) {
    in.inverse_depth = &pictures_.inverse_depth;
    in.inverse_depth_what = "fused inverse depth (optic flow)";
  }
}

FlowField FlowGridExtension::flow() const {
  if (!impl_ || !impl_->have_flow) return FlowField();
  FlowField f(impl_->flow.width(), impl_->flow.height());
  gpu::download(impl_->ctx, impl_->flow.u(), f.u.pixels());
  gpu::download(impl_->ctx, impl_->flow.v(), f.v.pixels());
  return f;
}

FlowField FlowGridExtension::translational_flow() const {
  return impl_ ? impl_->pipe.depth().translational_flow() : FlowField();
}

ImageF FlowGridExtension::inverse_depth() const {
  if (!impl_) return ImageF();
  const ImageF depth = impl_->pipe.depth().fused_depth();
  ImageF rho(depth.width(), depth.height());
  for (size_t i = 0; i < depth.size(); ++i) rho[i] = depth[i] > 0.0f ? 1.0f / depth[i] : 0.0f;
  return rho;
}

}  // namespace mrnav::pathways
