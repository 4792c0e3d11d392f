// mrnav bases learn: translational basis flows learned from a sequence with known motion (bases.hpp).
#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/stats.hpp"
#include "mrnav/ego/bases.hpp"
#include "mrnav/ego/camera_model.hpp"
#include "mrnav/ego/sequence.hpp"

namespace mrnav::cli {
namespace {

using namespace mrnav::ego;

struct LearnOptions {
  std::string sequence;
  std::string out;
  std::string intrinsics;
  double constant_depth = 3.0;
  double lambda = 0.05;
  double smooth = 1.5;
  int max_frames = 0;
  bool json = false;
};

int run_learn(const LearnOptions& o) {
  std::optional<Intrinsics> k;
  if (!o.intrinsics.empty()) {
    // The size comes from the frames; parse with a placeholder and let read_sequence set it.
    k = parse_intrinsics(o.intrinsics, 1, 1);
  }
  const Sequence seq = read_sequence(o.sequence, k);
  if (!seq.has_poses()) throw InputError(fmt::format("{}: no poses: learning needs the known motion", o.sequence));
  if (!(o.lambda >= 0) || !(o.smooth >= 0)) throw InputError("--lambda and --smooth must be >= 0");
  const auto& cam = seq.camera();
  const Bases prior = prior_bases(cam.intrinsics, seq.has_mount() ? std::optional(cam.mount) : std::nullopt,
                                  PriorParams{.constant_depth = o.constant_depth});
  BasisLearner learner(cam.intrinsics);
  const int frames = o.max_frames > 0 ? std::min(o.max_frames, seq.frames()) : seq.frames();
  for (int i = 0; i + 1 < frames; ++i) {
    if (!seq.has_flow(i))
      throw InputError(fmt::format("{}: flow/{:06d}.flo is missing (learning uses the sequence's flow)", o.sequence, i));
    learner.add_pair(seq.flow(i), seq.motion(i));
  }
  if (learner.pairs() == 0) throw InputError(fmt::format("{}: no frame pairs", o.sequence));
  const Bases b = learner.finish(prior, LearnParams{.lambda_rel = o.lambda, .smooth_sigma = o.smooth});
  save_bases(o.out, b);
  std::vector<double> depth;
  for (float r : b.rho.pixels())
    if (r > 0) depth.push_back(1.0 / r);
  nlohmann::json j;
  j["out"] = o.out;
  j["pairs"] = learner.pairs();
  j["size"] = fmt::format("{}x{}", cam.intrinsics.width, cam.intrinsics.height);
  j["description"] = b.description;
  j["basis_depth_m"] = {{"p10", stats::percentile(depth, 10)}, {"median", stats::median(depth)},
                        {"p90", stats::percentile(depth, 90)}};
  if (o.json) print_json(j.dump());
  else
    fmt::print("wrote {}: {}x{}, {} pairs; basis depth p10 {:.2f} m, median {:.2f} m, p90 {:.2f} m\n", o.out,
               cam.intrinsics.width, cam.intrinsics.height, learner.pairs(), stats::percentile(depth, 10),
               stats::median(depth), stats::percentile(depth, 90));
  return kExitOk;
}

Runner setup(CLI::App& cmd) {
  auto o = std::make_shared<LearnOptions>();
  cmd.add_option("--sequence", o->sequence, "a sequence with poses and flow (mrnav sim render)")->required();
  cmd.add_option("--out", o->out, "the bases file to write")->required();
  cmd.add_option("--intrinsics", o->intrinsics, "fx,fy,cx,cy[,k1,k2,p1,p2,k3] when the sequence has no camera.toml");
  cmd.add_option("--constant-depth", o->constant_depth, "prior: depth where no floor is seen (m)")->capture_default_str();
  cmd.add_option("--lambda", o->lambda, "regularisation towards the prior, relative to the mean information")
      ->capture_default_str();
  cmd.add_option("--smooth", o->smooth, "information-weighted smoothing of the result, pixels")->capture_default_str();
  cmd.add_option("--frames", o->max_frames, "use at most this many frames (0: all)");
  cmd.add_flag("--json", o->json, "Print one JSON object");
  return [o] { return run_learn(*o); };
}

Register reg("bases", "learn", "Learn translational basis flows from a sequence with known motion", setup);

}  // namespace
}  // namespace mrnav::cli
