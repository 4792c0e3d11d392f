// mrnav bench flow: TV-L1 on the GPU against OpenCV's DualTVL1 (defaults) and DIS (medium preset) on every
// shared pair with ground truth, all in this one process, in rounds of one run of each method; then the
// video preset's frame rate on the Sintel frames resized to 320x240 and 160x120, with its end-point error
// next to the quality preset's at the same size. `--part photometric`: the end-point error of each preset
// with and without the structure-texture preprocessing (TvL1Params::texture), on the clean pairs and with
// a gain and a vignette applied to the second frame of each (docs/optical-flow.md).
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <thread>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "command.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/core/log.hpp"
#include "mrnav/core/stats.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/gpu/context.hpp"
#include "mrnav/vision/flow_peers.hpp"
#include "mrnav/vision/tvl1.hpp"
#include "mrnav/vision/tvl1_ref.hpp"

namespace mrnav::cli {
namespace {

namespace fs = std::filesystem;
using vision::TvL1Params;

struct Pair {
  std::string name;
  fs::path image0, image1, truth;
};

// The shared data: --data, else $MRNAV_DATA, else <source>/../shared/data (this file's own path tells
// the binary where its source tree is).
fs::path data_dir(const std::string& option) {
  if (!option.empty()) return option;
  if (const char* env = std::getenv("MRNAV_DATA"); env && *env) return env;
  return fs::path(__FILE__).parent_path().parent_path().parent_path().parent_path() / "shared" / "data";
}

std::vector<Pair> pairs(const fs::path& data) {
  const fs::path flow = data / "flow";
  std::vector<Pair> all{
      {"Middlebury Grove3", flow / "middlebury-grove3/frame10.png", flow / "middlebury-grove3/frame11.png",
       flow / "middlebury-grove3/flow10.flo"},
      {"Sintel alley_1 clean", flow / "sintel-alley_1/clean/frame_0002.png",
       flow / "sintel-alley_1/clean/frame_0003.png", flow / "sintel-alley_1/gt/frame_0002.flo"},
      {"Sintel alley_1 final", flow / "sintel-alley_1/final/frame_0002.png",
       flow / "sintel-alley_1/final/frame_0003.png", flow / "sintel-alley_1/gt/frame_0002.flo"},
  };
  for (const Pair& p : all)
    for (const fs::path& f : {p.image0, p.image1, p.truth})
      if (!fs::exists(f))
        throw InputError(fmt::format("{}: missing (is --data or $MRNAV_DATA the shared data folder?)", f.string()));
  return all;
}

// One method on one pair: how to run it, and its timed runs.
struct Method {
  std::function<FlowField()> run;
  std::vector<double> ms;  // per round
  FlowField flow;          // of the last run
  double median_ms() const { return stats::median(ms); }
};

// Each method once as a warm-up (first touch of buffers and caches, lazy initialisation), then `repeat`
// rounds of one timed run of each, in turn. The runs of one round are seconds apart, so their ratios
// share the machine's speed of the moment: on a shared 2-core machine it swings 2 to 4x within minutes,
// which skews ratios of methods timed one after the other (OpenCV's TV-L1 takes seconds a run).
void run_rounds(const std::vector<Method*>& methods, int repeat) {
  for (Method* m : methods) m->flow = m->run();
  for (int r = 0; r < repeat; ++r)
    for (Method* m : methods) {
      const int64_t t0 = monotonic_ns();
      m->flow = m->run();
      m->ms.push_back(ns_to_ms(monotonic_ns() - t0));
    }
}

// The median over rounds of a's time over b's.
double median_ratio(const Method& a, const Method& b) {
  std::vector<double> r;
  for (size_t i = 0; i < a.ms.size() && i < b.ms.size(); ++i) r.push_back(a.ms[i] / b.ms[i]);
  return r.empty() ? std::nan("") : stats::median(r);
}

double epe_of(const Method& m, const FlowField& truth) { return vision::ref::end_point_error(m.flow, truth).mean; }

int total_iterations(const vision::TvL1Pair& pair) {
  int n = 0;
  for (int k : pair.flow().iterations()) n += k;
  return n;
}

// Resized sequence for the video rows: grey frames and the ground truth of frames 2 -> 3 scaled to size.
struct Sequence {
  std::vector<ImageU8> frames;
  FlowField truth;  // between frames[1] and frames[2]
};

Sequence resized_sequence(const fs::path& data, const std::string& pass, int w, int h) {
  Sequence s;
  for (int i = 1; i <= 4; ++i)
    s.frames.push_back(vision::resize_area(
        io::read_gray(data / fmt::format("flow/sintel-alley_1/{}/frame_{:04d}.png", pass, i)), w, h));
  s.truth = vision::resize_flow(io::read_flo(data / "flow/sintel-alley_1/gt/frame_0002.flo"), w, h);
  return s;
}

struct VideoRow {
  int width, height;
  double fps;         // throughput, two frames in flight
  double latency_ms;  // one frame alone: upload, record, submit, wait
  uint32_t dispatches;  // per frame (conversion, pyramid, flow)
  double epe_video, epe_quality;
};

// The stream as the daemon's GPU thread runs it: a ring of two frame slots, each with its own 8-bit
// upload and float frame buffers; per frame, the frame into the slot's mapped upload buffer, one
// command buffer (copy, conversion, pyramid, flow), submit; the next frame is recorded while this one
// runs, and a slot is reused once its previous frame is done. Frames cycle through the four frames.
VideoRow run_video(gpu::Context& ctx, const Sequence& seq, int frames, int repeat) {
  const int w = seq.frames[0].width(), h = seq.frames[0].height();
  const TvL1Params video = TvL1Params::preset("video");
  vision::ImageOps ops(ctx);
  vision::TvL1Flow flow(ctx, ops, w, h, video);
  gpu::FrameRing ring(ctx, 2, 8, 2 * flow.max_dispatches() + 16);
  struct SlotBuffers {
    gpu::Buffer upload, bytes, grey;
  };
  std::vector<SlotBuffers> slots;
  const vk::DeviceSize words = (vk::DeviceSize(w) * vk::DeviceSize(h) + 3) / 4 * 4;
  for (uint32_t i = 0; i < ring.size(); ++i)
    slots.push_back({gpu::Buffer(ctx, words, gpu::MemoryUse::Upload), gpu::Buffer(ctx, words),
                     gpu::Buffer(ctx, vision::float_bytes(w, h))});
  uint32_t dispatches = 0;
  auto submit = [&](const ImageU8& img) -> gpu::FrameSlot& {
    auto slot = ring.begin();  // waits for this slot's previous frame
    if (!slot) throw Error(slot.error().what);
    SlotBuffers& b = slots[(*slot)->index()];
    std::memcpy(b.upload.mapped(), img.data(), img.size());
    gpu::CommandList& cmd = (*slot)->cmd();
    cmd.copy(b.upload, b.bytes, words);
    // 8-bit frame written by the copy, read by the conversion
    cmd.barrier(gpu::Hazard::TransferToCompute);
    ops.to_float(cmd, vision::PixelFormat::Grey, b.bytes, w, b.grey, w, h);
    // float frame written by the conversion, read by the pyramid
    cmd.barrier(gpu::Hazard::ComputeToCompute);
    flow.record_frame(cmd, b.grey);
    dispatches = cmd.dispatches();
    if (auto r = ring.submit(**slot); !r) throw Error(r.error().what);
    return **slot;
  };
  auto wait = [&](gpu::FrameSlot& slot) {
    if (auto r = ring.wait(slot); !r) throw Error(r.error().what);
  };
  // Accuracy: the stream 1, 2, 3 (the flow 2 -> 3 warm-started from 1 -> 2).
  for (int i = 0; i < 3; ++i) wait(submit(seq.frames[size_t(i)]));
  FlowField out(w, h);
  gpu::download(ctx, flow.u(), out.u.data(), out.u.bytes());
  gpu::download(ctx, flow.v(), out.v.data(), out.v.bytes());
  VideoRow row{w, h, 0, 0, dispatches, vision::ref::end_point_error(out, seq.truth).mean, 0};
  std::vector<double> rates, latencies;
  for (int r = 0; r < repeat; ++r) {
    const int64_t t0 = monotonic_ns();
    for (int i = 0; i < frames; ++i) submit(seq.frames[size_t(i % 4)]);
    ring.wait_idle();
    rates.push_back(frames / ns_to_s(monotonic_ns() - t0));
    const int64_t t1 = monotonic_ns();
    for (int i = 0; i < 10; ++i) wait(submit(seq.frames[size_t(i % 4)]));
    latencies.push_back(ns_to_ms(monotonic_ns() - t1) / 10);
  }
  row.fps = stats::median(rates);
  row.latency_ms = stats::median(latencies);
  return row;
}

// The 1-minute load average (Linux), to read the timings against: other work on a small machine slows a
// device that runs on the CPU (lavapipe) and OpenCV alike, but not by the same factor. NaN elsewhere.
double load_average() {
  std::ifstream in("/proc/loadavg");
  double v = std::nan("");
  in >> v;
  return v;
}

struct Options {
  bool json = false;
  std::string data;
  int repeat = 3;
  int frames = 200;
  bool skip_opencv_tvl1 = false;
  std::string part = "all";
  double gain = 0.9, vignette = 0.3;  // --part photometric: the change applied to each pair's second frame
};

// The flow-grid pathway's settings (config/mrnavd.toml [flow], pathways::flow_params): the fast preset on
// raw grey levels with ten times the data weight.
TvL1Params flow_grid_params() {
  TvL1Params p = TvL1Params::preset("fast");
  p.lambda = 1.5;
  p.normalize = false;
  return p;
}

// End-point error per preset, texture off and on, clean and with the photometric change.
int run_photometric(const Options& o, gpu::Context& ctx, const std::vector<Pair>& all) {
  nlohmann::json j;
  j["device"] = ctx.device_name();
  j["gain"] = o.gain;
  j["vignetting"] = o.vignette;
  const std::vector<std::pair<std::string, TvL1Params>> presets{
      {"quality", TvL1Params::preset("quality")}, {"fast", TvL1Params::preset("fast")}, {"flow-grid", flow_grid_params()}};
  if (!o.json) {
    fmt::print("end-point error (px) with the second frame of each pair times gain {:g} and vignetting {:g} "
               "(ref::gain_and_vignette), TV-L1 on the image (plain) or on its texture:\n",
               o.gain, o.vignette);
    fmt::print("| pair | preset | clean plain | clean texture | changed plain | changed texture |\n");
    fmt::print("| --- | --- | --- | --- | --- | --- |\n");
  }
  for (const Pair& p : all) {
    const ImageU8 a = io::read_gray(p.image0), b = io::read_gray(p.image1);
    const ImageU8 changed = vision::ref::gain_and_vignette(b, o.gain, o.vignette);
    const FlowField truth = io::read_flo(p.truth);
    for (const auto& [name, base] : presets) {
      spdlog::info("{}: {} photometric", p.name, name);
      double epe[2][2];  // [texture][changed]
      for (int t = 0; t < 2; ++t) {
        TvL1Params params = base;
        params.texture = t == 1;
        vision::TvL1Pair pair(ctx, a.width(), a.height(), params);
        for (int c = 0; c < 2; ++c)
          epe[t][c] = vision::ref::end_point_error(pair.run(a, c ? changed : b).flow, truth).mean;
      }
      j["rows"].push_back({{"pair", p.name}, {"preset", name}, {"clean_plain", epe[0][0]},
                           {"clean_texture", epe[1][0]}, {"changed_plain", epe[0][1]},
                           {"changed_texture", epe[1][1]}});
      if (!o.json)
        fmt::print("| {} | {} | {:.3f} | {:.3f} | {:.3f} | {:.3f} |\n", p.name, name, epe[0][0], epe[1][0], epe[0][1],
                   epe[1][1]);
    }
  }
  if (o.json) print_json(j.dump());
  return kExitOk;
}

int run(const Options& o) {
  const fs::path data = data_dir(o.data);
  const std::vector<Pair> all = pairs(data);
  gpu::Context ctx;
  if (o.part == "photometric") return run_photometric(o, ctx, all);
  const TvL1Params quality = TvL1Params::preset("quality"), fast = TvL1Params::preset("fast");

  nlohmann::json j;
  j["device"] = ctx.device_name();
  j["repeat"] = o.repeat;
  const double load = load_average();
  j["load_average"] = load;
  if (!o.json)
    fmt::print("mrnav bench flow on {} ({} CPUs, load average {:.2f} at the start)\n", ctx.device_name(),
               std::thread::hardware_concurrency(), load);
  if (!o.json && o.part != "video") {
    fmt::print("{} rounds of one timed run per method after a warm-up; end-point error / median ms per pair;\n"
               "ratios: median over the rounds of the times within a round:\n",
               o.repeat);
    fmt::print("| pair | mrnav quality | mrnav fast | OpenCV TV-L1 default | OpenCV DIS medium "
               "| OpenCV TV-L1 / mrnav quality | OpenCV TV-L1 / mrnav fast |\n");
    fmt::print("| --- | --- | --- | --- | --- | --- | --- |\n");
  }
  for (const Pair& p : all) {
    if (o.part == "video") break;
    const ImageU8 a = io::read_gray(p.image0), b = io::read_gray(p.image1);
    const FlowField truth = io::read_flo(p.truth);
    spdlog::info("{}: mrnav quality, mrnav fast, {}OpenCV DIS, {} rounds", p.name,
                 o.skip_opencv_tvl1 ? "" : "OpenCV DualTVL1, ", o.repeat);
    vision::TvL1Pair pq(ctx, a.width(), a.height(), quality), pf(ctx, a.width(), a.height(), fast);
    vision::OpenCvFlow tvl1("tvl1"), dis("dis-medium");
    Method mq{[&] { return pq.run(a, b).flow; }}, mf{[&] { return pf.run(a, b).flow; }},
        tv{[&] { return tvl1.calc(a, b); }}, di{[&] { return dis.calc(a, b); }};
    std::vector<Method*> methods{&mq, &mf, &di};
    if (!o.skip_opencv_tvl1) methods.push_back(&tv);
    run_rounds(methods, o.repeat);
    const double eq = epe_of(mq, truth), ef = epe_of(mf, truth), ed = epe_of(di, truth);
    const double tv_epe = o.skip_opencv_tvl1 ? std::nan("") : epe_of(tv, truth);
    const double tv_ms = o.skip_opencv_tvl1 ? std::nan("") : tv.median_ms();
    const double rq = median_ratio(tv, mq), rf = median_ratio(tv, mf);
    j["pairs"].push_back(
        {{"pair", p.name},
         {"width", a.width()},
         {"height", a.height()},
         {"mrnav_quality", {{"epe", eq}, {"ms", mq.median_ms()}, {"iterations", total_iterations(pq)}}},
         {"mrnav_fast", {{"epe", ef}, {"ms", mf.median_ms()}, {"iterations", total_iterations(pf)}}},
         {"opencv_tvl1", {{"epe", tv_epe}, {"ms", tv_ms}}},
         {"opencv_dis_medium", {{"epe", ed}, {"ms", di.median_ms()}}},
         {"ratio_opencv_tvl1_to_quality", rq},
         {"ratio_opencv_tvl1_to_fast", rf}});
    if (!o.json)
      fmt::print("| {} {}x{} | {:.3f} px / {:.0f} ms | {:.3f} px / {:.0f} ms | {:.3f} px / {:.0f} ms "
                 "| {:.3f} px / {:.0f} ms | {:.1f}x | {:.1f}x |\n",
                 p.name, a.width(), a.height(), eq, mq.median_ms(), ef, mf.median_ms(), tv_epe, tv_ms, ed,
                 di.median_ms(), rq, rf);
  }

  if (!o.json && o.part != "pairs") {
    fmt::print("\nvideo preset on Sintel alley_1 resized (a stream, one command buffer per frame, two frames in "
               "flight;\n"
               "latency: one frame alone, upload to flow done):\n");
    fmt::print("| size | pass | frames/s | latency ms | dispatches per frame | EPE video (2->3, warm) "
               "| EPE quality (same size) | ratio |\n");
    fmt::print("| --- | --- | --- | --- | --- | --- | --- | --- |\n");
  }
  for (auto [w, h] : {std::pair{320, 240}, std::pair{160, 120}}) {
    if (o.part == "pairs") break;
    for (const std::string pass : {"clean", "final"}) {
      const Sequence seq = resized_sequence(data, pass, w, h);
      spdlog::info("video {}x{} {}", w, h, pass);
      VideoRow row = run_video(ctx, seq, o.frames, o.repeat);
      vision::TvL1Pair pair(ctx, w, h, quality);
      row.epe_quality = vision::ref::end_point_error(pair.run(seq.frames[1], seq.frames[2]).flow, seq.truth).mean;
      j["video"].push_back({{"width", w}, {"height", h}, {"pass", pass}, {"fps", row.fps},
                            {"latency_ms", row.latency_ms}, {"dispatches", row.dispatches},
                            {"epe_video", row.epe_video},
                            {"epe_quality", row.epe_quality}, {"epe_ratio", row.epe_video / row.epe_quality}});
      if (!o.json)
        fmt::print("| {}x{} | {} | {:.1f} | {:.2f} | {} | {:.3f} px | {:.3f} px | {:.2f} |\n", w, h, pass, row.fps,
                   row.latency_ms, row.dispatches, row.epe_video, row.epe_quality, row.epe_video / row.epe_quality);
    }
  }
  if (o.json) print_json(j.dump());
  return kExitOk;
}

Runner setup(CLI::App& cmd) {
  auto o = std::make_shared<Options>();
  cmd.add_flag("--json", o->json, "Print one JSON object");
  cmd.add_option("--data", o->data, "Shared data folder (default $MRNAV_DATA, else <source>/../shared/data)");
  cmd.add_option("--repeat", o->repeat, "Timed runs per method and pair (median reported)")->check(CLI::Range(1, 100));
  cmd.add_option("--frames", o->frames, "Frames per video-rate measurement")->check(CLI::Range(10, 100000));
  cmd.add_flag("--skip-opencv-tvl1", o->skip_opencv_tvl1, "Leave out OpenCV's TV-L1 (slow) while iterating");
  cmd.add_option("--part", o->part, "all, pairs, video or photometric (not part of all)")
      ->check(CLI::IsMember({"all", "pairs", "video", "photometric"}));
  cmd.add_option("--gain", o->gain, "photometric: gain of each pair's second frame")->check(CLI::Range(0.1, 10.0));
  cmd.add_option("--vignette", o->vignette, "photometric: vignetting of each pair's second frame (corner loss)")
      ->check(CLI::Range(0.0, 0.9));
  return [o] { return run(*o); };
}

Register reg("bench", "flow", "TV-L1 against OpenCV on the shared pairs, and the video preset's frame rate", setup);

}  // namespace
}  // namespace mrnav::cli
