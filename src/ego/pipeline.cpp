#include "mrnav/ego/pipeline.hpp"

#include <cmath>
#include <cstring>
#include <ctime>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/ego/sequence.hpp"

namespace mrnav::ego {

const char* to_string(MotionMethod m) {
  switch (m) {
    case MotionMethod::Flow: return "flow";
    case MotionMethod::TwoView: return "two-view";
    case MotionMethod::Gradients: return "gradients";
  }
  return "?";
}

EgoEstimate to_ego_estimate(const TwoViewEstimate& t) {
  EgoEstimate e;
  e.motion = t.motion;
  // (t, omega) order; the direction's tangent covariance is not a covariance of t and stays out.
  e.covariance.bottomRightCorner<3, 3>() = t.covariance.topLeftCorner<3, 3>();
  e.residual = t.sigma_px;
  e.sigma = t.sigma_px;
  e.inlier_share = t.inlier_share;
  e.valid_share = 1.0;
  e.passes = t.iterations;
  e.condition = 1.0;
  if (t.flags & kTwoViewFewPoints) e.flags |= kFlagFewPixels;
  if (t.flags & kTwoViewNoInit) e.flags |= kFlagIllConditioned;
  if (!t.has_direction()) e.flags |= kFlagNoTranslation;
  if (t.flags & kTwoViewNotConverged) e.flags |= kFlagNotConverged;
  if (!e.degenerate()) {
    e.rotation_confidence = t.inlier_share;
    e.confidence = t.has_direction() ? t.inlier_share : 0.0;
  }
  return e;
}

const char* to_string(ScaleSource s) {
  switch (s) {
    case ScaleSource::None: return "none";
    case ScaleSource::Prior: return "prior";
    case ScaleSource::Learned: return "learned";
    case ScaleSource::Depth: return "depth";
    case ScaleSource::Odometry: return "odometry";
  }
  return "?";
}

namespace {

// DepthParams are given in full-resolution pixels; the depth grid's pixels are `stride` times larger.
DepthParams on_grid(DepthParams p, int stride) {
  p.sigma_flow /= stride;
  p.a_min /= stride;
  return p;
}

ScaleSource scale_of(const Bases& b) {
  if (!b.metric) return ScaleSource::None;
  switch (b.source) {
    case BasisSource::Prior: return ScaleSource::Prior;
    case BasisSource::Learned: return ScaleSource::Learned;
    case BasisSource::Depth: return ScaleSource::Depth;
  }
  return ScaleSource::None;
}

double ms_since(int64_t t0) { return double(monotonic_ns() - t0) * 1e-6; }

int64_t cpu_ns() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return int64_t(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}
double cpu_ms_since(int64_t t0) { return double(cpu_ns() - t0) * 1e-6; }

void copy_in(gpu::Context& ctx, gpu::Buffer& dst, const ImageF& img) { gpu::upload(ctx, dst, img.data(), img.bytes()); }

// Unknown flow as 1e10 (not NaN): the grid's resampling weighs neighbours by 0, and 0 * NaN is NaN.
void copy_flow_in(gpu::Context& ctx, gpu::Buffer& dst, const ImageF& img, std::vector<float>& scratch) {
  scratch.assign(img.pixels().begin(), img.pixels().end());
  for (auto& v : scratch)
    if (v != v) v = 1e10f;
  gpu::upload(ctx, dst, scratch.data(), scratch.size() * sizeof(float));
}

// What is wrong with the flow a pair brings (a CPU field or both device buffers), or null.
const char* flow_inputs_error(const PairExtras& e) {
  if (e.flow && (e.flow_u || e.flow_v)) return "ego pipeline: a pair's flow is a CPU field or device buffers, not both";
  if (!e.flow_u != !e.flow_v) return "ego pipeline: a pair's device flow needs both its u and v buffers";
  return nullptr;
}

}  // namespace

EgoPipeline::EgoPipeline(gpu::Context& ctx, const vision::ImageOps& ops, const CameraFile& camera, Bases bases,
                         const PipelineParams& params)
    : ctx_(ctx), ops_(ops), camera_(camera), depth_camera_(subsampled_camera(camera, params.depth_stride)),
      bases_(std::move(bases)), depth_rho_(subsample(bases_.rho, params.depth_stride)), params_(params),
      pyramid_{ImagePyramid(ctx, ops, camera.intrinsics.width, camera.intrinsics.height, params.pyramid),
               ImagePyramid(ctx, ops, camera.intrinsics.width, camera.intrinsics.height, params.pyramid)},
      ego_(ctx, ops, camera.intrinsics, pyramid_[0].geometry(), params.gradients),
      fit_(ctx, ops, depth_camera_.intrinsics,
           {{depth_camera_.intrinsics.width, depth_camera_.intrinsics.height, 1.0, 1.0}}, params.flow_fit,
           params.gpu_solve),
      depth_(ctx, depth_camera_, depth_rho_, on_grid(params.depth, params.depth_stride), params.gpu_solve),
      ring_(ctx, 1, 16, 256) {
  if (params.depth_stride != 1 && params.depth_stride != 2) throw InputError("ego pipeline: depth stride is 1 or 2");
  if (params.gpu_solve && (params.method != MotionMethod::Flow || params.estimate_both || params.gradient_fallback))
    throw InputError("ego pipeline: the GPU solve is for method flow without estimate_both and gradient_fallback");
  const auto& k = camera.intrinsics;
  if (bases_.rho.width() != k.width || bases_.rho.height() != k.height)
    throw InputError(fmt::format("ego pipeline: bases are {}x{}, the camera {}x{}", bases_.rho.width(),
                                 bases_.rho.height(), k.width, k.height));
  ego_.set_basis(bases_.rho);
  fit_.set_basis(depth_rho_);
  static_translation_ = ego_.has_translation();
  const auto& g = depth_camera_.intrinsics;
  frame_ = gpu::Buffer(ctx, vision::float_bytes(k.width, k.height));
  flow_u_ = gpu::Buffer(ctx, vision::float_bytes(k.width, k.height));
  flow_v_ = gpu::Buffer(ctx, vision::float_bytes(k.width, k.height));
  depth_basis_ = gpu::Buffer(ctx, vision::float_bytes(k.width, k.height));
  grid_u_ = gpu::Buffer(ctx, vision::float_bytes(g.width, g.height));
  grid_v_ = gpu::Buffer(ctx, vision::float_bytes(g.width, g.height));
  grid_basis_ = gpu::Buffer(ctx, vision::float_bytes(g.width, g.height));
}

void EgoPipeline::reset() {
  frames_ = 0;
  last_motion_ = Motion{};
  last_sigma_gradients_ = last_sigma_flow_ = 0;
  have_fused_ = false;
  fused_scale_ = ScaleSource::None;
  ctx_.submit_and_wait([&](gpu::CommandList& cmd) { depth_.record_reset(cmd); });
}

gpu::Result<> EgoPipeline::submit_and_wait(const std::function<void(gpu::CommandList&)>& record,
                                           std::vector<gpu::StageTime>* stages) {
  auto slot = ring_.begin();
  if (!slot) return std::unexpected(slot.error());
  record((*slot)->cmd());
  if (auto r = ring_.submit(**slot); !r) return r;
  if (auto r = ring_.wait(**slot); !r) return r;
  if (stages) *stages = (*slot)->timings();
  return {};
}

bool EgoPipeline::builds_pyramids() const {
  return params_.method == MotionMethod::Gradients || params_.estimate_both || params_.gradient_fallback;
}

gpu::Result<std::optional<PairResult>> EgoPipeline::push(const ImageF& frame, const PairExtras& extras) {
  const auto& k = camera_.intrinsics;
  if (frame.width() != k.width || frame.height() != k.height)
    return std::unexpected(gpu::GpuError{fmt::format("ego pipeline: frame is {}x{}, the camera {}x{}", frame.width(),
                                                     frame.height(), k.width, k.height)});
  if (params_.gpu_solve) return push(extras);  // no pyramids: the flow is all a pair needs
  return push_pair(&frame, extras);
}

gpu::Result<std::optional<PairResult>> EgoPipeline::push(const PairExtras& extras) {
  if (builds_pyramids())
    return std::unexpected(gpu::GpuError{"ego pipeline: the gradient estimate may run, so a frame needs its image"});
  if (!params_.gpu_solve) return push_pair(nullptr, extras);
  const int64_t t0 = monotonic_ns();
  const int64_t c0 = cpu_ns();
  auto slot = ring_.begin();
  if (!slot) return std::unexpected(slot.error());
  auto recorded = record_pair((*slot)->cmd(), extras);
  if (!recorded) {
    // nothing recorded is submitted; the slot is ended empty
    if (auto r = ring_.submit(**slot); r) (void)ring_.wait(**slot);
    return std::unexpected(recorded.error());
  }
  if (auto r = ring_.submit(**slot); !r) return std::unexpected(r.error());
  if (auto r = ring_.wait(**slot); !r) return std::unexpected(r.error());
  if (!*recorded) return std::optional<PairResult>{};
  PairResult res = finish_pair();
  res.depth_stages = (*slot)->timings();
  res.flow_fit_ms = ms_since(t0);
  res.flow_fit_cpu_ms = cpu_ms_since(c0);
  return std::optional<PairResult>{std::move(res)};
}

gpu::Result<bool> EgoPipeline::record_pair(gpu::CommandList& cmd, const PairExtras& extras) {
  if (!params_.gpu_solve) throw Error("ego pipeline: record_pair needs gpu_solve");
  const auto& k = camera_.intrinsics;
  const auto& g = depth_camera_.intrinsics;
  const int stride = params_.depth_stride;
  if (const char* e = flow_inputs_error(extras)) return std::unexpected(gpu::GpuError{e});
  if (frames_++ == 0) return false;
  if (!extras.has_flow())
    return std::unexpected(gpu::GpuError{fmt::format("ego pipeline: pair {} has no flow (the GPU solve fits a flow)",
                                                     frames_ - 1)});
  // The translational basis, as push_pair chooses it: a depth image of A, the fused depth, the static bases.
  ScaleSource basis_scale = scale_of(bases_);
  enum class Source { Static, DepthImage, Fused } source = Source::Static;
  if (extras.depth_a) {
    copy_in(ctx_, grid_basis_, subsample(depth_bases(*extras.depth_a, bases_).rho, stride));
    source = Source::DepthImage;
    basis_scale = ScaleSource::Depth;
  } else if (params_.fused_basis && have_fused_) {
    source = Source::Fused;
    basis_scale = fused_scale_;
  }
  const bool restore = source == Source::Static && basis_flow_ != Basis::Static;
  if (restore) copy_in(ctx_, grid_basis_, depth_rho_);
  if (source != Source::Static || restore) {
    fit_.record_basis(cmd, source == Source::Fused ? depth_.basis() : grid_basis_);
    basis_flow_ = source == Source::Static ? Basis::Static : Basis::Other;
  }
  fit_.set_has_translation(source != Source::Static || static_translation_);
  const bool cold = !params_.warm_start || frames_ == 2;
  fit_.params().iterations = cold ? std::max(params_.cold_iterations, params_.flow_fit.iterations)
                                  : params_.flow_fit.iterations;

  // The flow on the depth grid.
  if (extras.flow) {
    std::vector<float> scratch;
    copy_flow_in(ctx_, stride > 1 ? flow_u_ : grid_u_, extras.flow->u, scratch);
    copy_flow_in(ctx_, stride > 1 ? flow_v_ : grid_v_, extras.flow->v, scratch);
  }
  const gpu::Buffer& full_u = extras.flow ? flow_u_ : *extras.flow_u;
  const gpu::Buffer& full_v = extras.flow ? flow_v_ : *extras.flow_v;
  if (stride > 1) {
    // the flow written by the upload or by the caller's compute shaders, read by the resampling
    cmd.barrier(extras.flow ? gpu::Hazard::TransferToCompute : gpu::Hazard::ComputeToCompute);
    const float s = float(stride), gain = 1.0f / s;
    ops_.resample(cmd, vision::Interp::Bilinear, full_u, k.width, k.height, grid_u_, g.width, g.height, s, s, gain);
    ops_.resample(cmd, vision::Interp::Bilinear, full_v, k.width, k.height, grid_v_, g.width, g.height, s, s, gain);
  } else if (!extras.flow) {
    // the caller's flow, written by its compute shaders, read by the copies
    cmd.barrier(gpu::Hazard::ComputeToTransfer);
    cmd.copy(full_u, grid_u_, vision::float_bytes(g.width, g.height));
    cmd.copy(full_v, grid_v_, vision::float_bytes(g.width, g.height));
    // the grid's flow written by the copies, read by the fit's passes
    cmd.barrier(gpu::Hazard::TransferToCompute);
  }

  FlowSolveInputs in;
  in.init = params_.warm_start ? last_motion_ : Motion{};
  in.init_sigma = params_.warm_start ? last_sigma_flow_ : 0.0;
  in.iterations = fit_.params().iterations;
  // A depth image is a measurement and already pins the translation (push_pair).
  in.epipolar_passes = source != Source::DepthImage ? params_.epipolar_passes : 0;
  in.distance = extras.distance;
  in.measure_depth = extras.measure_depth;
  in.min_confidence = params_.min_confidence;
  in.exact_rotation = depth_.params().exact_rotation;
  fit_.record_flow_solve(cmd, grid_u_, grid_v_, in);
  depth_.record(cmd, grid_u_, grid_v_, fit_.solve_state());
  pending_ = {basis_scale, extras.distance.has_value()};
  return true;
}

PairResult EgoPipeline::finish_pair() {
  const FlowSolveResult s = fit_.read_flow_solve();
  PairResult res;
  res.flow = s.estimate;
  res.method = MotionMethod::Flow;
  res.motion = s.scaled;
  res.scale = pending_.basis_scale;
  const bool observable = !(s.estimate.flags & kFlagNoTranslation) && !s.estimate.degenerate();
  if (pending_.odometry && observable) res.scale = ScaleSource::Odometry;
  res.depth_updated = s.measured;
  if (s.measured) {
    have_fused_ = true;
    fused_scale_ = res.scale;
  }
  last_motion_ = res.motion;
  if (!s.estimate.degenerate()) last_sigma_flow_ = s.estimate.sigma;
  return res;
}

gpu::Result<std::optional<PairResult>> EgoPipeline::push_pair(const ImageF* frame, const PairExtras& extras) {
  const auto& k = camera_.intrinsics;
  const auto& g = depth_camera_.intrinsics;
  const int stride = params_.depth_stride;
  if (const char* e = flow_inputs_error(extras)) return std::unexpected(gpu::GpuError{e});
  PairResult res;
  const int next = frames_ == 0 ? current_ : 1 - current_;
  int64_t t0 = monotonic_ns();
  if (frame && builds_pyramids()) {
    copy_in(ctx_, frame_, *frame);
    if (auto r = submit_and_wait([&](gpu::CommandList& cmd) {
          pyramid_[next].record(cmd, frame_);
          cmd.mark("pyramid");
        });
        !r)
      return std::unexpected(r.error());
  }
  res.pyramid_ms = ms_since(t0);
  if (frames_++ == 0) {
    current_ = next;
    return std::optional<PairResult>{};
  }
  if (!extras.has_flow() && !builds_pyramids()) {
    current_ = next;
    return std::unexpected(gpu::GpuError{fmt::format(
        "ego pipeline: pair {} has no flow, and the gradient estimate is off (gradient_fallback)", frames_ - 1)});
  }
  const ImagePyramid& a = pyramid_[current_];
  const ImagePyramid& b = pyramid_[next];
  current_ = next;

  // The translational basis of this pair, for the estimators that run: a depth image of A, else the
  // fused depth carried from the last pair (on the depth grid), else the static bases.
  t0 = monotonic_ns();
  int64_t c0 = cpu_ns();
  const bool has_flow = extras.has_flow();
  const bool two_view_used = params_.method == MotionMethod::TwoView && has_flow;
  const bool flow_used = (params_.method == MotionMethod::Flow || two_view_used) && has_flow;
  const bool run_gradients = !flow_used || params_.estimate_both;
  const bool run_flow = has_flow && ((flow_used && !two_view_used) || params_.estimate_both);
  ScaleSource basis_scale = scale_of(bases_);
  enum class Source { Static, DepthImage, Fused } source = Source::Static;
  if (extras.depth_a) {
    const Bases d = depth_bases(*extras.depth_a, bases_);
    copy_in(ctx_, depth_basis_, d.rho);
    copy_in(ctx_, grid_basis_, subsample(d.rho, stride));
    source = Source::DepthImage;
    basis_scale = ScaleSource::Depth;
  } else if (params_.fused_basis && have_fused_) {
    source = Source::Fused;
    basis_scale = fused_scale_;
  }
  const bool restore_gradients = run_gradients && source == Source::Static && basis_gradients_ != Basis::Static;
  const bool restore_flow = run_flow && source == Source::Static && basis_flow_ != Basis::Static;
  if (restore_gradients) copy_in(ctx_, depth_basis_, bases_.rho);
  if (restore_flow) copy_in(ctx_, grid_basis_, depth_rho_);
  const bool update_gradients = run_gradients && (source != Source::Static || restore_gradients);
  const bool update_flow = run_flow && (source != Source::Static || restore_flow);
  if (update_gradients || update_flow) {
    if (auto r = submit_and_wait([&](gpu::CommandList& cmd) {
          if (update_gradients && source == Source::Fused && stride > 1) {
            // The fused basis lives on the depth grid: brought up to full resolution for the pyramid.
            ops_.resample(cmd, vision::Interp::Bilinear, depth_.basis(), g.width, g.height, depth_basis_, k.width,
                          k.height, 1.0f / float(stride), 1.0f / float(stride));
          }
          const gpu::Buffer& full = source == Source::Fused && stride == 1 ? depth_.basis() : depth_basis_;
          const gpu::Buffer& grid = source == Source::Fused ? depth_.basis() : grid_basis_;
          if (update_gradients) ego_.record_basis(cmd, full);
          if (update_flow) fit_.record_basis(cmd, grid);
        });
        !r)
      return std::unexpected(r.error());
    if (update_gradients) basis_gradients_ = source == Source::Static ? Basis::Static : Basis::Other;
    if (update_flow) basis_flow_ = source == Source::Static ? Basis::Static : Basis::Other;
  }
  const bool translation = source != Source::Static || static_translation_;
  ego_.set_has_translation(translation);
  fit_.set_has_translation(translation);

  const Motion init = params_.warm_start ? last_motion_ : Motion{};
  // Without a warm start (the first pair of a stream) the estimates get more passes.
  const bool cold = !params_.warm_start || frames_ == 2;
  ego_.params().iterations = cold ? std::max(params_.cold_iterations, params_.gradients.iterations)
                                  : params_.gradients.iterations;
  fit_.params().iterations = cold ? std::max(params_.cold_iterations, params_.flow_fit.iterations)
                                  : params_.flow_fit.iterations;
  if (run_gradients) {
    auto r = ego_.from_gradients(pair_levels(a, b), init, params_.warm_start ? last_sigma_gradients_ : 0.0);
    if (!r) return std::unexpected(r.error());
    res.gradients = *r;
    res.ego_gpu_ms = r->gpu_ms;
  }
  res.ego_ms = ms_since(t0);
  res.ego_cpu_ms = cpu_ms_since(c0);

  if (has_flow) {
    t0 = monotonic_ns();
    c0 = cpu_ns();
    const gpu::Buffer* full_u = &flow_u_;
    const gpu::Buffer* full_v = &flow_v_;
    if (extras.flow) {
      std::vector<float> scratch;
      copy_flow_in(ctx_, stride > 1 ? flow_u_ : grid_u_, extras.flow->u, scratch);
      copy_flow_in(ctx_, stride > 1 ? flow_v_ : grid_v_, extras.flow->v, scratch);
    } else {
      full_u = extras.flow_u;
      full_v = extras.flow_v;
    }
    if (stride > 1 || !extras.flow) {
      if (auto r = submit_and_wait([&](gpu::CommandList& cmd) {
            if (stride > 1) {
              // the flow written by the upload or by the caller's compute shaders, read by the resampling
              cmd.barrier(extras.flow ? gpu::Hazard::TransferToCompute : gpu::Hazard::ComputeToCompute);
              // The flow on the depth grid: every stride-th pixel, in grid pixels.
              const float s = float(stride), gain = 1.0f / s;
              ops_.resample(cmd, vision::Interp::Bilinear, *full_u, k.width, k.height, grid_u_, g.width, g.height, s,
                            s, gain);
              ops_.resample(cmd, vision::Interp::Bilinear, *full_v, k.width, k.height, grid_v_, g.width, g.height, s,
                            s, gain);
            } else {
              // the caller's flow, written by its compute shaders, read by the copies
              cmd.barrier(gpu::Hazard::ComputeToTransfer);
              cmd.copy(*full_u, grid_u_, vision::float_bytes(g.width, g.height));
              cmd.copy(*full_v, grid_v_, vision::float_bytes(g.width, g.height));
              // the grid's flow written by the copies, read by the fit's passes (later submissions)
              cmd.barrier(gpu::Hazard::TransferToCompute);
            }
          });
          !r)
        return std::unexpected(r.error());
    }
    if (run_flow) {
      auto f = fit_.from_flow(grid_u_, grid_v_, init, params_.warm_start ? last_sigma_flow_ : 0.0);
      if (!f) return std::unexpected(f.error());
      res.flow = *f;
      // A depth image is a measurement and already pins the translation; the prior, learned bases and the
      // fused depth are estimates: the depth-free constraint corrects what they get wrong.
      if (params_.epipolar_passes > 0 && source != Source::DepthImage) {
        auto e = fit_.refine_epipolar(grid_u_, grid_v_, *f, params_.epipolar_passes);
        if (!e) return std::unexpected(e.error());
        res.flow = *e;
      }
    }
    res.flow_fit_ms = ms_since(t0);
    res.flow_fit_cpu_ms = cpu_ms_since(c0);
    if (two_view_used) {
      t0 = monotonic_ns();
      FlowField downloaded;
      const FlowField* f = extras.flow;
      if (!f) {
        downloaded = FlowField(k.width, k.height);
        gpu::download(ctx_, *extras.flow_u, downloaded.u.data(), downloaded.u.bytes());
        gpu::download(ctx_, *extras.flow_v, downloaded.v.data(), downloaded.v.bytes());
        f = &downloaded;
      }
      res.two_view_detail = estimate_two_view(*f, k, params_.two_view, extras.flow_backward);
      res.two_view = to_ego_estimate(*res.two_view_detail);
      res.two_view_ms = ms_since(t0);
    }
  }

  res.method = two_view_used ? MotionMethod::TwoView : flow_used ? MotionMethod::Flow : MotionMethod::Gradients;
  const EgoEstimate& chosen = res.used();
  res.motion = chosen.motion;
  res.scale = res.method == MotionMethod::TwoView ? ScaleSource::None : basis_scale;
  const bool observable = !(chosen.flags & kFlagNoTranslation) && !chosen.degenerate();
  if (extras.distance && observable) {
    res.motion.translation = chosen.translation_dir() * *extras.distance;
    res.scale = ScaleSource::Odometry;
  }

  if (has_flow) {
    t0 = monotonic_ns();
    c0 = cpu_ns();
    const bool measure = observable && chosen.confidence >= params_.min_confidence && extras.measure_depth;
    if (auto r = submit_and_wait([&](gpu::CommandList& cmd) { depth_.record(cmd, grid_u_, grid_v_, res.motion, measure); },
                                 &res.depth_stages);
        !r)
      return std::unexpected(r.error());
    res.depth_ms = ms_since(t0);
    res.depth_cpu_ms = cpu_ms_since(c0);
    res.depth_updated = measure;
    if (measure) {
      have_fused_ = true;
      fused_scale_ = res.scale;
    }
  } else {
    have_fused_ = false;
  }
  last_motion_ = res.motion;
  if (res.gradients && !res.gradients->degenerate()) last_sigma_gradients_ = res.gradients->sigma;
  if (res.flow && !res.flow->degenerate()) last_sigma_flow_ = res.flow->sigma;
  return std::optional<PairResult>{res};
}

}  // namespace mrnav::ego
