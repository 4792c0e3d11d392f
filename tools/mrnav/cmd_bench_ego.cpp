// mrnav bench ego: monocular two-view motion on real frame pairs against ground truth, every estimator
// and OpenCV's feature-based peer in this one run on the same pairs (docs/egomotion.md):
//   two-view   TV-L1 flow (quality preset) -> grid -> five-point RANSAC -> robust Sampson refinement;
//   flow-fit   the paper's fit to the same flow (prior bases), refined by the epipolar constraint;
//   gradients  the paper's photometric estimate from image gradients (prior bases), no flow;
//   orb        OpenCV ORB + cv::findEssentialMat (RANSAC) + cv::recoverPose, the same undistortion.
// Per estimator: rotation error median and p90, translation direction error median (a missing direction
// counts 90 degrees), and wall milliseconds per pair with the flow included where the estimator uses it.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <optional>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/core/log.hpp"
#include "mrnav/core/stats.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/ego/camera_model.hpp"
#include "mrnav/ego/evaluation.hpp"
#include "mrnav/ego/pipeline.hpp"
#include "mrnav/ego/sequence.hpp"
#include "mrnav/ego/two_view.hpp"
#include "mrnav/vision/tvl1.hpp"

namespace mrnav::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using namespace mrnav::ego;

struct Options {
  std::string sequence;
  std::string intrinsics;
  int gap = 1;
  int first = 0, last = -1;  // frame range (inclusive; -1: the last frame)
  std::string estimators = "all";
  int grid = TwoViewParams{}.grid_step;
  int border = TwoViewParams{}.border;
  int features = 2000;
  bool per_pair = false;
  bool no_backward = false;
  double fb = TwoViewParams{}.fb_threshold_px;
  std::string prewarp = "none";
  int prewarp_passes = TwoViewParams{}.prewarp_passes;
  bool json = false;
  std::string flow_cache;  // a folder of .flo files: read when present, else computed and written
};

struct Row {
  std::string name;
  std::vector<double> rot, dir, ms;
  int flagged = 0;  // pairs the estimator flagged (degenerate, no direction, not converged)
  json stats() const {
    return {{"rotation_error_deg", {{"median", stats::median(rot)}, {"p90", stats::percentile(rot, 90)}}},
            {"direction_error_deg", {{"median", stats::median(dir)}}},
            {"ms_per_pair", stats::median(ms)},
            {"flagged", flagged},
            {"pairs", rot.size()}};
  }
};

ImageU8 to_u8(const ImageF& f) {
  ImageU8 g(f.width(), f.height());
  for (size_t i = 0; i < f.size(); ++i) g[i] = uint8_t(std::clamp(std::lround(f[i]), 0L, 255L));
  return g;
}

Sequence open_sequence(const Options& o) {
  std::optional<Intrinsics> k;
  if (!o.intrinsics.empty()) {
    // The size comes from the first frame (an RGB-D pair folder has no intrinsics of its own).
    Sequence probe = read_sequence(o.sequence, Intrinsics{.fx = 1, .fy = 1});
    const ImageF f0 = read_grey_float(probe.frame_path(0));
    k = parse_intrinsics(o.intrinsics, f0.width(), f0.height());
  }
  return read_sequence(o.sequence, k);
}

int run(const Options& o) {
  if (o.gap < 1) throw InputError("--gap must be at least 1");
  const Sequence seq = open_sequence(o);
  if (!seq.has_poses()) throw InputError(fmt::format("{}: no ground truth (groundtruth.txt or pose_*.txt)", o.sequence));
  const int last = o.last < 0 ? seq.frames() - 1 : std::min(o.last, seq.frames() - 1);
  if (o.first < 0 || o.first + o.gap > last)
    throw InputError(fmt::format("{}: no pair {} frames apart in frames {}..{}", o.sequence, o.gap, o.first, last));
  const bool all = o.estimators == "all";
  auto wants = [&](const char* n) { return all || o.estimators.find(n) != std::string::npos; };
  const CameraFile cam = seq.camera();
  const Intrinsics& k = cam.intrinsics;

  gpu::Context ctx;
  const vision::ImageOps ops(ctx);
  vision::TvL1Pair tvl1(ctx, k.width, k.height, vision::TvL1Params::preset("quality"));
  std::optional<EgoPipeline> pipe;
  const bool paper = wants("flow-fit") || wants("gradients");
  if (paper) pipe.emplace(ctx, ops, cam, prior_bases(k, std::nullopt), PipelineParams{});
  TwoViewParams tvp;
  tvp.grid_step = o.grid;
  tvp.border = o.border;
  tvp.fb_threshold_px = o.fb;
  tvp.prewarp = parse_prewarp(o.prewarp);
  tvp.prewarp_passes = o.prewarp_passes;
  if (tvp.prewarp != Prewarp::None && o.no_backward) throw InputError("--prewarp needs the backward flow");

  std::map<std::string, Row> rows;
  const std::vector<std::string> order{"two-view", "flow-fit", "gradients", "orb"};
  for (const auto& n : order)
    if (wants(n.c_str())) rows[n].name = n;
  json pairs = json::array();
  if (!o.json)
    fmt::print("mrnav bench ego on {}: {} ({}x{}), frames {}..{}, gap {}, TV-L1 quality preset\n", ctx.device_name(),
               o.sequence, k.width, k.height, o.first, last, o.gap);
  for (int i = o.first; i + o.gap <= last; ++i) {
    const int j = i + o.gap;
    const ImageF a = seq.frame(i), b = seq.frame(j);
    const Motion truth = seq.motion(i, j);
    json pj = {{"a", i}, {"b", j}, {"truth_rotation_deg", rad2deg(truth.rotation.norm())}};
    auto record = [&](const std::string& name, const Motion& m, double ms, bool flagged, json extra = {}) {
      const PairError e = pair_error(m, truth);
      Row& r = rows[name];
      r.rot.push_back(e.rotation_deg);
      r.dir.push_back(e.direction_deg);
      r.ms.push_back(ms);
      r.flagged += flagged;
      extra["rotation_error_deg"] = e.rotation_deg;
      // The error rotation R_true^T R_est as a vector (camera axes of B), and the estimated angle: a
      // calibration or time-scale error shows as an error along the true axis, growing with the angle.
      const Eigen::Vector3d ev = rotation_vector(truth.rotation_matrix().transpose() * m.rotation_matrix());
      extra["rotation_error_vector_deg"] = {rad2deg(ev.x()), rad2deg(ev.y()), rad2deg(ev.z())};
      extra["rotation_deg"] = rad2deg(m.rotation.norm());
      extra["direction_error_deg"] = e.direction_deg;
      extra["ms"] = ms;
      pj[name] = extra;
    };
    std::optional<FlowField> flow, backward;
    double flow_ms = 0, backward_ms = 0;
    // The flow of (from, to), from the cache when it has it (its time then is not known: 0 ms).
    auto flow_of = [&](int from, int to, const ImageF& x, const ImageF& y, double& ms) {
      const fs::path cached =
          o.flow_cache.empty() ? fs::path{} : fs::path(o.flow_cache) / fmt::format("{:06d}-{:06d}.flo", from, to);
      if (!cached.empty() && fs::exists(cached)) return io::read_flo(cached);
      const int64_t t0 = monotonic_ns();
      FlowField f = tvl1.run(x, y).flow;
      ms = ns_to_ms(monotonic_ns() - t0);
      if (!cached.empty()) {
        fs::create_directories(cached.parent_path());
        io::write_flo(cached, f);
      }
      return f;
    };
    if (rows.count("two-view") || rows.count("flow-fit")) {
      flow = flow_of(i, j, a, b, flow_ms);
      if (rows.count("two-view") && !o.no_backward) backward = flow_of(j, i, b, a, backward_ms);
    }
    if (rows.count("two-view")) {
      const int64_t t0 = monotonic_ns();
      int plain_points = -1;
      std::optional<FlowField> tv_flow = flow, tv_backward = backward;
      if (tvp.prewarp != Prewarp::None) {
        plain_points = int(flow_correspondences(*flow, k, tvp, &*backward).size());
        TwoViewFlows f = two_view_flows(a, b, k, tvp, [&](const ImageF& x, const ImageF& y) { return tvl1.run(x, y).flow; },
                                        *flow, *backward);
        tv_flow = std::move(f.forward), tv_backward = std::move(f.backward);
      }
      const TwoViewEstimate e = estimate_two_view(*tv_flow, k, tvp, tv_backward ? &*tv_backward : nullptr);
      const double ms = flow_ms + backward_ms + ns_to_ms(monotonic_ns() - t0);
      // How well the flow fits the true motion: the robust scale of its Sampson errors under the truth.
      const Correspondences c = flow_correspondences(*tv_flow, k, tvp, tv_backward ? &*tv_backward : nullptr);
      auto sigma_at = [&](const Motion& m) {
        std::vector<double> r;
        for (size_t q = 0; q < c.size(); ++q) r.push_back(std::abs(sampson_error(c.a[q], c.b[q], m)));
        return 1.4826 * stats::median(r) * 0.5 * (k.fx + k.fy);
      };
      pj["truth_sigma_px"] = sigma_at(truth);
      // The same with one half of the truth swapped for the estimate's: which half the flow disputes.
      pj["truth_rotation_sigma_px"] = sigma_at({truth.rotation, e.motion.translation});
      pj["truth_direction_sigma_px"] = sigma_at({e.motion.rotation, truth.translation});
      record("two-view", e.motion, ms, e.flags != 0,
             {{"flags", e.flag_names()}, {"sigma_px", e.sigma_px}, {"rotation_sigma_deg", e.rotation_sigma_deg},
              {"direction_sigma_deg", e.direction_sigma_deg}, {"points", e.points}, {"plain_points", plain_points},
              {"initial_rotation_error_deg", rotation_error_deg(e.initial.rotation, truth.rotation)}});
    }
    if (paper) {
      pipe->reset();
      PairExtras ex;
      ex.flow = flow ? &*flow : nullptr;
      if (auto r = pipe->push(a); !r) throw Error(r.error().what);
      auto r = pipe->push(b, ex);
      if (!r) throw Error(r.error().what);
      const PairResult& res = **r;
      if (rows.count("flow-fit") && res.flow)
        record("flow-fit", res.flow->motion, flow_ms + res.flow_fit_ms, res.flow->flags != 0,
               {{"flags", res.flow->flag_names()}});
      if (rows.count("gradients") && res.gradients)
        record("gradients", res.gradients->motion, res.pyramid_ms + res.ego_ms, res.gradients->flags != 0,
               {{"flags", res.gradients->flag_names()}});
    }
    if (rows.count("orb")) {
      const ImageU8 a8 = to_u8(a), b8 = to_u8(b);
      const int64_t t0 = monotonic_ns();
      const OrbTwoView e = orb_two_view(a8, b8, k, o.features);
      record("orb", e.motion, ns_to_ms(monotonic_ns() - t0), !e.ok, {{"matches", e.matches}, {"inliers", e.inliers}});
    }
    if (o.per_pair && !o.json) {
      fmt::print("pair {:3d}-{:3d} (truth {:.2f} deg):", i, j, rad2deg(truth.rotation.norm()));
      for (const auto& n : order)
        if (pj.contains(n))
          fmt::print("  {} {:.3f}/{:.2f}", n, pj[n]["rotation_error_deg"].get<double>(),
                     pj[n]["direction_error_deg"].get<double>());
      fmt::print("\n");
    }
    pairs.push_back(pj);
  }
  json j = {{"device", ctx.device_name()}, {"sequence", o.sequence}, {"gap", o.gap}, {"first", o.first},
            {"last", last}, {"size", fmt::format("{}x{}", k.width, k.height)}};
  for (const auto& n : order)
    if (rows.count(n)) j["estimators"][n] = rows[n].stats();
  j["pairs"] = pairs;
  if (o.json) {
    print_json(j.dump());
    return kExitOk;
  }
  fmt::print("\n| estimator | pairs | rotation error median / p90 (deg) | direction error median (deg) | ms per pair | flagged |\n");
  fmt::print("| --- | --- | --- | --- | --- | --- |\n");
  for (const auto& n : order) {
    if (!rows.count(n)) continue;
    const Row& r = rows[n];
    fmt::print("| {} | {} | {:.3f} / {:.3f} | {:.2f} | {:.0f} | {} |\n", n, r.rot.size(), stats::median(r.rot),
               stats::percentile(r.rot, 90), stats::median(r.dir), stats::median(r.ms), r.flagged);
  }
  if (rows.count("two-view") && rows.count("orb")) {
    const Row &t = rows["two-view"], &c = rows["orb"];
    fmt::print("two-view / orb: rotation median {:.2f}, direction median {:.2f}\n",
               stats::median(t.rot) / stats::median(c.rot), stats::median(t.dir) / stats::median(c.dir));
  }
  return kExitOk;
}

Runner setup(CLI::App& cmd) {
  auto o = std::make_shared<Options>();
  cmd.add_option("--sequence", o->sequence, "a recorded folder (intrinsics.txt, groundtruth.txt, image_0/ or rgb/), "
                                            "an RGB-D pair folder or a rendered sequence")
      ->required();
  cmd.add_option("--intrinsics", o->intrinsics, "fx,fy,cx,cy[,k1,k2,p1,p2,k3] (needed for an RGB-D pair folder)");
  cmd.add_option("--gap", o->gap, "pairs (i, i + gap)")->capture_default_str();
  cmd.add_option("--first", o->first, "first frame")->capture_default_str();
  cmd.add_option("--last", o->last, "last frame (-1: the sequence's last)")->capture_default_str();
  cmd.add_option("--estimator", o->estimators, "all, or a list of two-view, flow-fit, gradients, orb")
      ->capture_default_str();
  cmd.add_option("--grid", o->grid, "two-view: pixels between grid correspondences")->check(CLI::Range(1, 64))
      ->capture_default_str();
  cmd.add_option("--border", o->border, "two-view: grid points this close to the edge are left out (pixels)")
      ->check(CLI::Range(0, 200))
      ->capture_default_str();
  cmd.add_option("--features", o->features, "orb: features per image")->capture_default_str();
  cmd.add_flag("--per-pair", o->per_pair, "print each pair's errors");
  cmd.add_option("--fb", o->fb, "two-view: forward-backward threshold, pixels")->capture_default_str();
  cmd.add_option("--prewarp", o->prewarp, "two-view: global pre-warp for large motion (none, rotation, homography)")
      ->check(CLI::IsMember({"none", "rotation", "homography"}))
      ->capture_default_str();
  cmd.add_option("--prewarp-passes", o->prewarp_passes, "two-view: pre-warps, each from the last estimate")
      ->check(CLI::Range(1, 5))
      ->capture_default_str();
  cmd.add_flag("--no-backward", o->no_backward, "two-view: no backward flow (no forward-backward check)");
  cmd.add_option("--flow-cache", o->flow_cache,
                 "a folder for the TV-L1 flows (FROM-TO.flo): read when there, else computed and written; "
                 "cached flows count 0 ms");
  cmd.add_flag("--json", o->json, "Print one JSON object");
  return [o] { return run(*o); };
}

Register reg("bench", "ego", "Two-view motion on real pairs: every estimator and OpenCV ORB + essential matrix, "
                             "against ground truth",
             setup);

}  // namespace
}  // namespace mrnav::cli
