// mrnav bench flow: TV-L1 on the GPU against OpenCV's DualTVL1 (defaults) and DIS (medium preset) on every
// shared pair with ground truth, all in this one process, one method after the other; then the video
// preset's frame rate on the Sintel frames resized to 320x240 and 160x120, with its end-point error next
// to the quality preset's at the same size.
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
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

struct Measure {
  double epe = 0.0;
  double ms = 0.0;  // median of the timed runs
  int iterations = 0;
};

template <class Run>
Measure measure(int repeat, const FlowField& truth, Run&& run) {
  std::vector<double> times;
  FlowField flow;
  run(flow);  // warm-up: first-touch of buffers and caches, lazy initialisation
  for (int r = 0; r < repeat; ++r) {
    const int64_t t0 = monotonic_ns();
    run(flow);
    times.push_back(ns_to_ms(monotonic_ns() - t0));
  }
  return {vision::ref::end_point_error(flow, truth).mean, stats::median(times), 0};
}

Measure run_mrnav(gpu::Context& ctx, const TvL1Params& params, const ImageU8& a, const ImageU8& b,
                  const FlowField& truth, int repeat) {
  vision::TvL1Pair pair(ctx, a.width(), a.height(), params);
  Measure m = measure(repeat, truth, [&](FlowField& out) { out = pair.run(a, b).flow; });
  for (int n : pair.flow().iterations()) m.iterations += n;
  return m;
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
};

int run(const Options& o) {
  const fs::path data = data_dir(o.data);
  const std::vector<Pair> all = pairs(data);
  gpu::Context ctx;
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
    fmt::print("{} timed runs per method after a warm-up; median end-point error / ms per pair:\n", o.repeat);
    fmt::print("| pair | mrnav quality | mrnav fast | OpenCV TV-L1 default | OpenCV DIS medium "
               "| OpenCV TV-L1 / mrnav quality | OpenCV TV-L1 / mrnav fast |\n");
    fmt::print("| --- | --- | --- | --- | --- | --- | --- |\n");
  }
  for (const Pair& p : all) {
    if (o.part == "video") break;
    const ImageU8 a = io::read_gray(p.image0), b = io::read_gray(p.image1);
    const FlowField truth = io::read_flo(p.truth);
    spdlog::info("{}: mrnav quality", p.name);
    const Measure mq = run_mrnav(ctx, quality, a, b, truth, o.repeat);
    spdlog::info("{}: mrnav fast", p.name);
    const Measure mf = run_mrnav(ctx, fast, a, b, truth, o.repeat);
    Measure tv{};
    if (!o.skip_opencv_tvl1) {
      spdlog::info("{}: OpenCV DualTVL1", p.name);
      vision::OpenCvFlow tvl1("tvl1");
      tv = measure(o.repeat, truth, [&](FlowField& out) { out = tvl1.calc(a, b); });
    }
    spdlog::info("{}: OpenCV DIS", p.name);
    vision::OpenCvFlow dis("dis-medium");
    const Measure di = measure(o.repeat, truth, [&](FlowField& out) { out = dis.calc(a, b); });
    const double rq = tv.ms / mq.ms, rf = tv.ms / mf.ms;
    j["pairs"].push_back({{"pair", p.name},
                          {"width", a.width()},
                          {"height", a.height()},
                          {"mrnav_quality", {{"epe", mq.epe}, {"ms", mq.ms}, {"iterations", mq.iterations}}},
                          {"mrnav_fast", {{"epe", mf.epe}, {"ms", mf.ms}, {"iterations", mf.iterations}}},
                          {"opencv_tvl1", {{"epe", tv.epe}, {"ms", tv.ms}}},
                          {"opencv_dis_medium", {{"epe", di.epe}, {"ms", di.ms}}},
                          {"ratio_opencv_tvl1_to_quality", rq},
                          {"ratio_opencv_tvl1_to_fast", rf}});
    if (!o.json)
      fmt::print("| {} {}x{} | {:.3f} px / {:.0f} ms | {:.3f} px / {:.0f} ms | {:.3f} px / {:.0f} ms "
                 "| {:.3f} px / {:.0f} ms | {:.1f}x | {:.1f}x |\n",
                 p.name, a.width(), a.height(), mq.epe, mq.ms, mf.epe, mf.ms, tv.epe, tv.ms, di.epe, di.ms, rq, rf);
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
      row.epe_quality = run_mrnav(ctx, quality, seq.frames[1], seq.frames[2], seq.truth, 1).epe;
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
  cmd.add_option("--part", o->part, "all, pairs or video")->check(CLI::IsMember({"all", "pairs", "video"}));
  return [o] { return run(*o); };
}

Register reg("bench", "flow", "TV-L1 against OpenCV on the shared pairs, and the video preset's frame rate", setup);

}  // namespace
}  // namespace mrnav::cli
