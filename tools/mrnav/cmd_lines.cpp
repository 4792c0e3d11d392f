// mrnav lines IMAGE: Fast Line Finder line segments of one image, as a summary, JSON or a picture.
#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/gpu/context.hpp"
#include "mrnav/match/advice.hpp"
#include "mrnav/match/draw.hpp"
#include "mrnav/match/flf.hpp"

namespace mrnav::cli {
namespace {

struct Options {
  std::string image, png, truth;
  bool json = false;
  bool cpu = false;
  match::FlfParams flf;
  std::string fit = "axis";
};

Runner setup(CLI::App& cmd) {
  auto o = std::make_shared<Options>();
  cmd.add_option("IMAGE", o->image, "Image file (any OpenCV-readable format; colour is converted to grey)")->required();
  cmd.add_flag("--json", o->json, "Print one JSON object: lines (x1 y1 x2 y2 and attributes) and ms");
  cmd.add_option("--png", o->png, "Write the lines drawn over the image (colour = direction, tick = bright side)");
  cmd.add_option("--truth", o->truth, "Reference segments (York Urban lines.csv) to score recall against");
  cmd.add_flag("--cpu", o->cpu, "Run the per-pixel stage on the CPU reference instead of the GPU");
  cmd.add_option("--mag-thresh", o->flf.mag_thresh, "Gradient magnitude threshold (grey levels per pixel)")
      ->capture_default_str();
  cmd.add_option("--buckets", o->flf.n_buckets, "Orientation buckets over 360 degrees")->capture_default_str();
  cmd.add_flag("!--no-overlap", o->flf.overlap, "Single partition, no Burns voting");
  cmd.add_option("--bias", o->flf.bias_deg, "Favoured line orientations, degrees (0 horizontal, 90 vertical)");
  cmd.add_option("--bias-window", o->flf.bias_window_deg, "Keep only edges within this of a --bias orientation");
  cmd.add_option("--min-region", o->flf.min_region_px, "Smallest support region, pixels")->capture_default_str();
  cmd.add_option("--min-length", o->flf.min_length_px, "Shortest line, pixels")->capture_default_str();
  cmd.add_option("--fit", o->fit, "Line fit: axis (principal axis) or normal (mean gradient normal)")
      ->check(CLI::IsMember({"axis", "normal"}))->capture_default_str();
  return [o] {
    o->flf.fit = o->fit == "normal" ? match::FlfFit::GradientNormal : match::FlfFit::PrincipalAxis;
    o->flf.validate();
    const ImageU8 img = io::read_gray(o->image);
    match::LineSet lines;
    match::FlfStats st;
    std::string device = "cpu reference";
    double ms = 0;
    if (o->cpu) {
      const int64_t t0 = monotonic_ns();
      lines = match::detect_lines_cpu(img, o->flf, &st);
      ms = double(monotonic_ns() - t0) * 1e-6;
    } else {
      gpu::Context ctx(gpu::ContextOptions{.quiet = true});
      device = ctx.device_name();
      match::FlfDetector det(ctx, o->flf, img.width(), img.height());
      const int64_t t0 = monotonic_ns();
      if (auto r = det.detect(img, lines, &st); !r) throw Error(r.error().what);
      ms = double(monotonic_ns() - t0) * 1e-6;
    }
    std::optional<match::Recall> rec;
    if (!o->truth.empty()) rec = match::recall(match::read_line_csv(o->truth), lines);
    if (!o->png.empty()) {
      const viz::Rgb pic = match::draw_lines(img, lines);
      io::write_png_rgb(o->png, pic.width, pic.height, pic.pixels.data());
    }
    if (o->json) {
      nlohmann::json j = match::lines_to_json(lines, img.width(), img.height());
      j["image"] = o->image;
      j["ms"] = ms;
      j["device"] = device;
      j["support_px"] = st.support_px;
      if (rec) j["recall"] = {{"found", rec->found}, {"labelled", rec->total}, {"rate", rec->rate()}};
      print_json(j.dump());
    } else {
      fmt::print("{}: {} lines in {:.2f} ms ({}; {} support pixels, {} regions)\n", o->image, lines.size(), ms, device,
                 st.support_px, st.regions);
      if (rec) fmt::print("recall: {} of {} labelled segments ({:.3f})\n", rec->found, rec->total, rec->rate());
      if (!o->png.empty()) fmt::print("picture: {}\n", o->png);
    }
    return 0;
  };
}

Register reg(nullptr, "lines", "Fast Line Finder: line segments of an image", setup);

}  // namespace
}  // namespace mrnav::cli
