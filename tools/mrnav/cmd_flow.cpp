// mrnav flow A B -o OUT.flo: TV-L1 optical flow of an image pair on the GPU (or its CPU reference), with
// an optional colour-wheel picture (--png, or --dump DIR: the flow and the inputs as harness/pictures.hpp
// draws them) and the end-point error against a ground-truth .flo.
#include <filesystem>
#include <optional>

#include <fmt/core.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "command.hpp"
#include "mrnav/core/config.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/core/log.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/core/viz.hpp"
#include "mrnav/gpu/context.hpp"
#include "mrnav/harness/pictures.hpp"
#include "mrnav/vision/tvl1.hpp"
#include "mrnav/vision/tvl1_ref.hpp"

namespace mrnav::cli {
namespace {

namespace fs = std::filesystem;
using vision::TvL1Params;

// Every parameter of TvL1Params as an optional command-line override (applied after the preset and the
// config file), named as in the [flow] table with '-' for '_'.
struct Overrides {
  std::optional<double> lambda, theta, tau, zoom, min_size, presmooth_sigma, epsilon;
  std::optional<int> scales, check_every, median_radius;
  std::vector<int> warps, iterations;
  std::optional<bool> normalize, border_mask, warm_dual, warm_start;
  std::optional<std::string> interp;

  void add(CLI::App& cmd) {
    cmd.add_option("--lambda", lambda, "Weight of the data term");
    cmd.add_option("--theta", theta, "Coupling of u and v");
    cmd.add_option("--tau", tau, "Dual time step (<= 0.25)");
    cmd.add_option("--zoom", zoom, "Zoom factor between scales");
    cmd.add_option("--scales", scales, "At most this many scales");
    cmd.add_option("--min-size", min_size, "No scale whose diagonal is below this (px)");
    cmd.add_option("--presmooth-sigma", presmooth_sigma, "Gaussian presmoothing (0: none)");
    cmd.add_option("--normalize", normalize, "Stretch both images jointly to [0, 255] (true/false)");
    cmd.add_option("--warps", warps, "Warps per scale, finest first, the last for all coarser (e.g. 2,5)")
        ->delimiter(',');
    cmd.add_option("--iterations", iterations, "Most inner iterations per warp, per scale likewise (e.g. 20,300)")
        ->delimiter(',');
    cmd.add_option("--epsilon", epsilon, "Stop a warp when the mean squared change is <= epsilon^2");
    cmd.add_option("--check-every", check_every, "Test the stopping rule every N iterations (0: never)");
    cmd.add_option("--interp", interp, "Warping and upsampling: bicubic or bilinear")
        ->check(CLI::IsMember({"bicubic", "bilinear"}));
    cmd.add_option("--median-radius", median_radius, "Median filter of the flow after each warp: 0, 1 or 2");
    cmd.add_option("--border-mask", border_mask, "No data term where the warp leaves the image (true/false)");
    cmd.add_option("--warm-dual", warm_dual, "Carry the dual variable up the pyramid (true/false)");
    cmd.add_option("--warm-start", warm_start, "Streams: start from the previous flow (true/false)");
  }

  void apply(TvL1Params& p) const {
    auto set = [](auto& dst, const auto& src) {
      if (src) dst = *src;
    };
    set(p.lambda, lambda), set(p.theta, theta), set(p.tau, tau), set(p.zoom, zoom), set(p.min_size, min_size);
    set(p.presmooth_sigma, presmooth_sigma), set(p.epsilon, epsilon), set(p.scales, scales);
    set(p.check_every, check_every), set(p.median_radius, median_radius);
    if (!warps.empty()) p.warps = warps;
    if (!iterations.empty()) p.iterations = iterations;
    set(p.normalize, normalize), set(p.border_mask, border_mask), set(p.warm_dual, warm_dual);
    set(p.warm_start, warm_start);
    if (interp) p.interp = *interp == "bicubic" ? vision::Interp::Bicubic : vision::Interp::Bilinear;
  }
};

struct Options {
  std::string image0, image1, out, png, gt, config, preset, dump;
  bool json = false;
  bool reference = false;
  int repeat = 1;
  Overrides overrides;
};

ImageF to_float(const ImageU8& img) {
  ImageF f(img.width(), img.height());
  for (size_t i = 0; i < img.size(); ++i) f[i] = img[i];
  return f;
}

TvL1Params resolve_params(const Options& o) {
  TvL1Params p;
  if (!o.config.empty()) {
    const auto doc = config::Document::load(o.config);
    const config::Table flow = doc.root().table("flow");
    if (!o.preset.empty() && flow.has("preset"))
      throw InputError(fmt::format("{}: [flow] sets a preset and so does --preset: give one", o.config));
    p = TvL1Params::from_config(flow, o.preset.empty() ? "quality" : o.preset);
    doc.finish();
  } else {
    p = TvL1Params::preset(o.preset.empty() ? "quality" : o.preset);
  }
  o.overrides.apply(p);
  p.validate();
  return p;
}

int run(const Options& o) {
  const TvL1Params params = resolve_params(o);
  const ImageU8 a = io::read_gray(o.image0);
  const ImageU8 b = io::read_gray(o.image1);
  if (!a.same_size(b))
    throw InputError(fmt::format("{} is {}x{} but {} is {}x{}: the images must have the same size", o.image0,
                                 a.width(), a.height(), o.image1, b.width(), b.height()));
  std::optional<FlowField> truth;
  if (!o.gt.empty()) {
    truth = io::read_flo(o.gt);
    if (truth->width() != a.width() || truth->height() != a.height())
      throw InputError(fmt::format("{}: ground truth is {}x{}, the images {}x{}", o.gt, truth->width(),
                                   truth->height(), a.width(), a.height()));
  }
  const std::string preset = o.preset.empty() ? "quality" : o.preset;
  spdlog::debug("flow: images read");

  FlowField flow;
  double ms = 0.0;
  std::string device = "cpu reference";
  std::vector<int> iterations;
  std::vector<gpu::StageTime> stages;
  size_t pipelines = 0;
  if (o.reference) {
    const ImageF fa = to_float(a), fb = to_float(b);
    for (int r = 0; r < o.repeat; ++r) {
      const int64_t t0 = monotonic_ns();
      auto result = vision::ref::tvl1_flow(fa, fb, params);
      const double t = ns_to_ms(monotonic_ns() - t0);
      if (r == 0 || t < ms) ms = t;
      flow = std::move(result.flow);
      iterations = std::move(result.iterations);
    }
  } else {
    gpu::Context ctx;
    device = ctx.device_name();
    spdlog::debug("flow: Vulkan context ready");
    vision::TvL1Pair pair(ctx, a.width(), a.height(), params);
    pipelines = pair.pipelines();
    spdlog::debug("flow: TV-L1 set up, {} pipelines", pipelines);
    for (int r = 0; r < o.repeat; ++r) {
      auto result = pair.run(a, b);
      if (r == 0 || result.ms < ms) ms = result.ms, stages = result.stages;
      flow = std::move(result.flow);
    }
    iterations = pair.flow().iterations();
    spdlog::debug("flow: computed");
  }
  spdlog::debug("flow: device released");

  io::write_flo(o.out, flow);
  spdlog::debug("flow: written");
  if (!o.png.empty()) {
    const viz::Rgb rgb = viz::flow_to_rgb(flow);
    io::write_png_rgb(o.png, rgb.width, rgb.height, rgb.pixels.data());
  }
  if (!o.dump.empty()) {
    // Frame 0: the first image and the flow from it; frame 1: the second image.
    pipeline::PictureInputs first;
    first.input = &a;
    first.flow = &flow;
    first.caption = fmt::format("{} preset, {}", preset, device);
    harness::write_pictures(o.dump, 0, first);
    pipeline::PictureInputs second;
    second.input = &b;
    second.caption = first.caption;
    harness::write_pictures(o.dump, 1, second);
  }
  std::optional<vision::ref::Epe> epe;
  if (truth) epe = vision::ref::end_point_error(flow, *truth);
  int total = 0;
  for (int n : iterations) total += n;

  if (o.json) {
    nlohmann::json j{{"width", a.width()}, {"height", a.height()}, {"ms", ms}, {"device", device},
                     {"preset", preset}, {"out", o.out}, {"iterations", total}, {"iterations_per_warp", iterations},
                     {"params", vision::describe(params)}};
    for (const auto& s : stages) j["gpu_ms"][s.name] = s.gpu_ms;
    if (!o.reference) j["pipelines"] = pipelines;
    if (epe) j["epe"] = epe->mean, j["epe_pixels"] = epe->pixels;
    print_json(j.dump());
  } else {
    fmt::print("{}x{} flow in {:.1f} ms on {} ({} preset, {} inner iterations) -> {}\n", a.width(), a.height(), ms,
               device, preset, total, o.out);
    if (epe) fmt::print("end-point error {:.4f} px over {} pixels with known ground truth\n", epe->mean, epe->pixels);
  }
  return kExitOk;
}

Runner setup(CLI::App& cmd) {
  auto o = std::make_shared<Options>();
  cmd.add_option("image0", o->image0, "First image (any OpenCV-readable format; colour becomes grey)")->required();
  cmd.add_option("image1", o->image1, "Second image, same size")->required();
  cmd.add_option("-o,--out", o->out, "Output flow, Middlebury .flo")->required();
  cmd.add_option("--png", o->png, "Also write the flow as a colour-wheel picture");
  cmd.add_option("--dump", o->dump, "Write pictures to this directory: 00000-input.png, 00001-input.png, 00000-flow.png");
  cmd.add_option("--gt", o->gt, "Ground-truth .flo: report the mean end-point error");
  cmd.add_option("--preset", o->preset, "quality (default), fast or video")
      ->check(CLI::IsMember(TvL1Params::preset_names()));
  cmd.add_option("--config", o->config, "TOML file whose [flow] table sets the parameters");
  cmd.add_option("--repeat", o->repeat, "Run N times, report the fastest (pipelines are built once)")
      ->check(CLI::Range(1, 1000));
  cmd.add_flag("--reference", o->reference, "Run the CPU reference (double precision) instead of the GPU");
  cmd.add_flag("--json", o->json, "Print one JSON object");
  o->overrides.add(cmd);
  return [o] { return run(*o); };
}

Register reg(nullptr, "flow", "TV-L1 optical flow of an image pair (GPU), .flo out, EPE against ground truth", setup);

}  // namespace
}  // namespace mrnav::cli
