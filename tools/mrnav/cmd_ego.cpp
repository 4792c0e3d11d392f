// mrnav ego: egomotion (and translational flow, inverse depth) for a frame pair or over a sequence, with
// the errors against ground truth where it exists; mrnav bench ego-kernels: the stage's speed (the
// accuracy bench, mrnav bench ego, is cmd_bench_ego.cpp).
#include <algorithm>
#include <ctime>
#include <map>
#include <cmath>
#include <memory>
#include <optional>

#include <fmt/core.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/core/stats.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/ego/evaluation.hpp"
#include "mrnav/ego/pipeline.hpp"
#include "mrnav/ego/sequence.hpp"
#include "mrnav/vision/ref.hpp"
#include "mrnav/vision/tvl1.hpp"

namespace mrnav::cli {
namespace {

using nlohmann::json;
using namespace mrnav::ego;

json vec(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

// Finite for JSON (a condition number of a degenerate system is reported as 1e30, never inf or NaN).
double finite(double v) { return std::isfinite(v) ? v : 1e30; }

json estimate_json(const EgoEstimate& e) {
  json j;
  j["rotation_rad"] = vec(e.motion.rotation);
  j["rotation_deg"] = rad2deg(e.motion.rotation.norm());
  j["translation_dir"] = vec(e.translation_dir());
  j["residual"] = finite(e.residual);
  j["condition"] = finite(e.condition);
  j["confidence"] = e.confidence;
  j["rotation_confidence"] = e.rotation_confidence;
  j["inlier_share"] = e.inlier_share;
  j["flags"] = e.flag_names();
  j["passes"] = e.passes;
  return j;
}

struct CameraOptions {
  std::string camera_file;
  std::string intrinsics;
  std::string bases_file;
  double constant_depth = 3.0;
};

void add_camera_options(CLI::App& cmd, CameraOptions& o) {
  cmd.add_option("--camera", o.camera_file, "camera.toml: intrinsics, distortion and the mount");
  cmd.add_option("--intrinsics", o.intrinsics, "fx,fy,cx,cy[,k1,k2,p1,p2,k3] (pixels; no mount: constant-depth prior)");
  cmd.add_option("--bases", o.bases_file, "translational bases from `mrnav bases learn` (default: the prior)");
  cmd.add_option("--constant-depth", o.constant_depth, "prior: depth where no floor is seen, metres")
      ->capture_default_str();
}

// The camera for images of width x height; has_mount says whether it came with a mount.
CameraFile camera_for(const CameraOptions& o, int width, int height, bool& has_mount) {
  if (!o.camera_file.empty() && !o.intrinsics.empty())
    throw InputError("give either --camera or --intrinsics, not both");
  CameraFile c;
  has_mount = false;
  if (!o.camera_file.empty()) {
    c = read_camera_file(o.camera_file);
    has_mount = true;
    if (c.intrinsics.width != width || c.intrinsics.height != height)
      throw InputError(fmt::format("{}: camera is {}x{}, the images {}x{}", o.camera_file, c.intrinsics.width,
                                   c.intrinsics.height, width, height));
  } else if (!o.intrinsics.empty()) {
    c.intrinsics = parse_intrinsics(o.intrinsics, width, height);
  } else {
    throw InputError("the camera is needed: --camera FILE or --intrinsics fx,fy,cx,cy[,k1,k2,p1,p2,k3]");
  }
  return c;
}

Bases bases_for(const CameraOptions& o, const CameraFile& c, bool has_mount) {
  if (!o.bases_file.empty()) return load_bases(o.bases_file, c.intrinsics);
  return prior_bases(c.intrinsics, has_mount ? std::optional(c.mount) : std::nullopt,
                     PriorParams{.constant_depth = o.constant_depth});
}

struct PipelineOptions {
  std::string method = "two-view";
  int finest_level = 0;
  int iterations = 0;  // 0: the defaults (gradients 3, flow fit 2 per warm-started pair)
  int stride = 2;
  int fit_stride = 1;
  bool no_esm = false;
  bool no_fused_basis = false;
  int depth_stride = 2;
  int epipolar = 2;
  std::string prewarp = "none";
  int prewarp_passes = 1;
};

void add_pipeline_options(CLI::App& cmd, PipelineOptions& o) {
  cmd.add_option("--method", o.method, "motion that drives the depth stage: two-view (robust, depth-free, from the "
                                       "flow), flow (the paper's fit to the flow) or gradients (the paper's "
                                       "photometric estimate); the flow methods fall back to gradients without a flow")
      ->check(CLI::IsMember({"two-view", "gradients", "flow"}))
      ->capture_default_str();
  cmd.add_option("--finest-level", o.finest_level, "gradient estimate stops at this pyramid level")
      ->capture_default_str();
  cmd.add_option("--iterations", o.iterations, "IRLS passes per pyramid level, at most, of a warm-started pair "
                                               "(0: gradients 3, flow fit 2; a stream's first pair gets 6)")
      ->capture_default_str();
  cmd.add_option("--stride", o.stride, "gradients: pixel stride at the finest level")->capture_default_str();
  cmd.add_option("--fit-stride", o.fit_stride, "flow fit: pixel stride on the depth grid")->capture_default_str();
  cmd.add_flag("--no-esm", o.no_esm, "gradients: grad I_A alone instead of the ESM average");
  cmd.add_flag("--no-fused-basis", o.no_fused_basis, "keep the static bases (do not feed the fused depth back)");
  cmd.add_option("--epipolar-passes", o.epipolar, "flow fit: passes of the depth-free (epipolar) refinement")
      ->capture_default_str();
  cmd.add_option("--prewarp", o.prewarp, "two-view with the computed TV-L1 flow: global pre-warp of B for large "
                                         "motion from a first estimate (none, rotation, homography)")
      ->check(CLI::IsMember({"none", "rotation", "homography"}))
      ->capture_default_str();
  cmd.add_option("--prewarp-passes", o.prewarp_passes, "two-view: pre-warps, each from the last estimate")
      ->check(CLI::Range(1, 5))
      ->capture_default_str();
  cmd.add_option("--depth-stride", o.depth_stride, "flow fit and depth stage on every Nth pixel (1 or 2)")
      ->check(CLI::IsMember({1, 2}))
      ->capture_default_str();
}

PipelineParams pipeline_params(const PipelineOptions& o) {
  PipelineParams p;
  p.method = o.method == "flow"       ? MotionMethod::Flow
             : o.method == "two-view" ? MotionMethod::TwoView
                                      : MotionMethod::Gradients;
  if (o.iterations < 0 || o.iterations > 100) throw InputError("--iterations must be in [0, 100]");
  if (o.finest_level < 0) throw InputError("--finest-level must be >= 0");
  if (o.stride < 1 || o.stride > 8 || o.fit_stride < 1 || o.fit_stride > 8) throw InputError("strides must be in [1, 8]");
  if (o.iterations > 0) p.gradients.iterations = o.iterations;
  p.gradients.finest_level = o.finest_level;
  p.gradients.stride = o.stride;
  p.gradients.esm = !o.no_esm;
  if (o.iterations > 0) p.flow_fit.iterations = o.iterations;
  p.flow_fit.stride = o.fit_stride;
  p.fused_basis = !o.no_fused_basis;
  p.depth_stride = o.depth_stride;
  if (o.epipolar < 0 || o.epipolar > 20) throw InputError("--epipolar-passes must be in [0, 20]");
  p.epipolar_passes = o.epipolar;
  p.two_view.prewarp = parse_prewarp(o.prewarp);
  p.two_view.prewarp_passes = o.prewarp_passes;
  return p;
}

// The two-view pre-warp (--prewarp): the flows through it, in place (two_view.hpp two_view_flows); the
// depth stage then gets the composed flow too.
void prewarp_flows(const ImageF& a, const ImageF& b, const Intrinsics& k, const TwoViewParams& p,
                   vision::TvL1Pair& tvl1, FlowField& forward, FlowField& backward) {
  if (p.prewarp == Prewarp::None) return;
  TwoViewFlows f = two_view_flows(a, b, k, p, [&](const ImageF& x, const ImageF& y) { return tvl1.run(x, y).flow; },
                                  std::move(forward), std::move(backward));
  forward = std::move(f.forward);
  backward = std::move(f.backward);
}

gpu::Context& context() {
  static gpu::Context* ctx = new gpu::Context();
  return *ctx;
}

// ---- mrnav ego A B ----------------------------------------------------------------------------------

struct EgoOptions {
  std::string a, b;
  std::string sequence;
  CameraOptions camera;
  PipelineOptions pipeline;
  std::string depth;
  double depth_scale = 1000.0;
  std::string flow;
  bool no_flow = false;
  int gap = 1;
  bool json = false;
  // sequence mode
  std::string flow_source = "auto";
  bool use_depth = false;
  bool no_odometry = false;
  int fusion_frames = 30;
  int max_frames = 0;
};

json pair_json(const PairResult& r, const Bases& bases) {
  const EgoEstimate& chosen = r.used();
  json j = estimate_json(chosen);
  j["method"] = to_string(r.method);
  j["scale_source"] = to_string(r.scale);
  if (r.scale != ScaleSource::None && !(chosen.flags & kFlagNoTranslation)) j["translation_m"] = vec(r.motion.translation);
  if (r.gradients) j["estimates"]["gradients"] = estimate_json(*r.gradients);
  if (r.flow) j["estimates"]["flow"] = estimate_json(*r.flow);
  if (r.two_view_detail) {
    const TwoViewEstimate& t = *r.two_view_detail;
    json tj = estimate_json(*r.two_view);
    tj["translation_dir"] = vec(t.motion.translation);  // the essential fit's, also when flagged
    tj["flags"] = t.flag_names();
    tj["sigma_px"] = t.sigma_px;
    tj["rotation_only_px"] = t.rotation_only_px;
    tj["homography_px"] = t.homography_px;
    tj["rotation_sigma_deg"] = t.rotation_sigma_deg;
    tj["direction_sigma_deg"] = t.direction_sigma_deg;
    tj["points"] = t.points;
    j["estimates"]["two_view"] = tj;
  }
  j["bases"] = fmt::format("{}: {}", to_string(bases.source), bases.description);
  j["timing_ms"] = {{"egomotion", r.ego_ms}, {"flow_fit", r.flow_fit_ms}, {"two_view", r.two_view_ms},
                    {"depth", r.depth_ms}};
  return j;
}

int run_pair(const EgoOptions& o) {
  if (o.a.empty() || o.b.empty()) throw InputError("give two images A B, or --sequence DIR");
  const ImageF a = read_grey_float(o.a), b = read_grey_float(o.b);
  if (!a.same_size(b))
    throw InputError(fmt::format("{} is {}x{} but {} is {}x{}", o.a, a.width(), a.height(), o.b, b.width(), b.height()));
  bool has_mount = false;
  const CameraFile cam = camera_for(o.camera, a.width(), a.height(), has_mount);
  Bases bases = bases_for(o.camera, cam, has_mount);
  std::optional<ImageF> depth;
  if (!o.depth.empty()) {
    if (!(o.depth_scale > 0)) throw InputError("--depth-scale must be positive");
    depth = read_depth_metres(o.depth, o.depth_scale);
    if (!depth->same_size(a))
      throw InputError(fmt::format("{}: depth is {}x{}, the images {}x{}", o.depth, depth->width(), depth->height(),
                                   a.width(), a.height()));
  }
  std::optional<FlowField> flow, backward;
  gpu::Context& ctx = context();
  double flow_ms = 0;
  if (!o.flow.empty()) {
    flow = io::read_flo(o.flow);
    if (flow->width() != a.width() || flow->height() != a.height())
      throw InputError(fmt::format("{}: flow is {}x{}, the images {}x{}", o.flow, flow->width(), flow->height(),
                                   a.width(), a.height()));
  } else if (!o.no_flow) {
    // No flow given: TV-L1 of the quality preset, as `mrnav flow` computes it.
    vision::TvL1Pair tvl1(ctx, a.width(), a.height(), vision::TvL1Params::preset("quality"));
    const int64_t t0 = monotonic_ns();
    flow = tvl1.run(a, b).flow;
    if (o.pipeline.method == "two-view") {
      backward = tvl1.run(b, a).flow;  // for its forward-backward check
      prewarp_flows(a, b, cam.intrinsics, pipeline_params(o.pipeline).two_view, tvl1, *flow, *backward);
    }
    flow_ms = ns_to_ms(monotonic_ns() - t0);
  }
  const vision::ImageOps ops(ctx);
  EgoPipeline pipe(ctx, ops, cam, bases, pipeline_params(o.pipeline));
  if (auto r = pipe.push(a); !r) throw Error(r.error().what);
  PairExtras extras;
  extras.flow = flow ? &*flow : nullptr;
  extras.flow_backward = backward ? &*backward : nullptr;
  extras.depth_a = depth ? &*depth : nullptr;
  auto r = pipe.push(b, extras);
  if (!r) throw Error(r.error().what);
  const PairResult& res = **r;
  json j = pair_json(res, bases);
  j["flow_source"] = !o.flow.empty() ? o.flow : flow ? "TV-L1 quality preset" : "none";
  j["timing_ms"]["tvl1"] = flow_ms;
  if (o.json) {
    print_json(j.dump());
  } else {
    const EgoEstimate& e = res.used();
    fmt::print("rotation    {:.4f} deg about [{:.4f} {:.4f} {:.4f}] (axis-angle of R_AB, rad: {:.6f} {:.6f} {:.6f})\n",
               rad2deg(e.motion.rotation.norm()), e.motion.rotation.normalized().x(),
               e.motion.rotation.normalized().y(), e.motion.rotation.normalized().z(), e.motion.rotation.x(),
               e.motion.rotation.y(), e.motion.rotation.z());
    const Eigen::Vector3d d = e.translation_dir();
    fmt::print("translation direction [{:.4f} {:.4f} {:.4f}]", d.x(), d.y(), d.z());
    if (j.contains("translation_m"))
      fmt::print(", {:.4f} m (scale: {})", res.motion.translation.norm(), to_string(res.scale));
    fmt::print("\nmethod {}, residual {:.3g}, condition {:.3g}, confidence {:.2f}{}{}\n", to_string(res.method),
               e.residual, e.condition, e.confidence, e.flags ? ", flags: " : "",
               fmt::format("{}", fmt::join(e.flag_names(), " ")));
    if (res.two_view_detail)
      fmt::print("two-view: Sampson sigma {:.3f} px (rotation-only {:.3f}, homography {:.3f}), rotation sigma {:.4f} "
                 "deg, direction sigma {:.2f} deg, {} points{}\n",
                 res.two_view_detail->sigma_px, res.two_view_detail->rotation_only_px,
                 res.two_view_detail->homography_px, res.two_view_detail->rotation_sigma_deg,
                 res.two_view_detail->direction_sigma_deg, res.two_view_detail->points,
                 res.two_view_detail->flags
                     ? fmt::format(", flags: {}", fmt::join(res.two_view_detail->flag_names(), " "))
                     : "");
    for (const auto& [name, other] : {std::pair{"gradients", &res.gradients}, std::pair{"flow fit", &res.flow}})
      if (*other && &**other != &e)
        fmt::print("{}: rotation {:.4f} deg, confidence {:.2f}\n", name, rad2deg((*other)->motion.rotation.norm()),
                   (*other)->confidence);
  }
  return res.used().degenerate() ? kExitFailed : kExitOk;
}

// ---- mrnav ego --sequence ---------------------------------------------------------------------------

struct Errors {
  std::vector<double> rotation_deg, direction_deg;
  void add(const EgoEstimate& e, const Motion& truth) {
    rotation_deg.push_back(rotation_error_deg(e.motion.rotation, truth.rotation));
    if (!(e.flags & kFlagNoTranslation) && truth.translation.norm() > 1e-9)
      direction_deg.push_back(direction_error_deg(e.motion.translation, truth.translation));
  }
};

json summary(const std::vector<double>& v) {
  if (v.empty()) return nullptr;
  return {{"median", stats::median(v)}, {"mean", stats::mean(v)}, {"p90", stats::percentile(v, 90)},
          {"max", *std::max_element(v.begin(), v.end())}, {"n", v.size()}};
}

json error_json(const ErrorStats& s) {
  return {{"rmse", s.rmse}, {"mean", s.mean}, {"median", s.median}, {"std", s.std},
          {"min", s.min},   {"max", s.max},   {"n", s.n}};
}

// A recorded folder or an RGB-D pair (real video): pairs (i, i + gap), each with the TV-L1 flow of the
// quality preset and the pipeline from a fresh start (the pairs overlap, so they are no stream); per pair
// the errors of the motion used, then the relative pose error over the pairs as evo_rpe reports it.
int run_real(const EgoOptions& o, const Sequence& seq, const CameraFile& cam, const Bases& bases) {
  if (o.gap < 1) throw InputError("--gap must be at least 1");
  const int frames = o.max_frames > 0 ? std::min(o.max_frames, seq.frames()) : seq.frames();
  if (o.gap >= frames) throw InputError(fmt::format("{}: no pair {} frames apart", o.sequence, o.gap));
  const auto& k = cam.intrinsics;
  gpu::Context& ctx = context();
  const vision::ImageOps ops(ctx);
  PipelineParams pp = pipeline_params(o.pipeline);
  pp.estimate_both = false;
  EgoPipeline pipe(ctx, ops, cam, bases, pp);
  vision::TvL1Pair tvl1(ctx, k.width, k.height, vision::TvL1Params::preset("quality"));
  std::vector<double> rot, dir, rpe_t, rpe_r, ms;
  int flagged = 0;
  json pairs = json::array();
  for (int i = 0; i + o.gap < frames; ++i) {
    const int jdx = i + o.gap;
    const ImageF a = seq.frame(i), b = seq.frame(jdx);
    const int64_t t0 = monotonic_ns();
    FlowField flow = tvl1.run(a, b).flow;
    std::optional<FlowField> backward;
    if (pp.method == MotionMethod::TwoView) {
      backward = tvl1.run(b, a).flow;  // its forward-backward check
      prewarp_flows(a, b, k, pp.two_view, tvl1, flow, *backward);
    }
    pipe.reset();
    if (auto r = pipe.push(a); !r) throw Error(r.error().what);
    PairExtras ex;
    ex.flow = &flow;
    ex.flow_backward = backward ? &*backward : nullptr;
    auto r = pipe.push(b, ex);
    if (!r) throw Error(r.error().what);
    ms.push_back(ns_to_ms(monotonic_ns() - t0));
    const PairResult& res = **r;
    const EgoEstimate& e = res.used();
    // The direction as estimated, also where it is flagged (two-view keeps the essential fit's).
    Motion m = e.motion;
    if (res.two_view_detail) m.translation = res.two_view_detail->motion.translation;
    json pj = {{"a", i}, {"b", jdx}, {"method", to_string(res.method)}, {"flags", e.flag_names()},
               {"rotation_deg", rad2deg(m.rotation.norm())}, {"translation_dir", vec(m.translation.normalized())}};
    if (res.two_view_detail) pj["flags"] = res.two_view_detail->flag_names();
    flagged += !pj["flags"].empty();
    if (seq.has_poses()) {
      const PairError pe = pair_error(m, seq.motion(i, jdx));
      rot.push_back(pe.rotation_deg), dir.push_back(pe.direction_deg);
      rpe_t.push_back(pe.rpe_translation), rpe_r.push_back(pe.rpe_rotation_deg);
      pj["rotation_error_deg"] = pe.rotation_deg;
      pj["direction_error_deg"] = pe.direction_deg;
    }
    if (!o.json)
      fmt::print("pair {:3d}-{:3d}: {} rotation {:.4f} deg{}{}\n", i, jdx, to_string(res.method),
                 rad2deg(m.rotation.norm()),
                 seq.has_poses() ? fmt::format(" (error {:.4f} deg), direction error {:.3f} deg", rot.back(), dir.back())
                                 : "",
                 pj["flags"].empty() ? "" : fmt::format(" [{}]", fmt::join(pj["flags"].get<std::vector<std::string>>(), " ")));
    pairs.push_back(pj);
  }
  json j;
  j["sequence"] = o.sequence;
  j["size"] = fmt::format("{}x{}", k.width, k.height);
  j["gap"] = o.gap;
  j["method"] = o.pipeline.method;
  j["flow_source"] = "TV-L1 quality preset";
  j["pairs"] = pairs.size();
  j["flagged"] = flagged;
  j["ms_per_pair"] = stats::median(ms);
  if (seq.has_poses()) {
    j["rotation_error_deg"] = error_json(error_stats(rot));
    j["translation_dir_error_deg"] = error_json(error_stats(dir));
    // evo_rpe, delta = gap frames: translation part (metres, the estimate given the true length) and angle.
    j["rpe"] = {{"delta_frames", o.gap},
                {"translation_m", error_json(error_stats(rpe_t))},
                {"rotation_deg", error_json(error_stats(rpe_r))}};
  }
  if (o.json) {
    j["per_pair"] = pairs;
    print_json(j.dump());
  } else {
    fmt::print("{}\n", j.dump(2));
  }
  return kExitOk;
}

int run_sequence(const EgoOptions& o) {
  std::optional<Intrinsics> k;
  bool has_mount = false;
  // The camera: the sequence's camera.toml unless --camera / --intrinsics override it.
  Sequence seq = [&] {
    if (!o.camera.camera_file.empty() || !o.camera.intrinsics.empty()) {
      const ImageF f0 = read_grey_float(read_sequence(o.sequence, Intrinsics{.fx = 1, .fy = 1}).frame_path(0));
      const CameraFile c = camera_for(o.camera, f0.width(), f0.height(), has_mount);
      k = c.intrinsics;
    }
    return read_sequence(o.sequence, k, o.depth_scale > 0 && o.depth_scale != 1000.0 ? o.depth_scale : 0.0);
  }();
  CameraFile cam = seq.camera();
  if (!o.camera.camera_file.empty()) {
    bool m = false;
    cam = camera_for(o.camera, cam.intrinsics.width, cam.intrinsics.height, m);
  }
  has_mount = has_mount || seq.has_mount();
  const Bases bases = bases_for(o.camera, cam, has_mount);
  if (seq.layout() == Sequence::Layout::Recorded || (seq.layout() == Sequence::Layout::RgbdPair && !o.use_depth))
    return run_real(o, seq, cam, bases);
  const int frames = o.max_frames > 0 ? std::min(o.max_frames, seq.frames()) : seq.frames();
  const bool gt_flow = o.flow_source == "gt" || (o.flow_source == "auto" && seq.has_flow(0));
  if (o.flow_source == "gt" && !seq.has_flow(0))
    throw InputError(fmt::format("{}: --flow gt, but there is no flow/000000.flo", o.sequence));

  gpu::Context& ctx = context();
  const vision::ImageOps ops(ctx);
  EgoPipeline pipe(ctx, ops, cam, bases, pipeline_params(o.pipeline));
  Errors grad, flow, two;
  std::vector<double> ego_ms, depth_ms, fit_ms, pyr_ms, ego_cpu, depth_cpu, fit_cpu;
  std::vector<DepthError> depth_errors;  // per pair after the fusion has run fusion_frames pairs
  std::optional<DepthError> depth_at_n;
  std::string scale = "none";
  std::string used_method = "none";
  int updated = 0;
  for (int i = 0; i < frames; ++i) {
    PairExtras ex;
    std::optional<FlowField> f;
    std::optional<ImageF> depth_a;
    if (i > 0) {
      if (gt_flow && seq.has_flow(i - 1)) f = seq.flow(i - 1), ex.flow = &*f;
      if (!o.no_odometry) ex.distance = seq.odometry_distance(i - 1);
      if (o.use_depth && seq.has_depth(i - 1)) depth_a = seq.depth(i - 1), ex.depth_a = &*depth_a;
    }
    auto r = pipe.push(seq.frame(i), ex);
    if (!r) throw Error(r.error().what);
    if (!*r) continue;
    const PairResult& res = **r;
    pyr_ms.push_back(res.pyramid_ms);
    ego_ms.push_back(res.ego_ms);
    depth_ms.push_back(res.depth_ms);
    ego_cpu.push_back(res.ego_cpu_ms);
    depth_cpu.push_back(res.depth_cpu_ms);
    if (res.flow) fit_ms.push_back(res.flow_fit_ms), fit_cpu.push_back(res.flow_fit_cpu_ms);
    scale = to_string(res.scale);
    used_method = to_string(res.method);
    updated += res.depth_updated;
    if (seq.has_poses()) {
      const Motion truth = seq.motion(i - 1);
      if (res.gradients) grad.add(*res.gradients, truth);
      if (res.flow) flow.add(*res.flow, truth);
      if (res.two_view) two.add(*res.two_view, truth);
    }
    if (ex.flow && seq.has_depth(i - 1) && i >= o.fusion_frames) {
      const DepthError e = depth_error(pipe.depth().fused_depth(), subsample(seq.depth(i - 1), pipe.depth_stride()), false);
      depth_errors.push_back(e);
      if (i == o.fusion_frames) depth_at_n = e;
    }
    if (!o.json)
      fmt::print(stderr, "pair {:4d}: {} rotation {:.4f} deg{}{}\n", i - 1, to_string(res.method),
                 rad2deg(res.used().motion.rotation.norm()),
                 seq.has_poses() ? fmt::format(" (error {:.4f} deg), direction error {:.3f} deg",
                                               rotation_error_deg(res.used().motion.rotation, seq.motion(i - 1).rotation),
                                               direction_error_deg(res.used().motion.translation,
                                                                   seq.motion(i - 1).translation))
                                 : "",
                 res.used().flags ? fmt::format(" [{}]", fmt::join(res.used().flag_names(), " ")) : "");
  }
  json j;
  j["sequence"] = o.sequence;
  j["pairs"] = ego_ms.size();
  j["size"] = fmt::format("{}x{}", cam.intrinsics.width, cam.intrinsics.height);
  j["method"] = used_method;
  j["bases"] = fmt::format("{}: {}", to_string(bases.source), bases.description);
  j["scale_source"] = scale;
  j["flow_source"] = gt_flow ? "ground truth (flow/*.flo)" : "none";
  j["depth_basis"] = o.use_depth ? "depth images" : (o.pipeline.no_fused_basis ? "static bases" : "fused depth");
  j["rotation_error_deg"] = {{"gradients", summary(grad.rotation_deg)}, {"flow", summary(flow.rotation_deg)},
                             {"two_view", summary(two.rotation_deg)}};
  j["translation_dir_error_deg"] = {{"gradients", summary(grad.direction_deg)}, {"flow", summary(flow.direction_deg)},
                                    {"two_view", summary(two.direction_deg)}};
  if (!depth_errors.empty()) {
    std::vector<double> ar, w;
    for (const auto& e : depth_errors) ar.push_back(e.abs_rel), w.push_back(e.within_125);
    json d;
    d["after_pairs"] = o.fusion_frames;
    if (depth_at_n)
      d["at_n"] = {{"abs_rel", depth_at_n->abs_rel}, {"within_1_25", depth_at_n->within_125},
                   {"coverage", depth_at_n->coverage}, {"median_ratio", depth_at_n->median_ratio}};
    d["mean_from_n"] = {{"abs_rel", stats::mean(ar)}, {"within_1_25", stats::mean(w)}, {"pairs", ar.size()}};
    d["last"] = {{"abs_rel", depth_errors.back().abs_rel}, {"within_1_25", depth_errors.back().within_125},
                 {"coverage", depth_errors.back().coverage}, {"median_ratio", depth_errors.back().median_ratio}};
    d["updates"] = updated;
    j["depth"] = d;
  }
  auto med = [](const std::vector<double>& v) { return v.empty() ? 0.0 : stats::median(v); };
  const bool flow_method = used_method == "flow";
  const double motion_ms = flow_method ? med(fit_ms) : med(ego_ms);
  const double motion_cpu = flow_method ? med(fit_cpu) : med(ego_cpu);
  const double stage_ms = motion_ms + med(depth_ms);
  j["timing_ms"] = {{"egomotion_gradients", med(ego_ms)},
                    {"egomotion_flow_fit", med(fit_ms)},
                    {"depth", med(depth_ms)},
                    {"pyramid", med(pyr_ms)},
                    {"cpu_egomotion_gradients", med(ego_cpu)},
                    {"cpu_egomotion_flow_fit", med(fit_cpu)},
                    {"cpu_depth", med(depth_cpu)},
                    {"used_motion_plus_depth_hz", stage_ms > 0 ? 1000.0 / stage_ms : 0.0},
                    {"used_motion_plus_depth_cpu_ms", motion_cpu + med(depth_cpu)}};
  if (o.json) {
    print_json(j.dump());
  } else {
    fmt::print("{}\n", j.dump(2));
  }
  return kExitOk;
}

Runner setup(CLI::App& cmd) {
  auto o = std::make_shared<EgoOptions>();
  cmd.add_option("A", o->a, "frame A (image)");
  cmd.add_option("B", o->b, "frame B (image)");
  cmd.add_option("--sequence", o->sequence, "a rendered sequence (mrnav sim render) or an RGB-D pair folder");
  add_camera_options(cmd, o->camera);
  add_pipeline_options(cmd, o->pipeline);
  cmd.add_option("--depth", o->depth, "depth image of A (16-bit): translational basis instead of the bases");
  cmd.add_option("--depth-scale", o->depth_scale, "depth image units per metre (1000: millimetres; TUM: 5000)")
      ->capture_default_str();
  cmd.add_option("--flow", o->flow, "flow A -> B (.flo) for the flow fit and the depth stage (default: TV-L1 of "
                                    "the quality preset, computed here)");
  cmd.add_flag("--no-flow", o->no_flow, "pair: no flow at all (the gradient estimate alone)");
  cmd.add_option("--gap", o->gap, "recorded sequence: pairs (i, i + gap)")->capture_default_str();
  cmd.add_option("--flow-source", o->flow_source, "sequence: auto (flow/*.flo when present), gt or none")
      ->check(CLI::IsMember({"auto", "gt", "none"}))
      ->capture_default_str();
  cmd.add_flag("--use-depth", o->use_depth, "sequence: each frame's depth image as the translational basis");
  cmd.add_flag("--no-odometry", o->no_odometry, "sequence: do not take the scale from odometry.txt");
  cmd.add_option("--fusion-frames", o->fusion_frames, "sequence: depth error after this many pairs")
      ->capture_default_str();
  cmd.add_option("--frames", o->max_frames, "sequence: use at most this many frames (0: all)");
  cmd.add_flag("--json", o->json, "Print one JSON object");
  return [o] {
    if (!o->sequence.empty()) {
      if (!o->a.empty()) throw InputError("give either A B or --sequence, not both");
      if (!o->flow.empty() || !o->depth.empty())
        throw InputError("--flow and --depth are for a pair; a sequence takes --flow-source and --use-depth");
      return run_sequence(*o);
    }
    return run_pair(*o);
  };
}

Register reg(nullptr, "ego", "Egomotion from basis flows, translational flow and inverse depth (pair or --sequence)",
             setup);

}  // namespace
}  // namespace mrnav::cli

// ---- mrnav bench ego-kernels ------------------------------------------------------------------------
namespace mrnav::cli {
namespace {

struct BenchOptions {
  std::string sequence;
  std::string data;
  int frames = 20;
  int repeat = 20;
  bool json = false;
};

int64_t process_cpu_ns() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return int64_t(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

struct Timing {
  double gpu_ms = 0, wall_ms = 0, cpu_ms = 0;
};

// Median GPU time (timestamps), wall time and process CPU time of `record` submitted alone.
Timing time_submit(gpu::Context& ctx, gpu::FrameRing& ring, int repeat,
                   const std::function<void(gpu::CommandList&)>& record) {
  std::vector<double> gpu_ms, wall_ms, cpu_ms;
  for (int i = 0; i < repeat; ++i) {
    const int64_t t0 = monotonic_ns(), c0 = process_cpu_ns();
    auto slot = ring.begin();
    if (!slot) throw Error(slot.error().what);
    record((*slot)->cmd());
    (*slot)->cmd().mark("bench");
    if (auto r = ring.submit(**slot); !r) throw Error(r.error().what);
    if (auto r = ring.wait(**slot); !r) throw Error(r.error().what);
    wall_ms.push_back(double(monotonic_ns() - t0) * 1e-6);
    cpu_ms.push_back(double(process_cpu_ns() - c0) * 1e-6);
    double g = 0;
    for (const auto& t : (*slot)->timings()) g += t.gpu_ms;
    gpu_ms.push_back(g);
  }
  (void)ctx;
  return {stats::median(gpu_ms), stats::median(wall_ms), stats::median(cpu_ms)};
}

int run_bench(const BenchOptions& o) {
  gpu::Context& ctx = context();
  const vision::ImageOps ops(ctx);
  // Input: a rendered sequence, or the shared TUM pair reduced to 320x240 (real texture), as a stream
  // that goes back and forth between its two frames.
  std::vector<ImageF> frames;
  std::vector<FlowField> flows;
  CameraFile cam;
  bool has_mount = false;
  std::string source;
  if (!o.sequence.empty()) {
    const Sequence seq = read_sequence(o.sequence, std::nullopt);
    cam = seq.camera();
    has_mount = seq.has_mount();
    for (int i = 0; i < std::min(o.frames, seq.frames()); ++i) {
      frames.push_back(seq.frame(i));
      if (seq.has_flow(i) && i + 1 < std::min(o.frames, seq.frames())) flows.push_back(seq.flow(i));
    }
    source = o.sequence;
  } else {
    const char* env = std::getenv("MRNAV_DATA");
    const std::filesystem::path data = !o.data.empty() ? o.data : env && *env ? env : "../shared/data";
    const auto d = data / "rgbd" / "tum-fr1-desk-a";
    std::error_code ec;
    if (!std::filesystem::exists(d / "img_prev.png", ec))
      throw InputError(fmt::format("{}: the shared TUM pair is not there; give --data DIR (or $MRNAV_DATA) or "
                                   "--sequence DIR",
                                   d.string()));
    const ImageF a = vision::ref::zoom_out(read_grey_float(d / "img_prev.png"), 0.5);
    const ImageF b = vision::ref::zoom_out(read_grey_float(d / "img_curr.png"), 0.5);
    cam.intrinsics = parse_intrinsics("517.3,516.5,318.6,255.3,0.2624,-0.9531,-0.0054,0.0026,1.1633", 640, 480);
    cam.intrinsics = level_intrinsics(cam.intrinsics, a.width(), a.height(), 2.0, 2.0);
    for (int i = 0; i < o.frames; ++i) frames.push_back(i % 2 ? b : a);
    source = "TUM fr1/desk pair at 320x240 (back and forth)";
  }
  if (frames.size() < 2) throw InputError("bench ego: need at least two frames");
  const auto& k = cam.intrinsics;
  const Bases bases = prior_bases(k, has_mount ? std::optional(cam.mount) : std::nullopt);
  // Flow for the fit and the depth stage: the sequence's, or a smooth synthetic field.
  FlowField synthetic(k.width, k.height);
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x)
      synthetic.u(x, y) = 0.01f * float(x - k.width / 2), synthetic.v(x, y) = 0.01f * float(y - k.height / 2) + 0.5f;

  json j;
  j["device"] = ctx.device_name();
  j["input"] = source;
  j["size"] = fmt::format("{}x{}", k.width, k.height);
  if (!o.json) fmt::print("mrnav bench ego on {} ({}), {}x{}\n", ctx.device_name(), source, k.width, k.height);

  // Single kernels, one submit each (GPU timestamps; wall time includes the submit and wait), at full
  // resolution (the pipeline runs the flow fit and the depth stage on its depth grid, every 2nd pixel).
  {
    gpu::FrameRing ring(ctx, 1, 8, 64);
    const PyramidParams pp;
    ImagePyramid pa(ctx, ops, k.width, k.height, pp), pb(ctx, ops, k.width, k.height, pp);
    gpu::Buffer fa(ctx, vision::float_bytes(k.width, k.height)), fb(ctx, vision::float_bytes(k.width, k.height));
    gpu::upload(ctx, fa, frames[0].data(), frames[0].bytes());
    gpu::upload(ctx, fb, frames[1].data(), frames[1].bytes());
    ctx.submit_and_wait([&](gpu::CommandList& cmd) {
      pa.record(cmd, fa);
      pb.record(cmd, fb);
    });
    Egomotion ego(ctx, ops, k, pa.geometry());
    ego.set_basis(bases.rho);
    Motion m;
    m.rotation = Eigen::Vector3d(0.001, 0.002, 0.0);
    m.translation = Eigen::Vector3d(0, 0, 0.01);
    const PassSpec spec{Robust::Tukey, 20.0, 5.0};
    json kernels = json::array();
    if (!o.json) fmt::print("\n{:<38} {:>9} {:>9} {:>9}\n", "kernel (one submit)", "GPU ms", "wall ms", "CPU ms");
    auto row = [&](const std::string& name, Timing t) {
      kernels.push_back({{"kernel", name}, {"gpu_ms", t.gpu_ms}, {"wall_ms", t.wall_ms}, {"cpu_ms", t.cpu_ms}});
      if (!o.json) fmt::print("{:<38} {:>9.3f} {:>9.3f} {:>9.3f}\n", name, t.gpu_ms, t.wall_ms, t.cpu_ms);
    };
    row("empty submit", time_submit(ctx, ring, o.repeat, [](gpu::CommandList&) {}));
    // A plain per-pixel kernel of the foundation, as a yardstick of how loaded the machine is.
    gpu::Buffer gx(ctx, vision::float_bytes(k.width, k.height)), gy(ctx, vision::float_bytes(k.width, k.height));
    row("yardstick: ImageOps gradient", time_submit(ctx, ring, o.repeat, [&](gpu::CommandList& cmd) {
          ops.gradient(cmd, fa, gx, gy, k.width, k.height);
        }));
    for (int l = 0; l < ego.level_count(); ++l)
      for (const bool esm : {true, false})
        row(fmt::format("photometric pass L{} ({}x{}){}", l, ego.level(l).width, ego.level(l).height,
                        esm ? "" : " no ESM"),
            time_submit(ctx, ring, o.repeat, [&](gpu::CommandList& cmd) {
              PassSpec s = spec;
              s.esm = esm;
              ego.record_photometric(cmd, l, pa.level(l), pb.level(l), Transfer::of(m), s);
            }));
    gpu::Buffer u(ctx, vision::float_bytes(k.width, k.height)), v(ctx, vision::float_bytes(k.width, k.height));
    const FlowField& f0 = flows.empty() ? synthetic : flows[0];
    gpu::upload(ctx, u, f0.u.data(), f0.u.bytes());
    gpu::upload(ctx, v, f0.v.data(), f0.v.bytes());
    Egomotion fit(ctx, ops, k, {{k.width, k.height, 1.0, 1.0}});
    fit.set_basis(bases.rho);
    for (const int groups : {16, 32, 128}) {
      EgoParams gp;
      gp.max_groups = groups;
      Egomotion fg(ctx, ops, k, {{k.width, k.height, 1.0, 1.0}}, gp);
      fg.set_basis(bases.rho);
      for (const int stride : {1, 2})
        row(fmt::format("flow-fit pass, stride {}, {} groups", stride, groups),
            time_submit(ctx, ring, o.repeat, [&](gpu::CommandList& cmd) {
              fg.record_flow_fit(cmd, u, v, Transfer::of(m), PassSpec{Robust::Tukey, 2.0, 0.5, stride});
            }));
    }
    for (const int groups : {16, 32}) {
      EgoParams gp;
      gp.max_groups = groups;
      Egomotion eg(ctx, ops, k, pa.geometry(), gp);
      eg.set_basis(bases.rho);
      row(fmt::format("photometric pass L0, {} groups", groups), time_submit(ctx, ring, o.repeat, [&](gpu::CommandList& cmd) {
            eg.record_photometric(cmd, 0, pa.level(0), pb.level(0), Transfer::of(m), spec);
          }));
    }
    DepthFusion depth(ctx, cam, bases.rho);
    std::map<std::string, std::vector<double>> stage_ms;
    std::vector<double> depth_wall;
    for (int i = 0; i < o.repeat; ++i) {
      const int64_t t0 = monotonic_ns();
      auto slot = ring.begin();
      if (!slot) throw Error(slot.error().what);
      depth.record((*slot)->cmd(), u, v, m, true);
      if (auto r = ring.submit(**slot); !r) throw Error(r.error().what);
      if (auto r = ring.wait(**slot); !r) throw Error(r.error().what);
      depth_wall.push_back(double(monotonic_ns() - t0) * 1e-6);
      for (const auto& t : (*slot)->timings()) stage_ms[t.name].push_back(t.gpu_ms);
    }
    double depth_gpu = 0;
    for (const char* name : {"rotational subtraction", "inverse depth", "depth map", "depth columns", "depth propagation"}) {
      const double t = stage_ms.count(name) ? stats::median(stage_ms[name]) : 0.0;
      depth_gpu += t;
      row(fmt::format("  {}", name), {t, 0.0, 0.0});
    }
    row("depth stage (5 kernels, 320x240)", {depth_gpu, stats::median(depth_wall), 0.0});
    row("pyramid of one frame (excluded)", time_submit(ctx, ring, o.repeat, [&](gpu::CommandList& cmd) { pa.record(cmd, fa); }));
    j["kernels"] = kernels;
  }

  // The whole stage per pair, for a few configurations, one after the other in this run.
  struct Config {
    const char* name;
    MotionMethod method;
    int finest_level;
    int iterations;
  };
  const Config configs[] = {{"gradients (default passes)", MotionMethod::Gradients, 0, 3},
                            {"gradients, to half resolution", MotionMethod::Gradients, 1, 3},
                            {"flow fit (the pipeline's)", MotionMethod::Flow, 0, 3}};
  json rows = json::array();
  if (!o.json)
    fmt::print("\n{:<32} {:>8} {:>9} {:>9} {:>9} {:>9} {:>8}\n", "pipeline per pair (median)", "passes", "grad ms",
               "fit ms", "depth ms", "total ms", "rate Hz");
  for (const auto& c : configs) {
    PipelineParams p;
    p.method = c.method;
    p.estimate_both = false;  // the frame path runs only the method it uses
    p.gradients.finest_level = c.finest_level;
    p.gradients.iterations = c.iterations;
    EgoPipeline pipe(ctx, ops, cam, bases, p);
    std::vector<double> ego_ms, fit_ms, depth_ms, total, passes;
    for (size_t i = 0; i < frames.size(); ++i) {
      PairExtras ex;
      ex.flow = i > 0 ? (flows.size() >= i ? &flows[i - 1] : &synthetic) : nullptr;
      ex.distance = 0.01;
      auto r = pipe.push(frames[i], ex);
      if (!r) throw Error(r.error().what);
      if (!*r) continue;
      const PairResult& res = **r;
      ego_ms.push_back(res.ego_ms);
      fit_ms.push_back(res.flow_fit_ms);
      depth_ms.push_back(res.depth_ms);
      passes.push_back(res.used().passes);
      // Everything but the pyramid and the flow: basis reduction, the used estimate's passes, depth stage.
      total.push_back(res.ego_ms + res.flow_fit_ms + res.depth_ms);
    }
    const double t = stats::median(total);
    rows.push_back({{"config", c.name}, {"passes", stats::median(passes)}, {"egomotion_ms", stats::median(ego_ms)},
                    {"flow_fit_ms", stats::median(fit_ms)}, {"depth_ms", stats::median(depth_ms)},
                    {"total_ms", t}, {"rate_hz", 1000.0 / t}});
    if (!o.json)
      fmt::print("{:<32} {:>8.0f} {:>9.2f} {:>9.2f} {:>9.2f} {:>9.2f} {:>8.1f}\n", c.name, stats::median(passes),
                 stats::median(ego_ms), stats::median(fit_ms), stats::median(depth_ms), t, 1000.0 / t);
  }
  j["pipeline"] = rows;
  if (o.json) print_json(j.dump());
  return kExitOk;
}

Runner bench_setup(CLI::App& cmd) {
  auto o = std::make_shared<BenchOptions>();
  cmd.add_option("--sequence", o->sequence, "a rendered sequence (default: the shared TUM pair at 320x240)");
  cmd.add_option("--data", o->data, "the shared data folder (default: $MRNAV_DATA, else ../shared/data)");
  cmd.add_option("--frames", o->frames, "frames of the stream")->capture_default_str();
  cmd.add_option("--repeat", o->repeat, "runs per kernel timing")->capture_default_str();
  cmd.add_flag("--json", o->json, "Print one JSON object");
  return [o] { return run_bench(*o); };
}

Register bench_reg("bench", "ego-kernels", "Egomotion + rotational subtraction + inverse depth: kernels and the stage per pair",
                   bench_setup);

}  // namespace
}  // namespace mrnav::cli
