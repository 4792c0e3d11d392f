// The profiler's outputs (profile.hpp): the table, the JSON object, the per-frame CSV and the plot.
#include <algorithm>
#include <cmath>
#include <sstream>

#include <fmt/core.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/harness/profile.hpp"

namespace mrnav::harness {

namespace {

const pipeline::Percentiles& shown(const StageStats& s) { return s.has_gpu ? s.gpu_ms : s.cpu_ms; }

// Milliseconds (and rates, percentages) in the JSON to 1 ns, i.e. six decimals.
double ms6(double x) { return std::round(x * 1e6) / 1e6; }

nlohmann::ordered_json percentiles_json(const pipeline::Percentiles& p) {
  return {{"p50", ms6(p.p50)}, {"p90", ms6(p.p90)}, {"p99", ms6(p.p99)}, {"max", ms6(p.max)}};
}

}  // namespace

std::string format_table(const ProfileReport& r) {
  std::string t;
  t += fmt::format("mrnav profile on {} ({}): {}\n", r.device, r.device_type, r.source);
  t += fmt::format("pathway {}, {}x{}, TV-L1 preset {}, goal: {}\n", r.pathway, r.width, r.height, r.preset, r.goal);
  t += fmt::format("{} frames measured after {} warm-up; GPU timestamps {}\n\n", r.frames.size(), r.warmup,
                   r.timestamps ? "on" : "off");
  t += fmt::format("{:<26} {:<5} {:>8} {:>8} {:>8} {:>8} {:>9} {:>7}\n", "stage (ms)", "where", "p50", "p90", "p99", "max",
                   "mean", "share");
  const double frame = r.frame_mean_ms > 0 ? r.frame_mean_ms : 1.0;
  for (const auto& s : r.stages) {
    const auto& p = shown(s);
    t += fmt::format("{:<26} {:<5} {:8.3f} {:8.3f} {:8.3f} {:8.3f} {:9.3f} {:6.1f}%\n", s.name, to_string(s.kind), p.p50,
                     p.p90, p.p99, p.max, s.mean_ms, 100.0 * s.mean_ms / frame);
  }
  t += fmt::format("{:-<26} {:-<5} {:-<8} {:-<8} {:-<8} {:-<8} {:-<9} {:-<7}\n", "", "", "", "", "", "", "", "");
  t += fmt::format("{:<26} {:<5} {:>8} {:>8} {:>8} {:>8} {:9.3f} {:6.1f}%\n", "sum of stages", "", "", "", "", "",
                   r.sum_of_stages_ms, 100.0 * r.sum_of_stages_ms / frame);
  t += fmt::format("{:<26} {:<5} {:>8} {:>8} {:>8} {:>8} {:9.3f} {:6.1f}%\n", "other/unaccounted", "", "", "", "", "",
                   r.unaccounted_ms, 100.0 * r.unaccounted_ms / frame);
  t += fmt::format("{:<26} {:<5} {:8.3f} {:8.3f} {:8.3f} {:8.3f} {:9.3f} {:6.1f}%\n", "frame", "", r.frame_ms.p50,
                   r.frame_ms.p90, r.frame_ms.p99, r.frame_ms.max, r.frame_mean_ms, 100.0);
  t += fmt::format("{:<26} {:<5} {:8.3f} {:8.3f} {:8.3f} {:8.3f}\n\n", "latency capture->command", "", r.latency_ms.p50,
                   r.latency_ms.p90, r.latency_ms.p99, r.latency_ms.max);
  t += fmt::format("rate {:.2f} fps with profiling (pipeline only; {:.2f} fps with the source's time)\n", r.fps, r.wall_fps);
  t += fmt::format("GPU submissions per frame {:.2f} (most {}), host waits per frame {:.2f} (most {})\n",
                   r.submissions_per_frame, r.most_submissions, r.host_waits_per_frame, r.most_host_waits);
  const auto& ov = r.profiling;
  if (ov.measured) {
    auto list = [](const std::vector<double>& v) {
      std::string s;
      for (double x : v) s += fmt::format("{}{:.2f}", s.empty() ? "" : " ", x);
      return s;
    };
    t += fmt::format("profiling on {:.2f} fps, off {:.2f} fps: overhead {:.2f}% ({} + {} frames in {} blocks each, ABBA",
                     ov.on_fps, ov.off_fps, ov.overhead_pct, ov.on_frames, ov.off_frames, ov.blocks);
    if (ov.blocks <= 12) t += fmt::format("; per block on [{}] off [{}]", list(ov.on_block_fps), list(ov.off_block_fps));
    t += ")\n";
    t += fmt::format("profiling on/off by the median frame: {:.3f} / {:.3f} ms, overhead {:.2f}%\n", ov.on_p50_ms,
                     ov.off_p50_ms, ov.overhead_p50_pct);
  }
  if (r.trace) {
    double gpu = 0.0;
    for (const auto& s : r.stages)
      if (s.kind == StageKind::Gpu) gpu += s.mean_ms;
    t += fmt::format("\nGPU dispatches (--trace: a timestamp after each), longest first:\n");
    t += fmt::format("{:<30} {:>9} {:>9} {:>12} {:>9} {:>7}\n", "kernel", "per frame", "ms/frame", "us/dispatch",
                     "max ms", "of GPU");
    for (const auto& d : r.dispatches)
      t += fmt::format("{:<30} {:9.1f} {:9.3f} {:12.1f} {:9.3f} {:6.1f}%\n", d.name, d.per_frame, d.mean_ms,
                       d.per_frame > 0 ? 1000.0 * d.mean_ms / d.per_frame : 0.0, d.max_ms,
                       gpu > 0 ? 100.0 * d.mean_ms / gpu : 0.0);
    t += fmt::format("{:<30} {:>9} {:9.3f} {:>12} {:>9} {:6.1f}%  (GPU stages {:.3f} ms)\n", "sum", "", r.dispatch_sum_ms,
                     "", "", gpu > 0 ? 100.0 * r.dispatch_sum_ms / gpu : 0.0, gpu);
  }
  t += fmt::format("dropped {}, errors {}\n", r.dropped, r.errors);
  for (const auto& n : r.not_run) t += fmt::format("not run: {}\n", n);
  return t;
}

std::string to_json(const ProfileReport& r) {
  nlohmann::ordered_json j;
  j["device"] = r.device;
  j["device_type"] = r.device_type;
  j["source"] = r.source;
  j["pathway"] = r.pathway;
  j["preset"] = r.preset;
  j["size"] = {r.width, r.height};
  j["goal"] = r.goal;
  j["timestamps"] = r.timestamps;
  j["frames"] = r.frames.size();
  j["warmup"] = r.warmup;
  j["fps"] = ms6(r.fps);
  j["wall_fps"] = ms6(r.wall_fps);
  j["latency_ms"] = percentiles_json(r.latency_ms);
  j["submissions_per_frame"] = ms6(r.submissions_per_frame);
  j["most_submissions"] = r.most_submissions;
  j["host_waits_per_frame"] = ms6(r.host_waits_per_frame);
  j["most_host_waits"] = r.most_host_waits;
  j["dropped"] = r.dropped;
  j["errors"] = r.errors;
  j["validation"] = r.validation;
  j["validation_errors"] = r.validation_errors;
  nlohmann::ordered_json stages = nlohmann::ordered_json::object();
  for (const auto& s : r.stages) {
    nlohmann::ordered_json e;
    e["where"] = to_string(s.kind);
    e["gpu_ms"] = s.has_gpu ? percentiles_json(s.gpu_ms) : nlohmann::ordered_json();
    e["cpu_ms"] = s.has_cpu ? percentiles_json(s.cpu_ms) : nlohmann::ordered_json();
    e["mean_ms"] = ms6(s.mean_ms);
    e["frames"] = s.frames;
    stages[s.name] = e;
  }
  j["stages"] = stages;
  j["trace"] = r.trace;
  nlohmann::ordered_json dispatches = nlohmann::ordered_json::array();
  for (const auto& d : r.dispatches)
    dispatches.push_back({{"kernel", d.name}, {"per_frame", ms6(d.per_frame)}, {"mean_ms", ms6(d.mean_ms)},
                          {"max_ms", ms6(d.max_ms)}});
  j["dispatches"] = dispatches;
  auto fm = percentiles_json(r.frame_ms);
  fm["mean"] = ms6(r.frame_mean_ms);
  j["frame_ms"] = fm;
  j["sum_of_stages_ms"] = ms6(r.sum_of_stages_ms);
  j["unaccounted_ms"] = ms6(r.unaccounted_ms);
  j["unaccounted_pct"] = ms6(r.frame_mean_ms > 0 ? 100.0 * r.unaccounted_ms / r.frame_mean_ms : 0.0);
  const auto& ov = r.profiling;
  nlohmann::ordered_json p;
  p["on_fps"] = ms6(ov.on_fps);
  p["off_fps"] = ov.measured ? nlohmann::ordered_json(ms6(ov.off_fps)) : nlohmann::ordered_json();
  p["overhead_pct"] = ov.measured ? nlohmann::ordered_json(ms6(ov.overhead_pct)) : nlohmann::ordered_json();
  p["on_p50_ms"] = ov.measured ? nlohmann::ordered_json(ms6(ov.on_p50_ms)) : nlohmann::ordered_json();
  p["off_p50_ms"] = ov.measured ? nlohmann::ordered_json(ms6(ov.off_p50_ms)) : nlohmann::ordered_json();
  p["overhead_p50_pct"] = ov.measured ? nlohmann::ordered_json(ms6(ov.overhead_p50_pct)) : nlohmann::ordered_json();
  p["blocks"] = ov.blocks;
  p["on_frames"] = ov.on_frames;
  p["off_frames"] = ov.off_frames;
  p["on_block_fps"] = ov.on_block_fps;
  p["off_block_fps"] = ov.off_block_fps;
  j["profiling"] = p;
  nlohmann::ordered_json not_run = nlohmann::ordered_json::array();
  for (const auto& n : r.not_run) not_run.push_back(n);
  j["not_run"] = not_run;
  nlohmann::ordered_json pictures = nlohmann::ordered_json::array();
  for (const auto& p2 : r.pictures) pictures.push_back(p2.string());
  j["pictures"] = pictures;
  return j.dump();
}

void write_csv(const std::filesystem::path& path, const ProfileReport& r) {
  std::ostringstream s;
  s << "frame,id,stage,where,ms\n";
  for (const auto& f : r.frames) {
    for (size_t i = f.first; i < f.first + f.count; ++i) {
      const StageStats& st = r.stages[size_t(r.samples[i].stage)];
      s << fmt::format("{},{},\"{}\",{},{:.4f}\n", f.frame, f.id, st.name, to_string(st.kind), r.samples[i].ms);
    }
    s << fmt::format("{},{},frame,total,{:.4f}\n", f.frame, f.id, f.frame_ms);
    s << fmt::format("{},{},latency,total,{:.4f}\n", f.frame, f.id, f.latency_ms);
  }
  const std::string text = s.str();
  io::write_file_atomic(path, text.data(), text.size());
}

namespace {

// Distinct colours (Tableau 10 and a few more; grey is the unaccounted rest's), then golden-angle hues.
cv::Scalar stage_colour(size_t i) {
  static constexpr uint32_t kPalette[] = {0x4e79a7, 0xf28e2b, 0xe15759, 0x76b7b2, 0x59a14f, 0xedc948, 0xb07aa1,
                                          0xff9da7, 0x9c755f, 0x17becf, 0xbcbd22, 0x7f3c8d, 0x2f4b7c, 0x8cd17d};
  constexpr size_t n = sizeof(kPalette) / sizeof(kPalette[0]);
  if (i < n) return cv::Scalar((kPalette[i] >> 16) & 0xFF, (kPalette[i] >> 8) & 0xFF, kPalette[i] & 0xFF);  // RGB
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(double(int(i * 137.508) % 360) / 2.0, 200, 230)), rgb;
  cv::cvtColor(hsv, rgb, cv::COLOR_HSV2RGB);
  const auto c = rgb.at<cv::Vec3b>(0, 0);
  return cv::Scalar(c[0], c[1], c[2]);
}

void label(cv::Mat& m, const std::string& s, cv::Point at, double size = 0.42, const cv::Scalar& c = {30, 30, 30}) {
  cv::putText(m, s, at, cv::FONT_HERSHEY_SIMPLEX, size, c, 1, cv::LINE_AA);
}

// A label whose right end is at x.
void right_label(cv::Mat& m, const std::string& s, int x, int y, double size = 0.42) {
  int base = 0;
  const int w = cv::getTextSize(s, cv::FONT_HERSHEY_SIMPLEX, size, 1, &base).width;
  label(m, s, {x - w, y}, size);
}

// A "nice" axis step for a range: 1, 2 or 5 times a power of ten, about `ticks` ticks.
double nice_step(double range, int ticks) {
  const double raw = range / std::max(1, ticks);
  const double p = std::pow(10.0, std::floor(std::log10(std::max(raw, 1e-9))));
  for (double f : {1.0, 2.0, 5.0, 10.0})
    if (raw <= f * p) return f * p;
  return 10.0 * p;
}

}  // namespace

void write_plot(const std::filesystem::path& path, const ProfileReport& r) {
  const int width = 1280;
  const int n = int(r.stages.size());
  const int row_h = 18;
  const int top = 84;
  const int bars_h = 40 + (n + 3) * row_h;
  const int timeline_h = 320;
  const int height = top + bars_h + timeline_h + 70;
  cv::Mat m(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  label(m, fmt::format("mrnav profile: {} on {} ({}), {}x{}, preset {}", r.pathway, r.device, r.device_type, r.width,
                       r.height, r.preset),
        {12, 22}, 0.55);
  label(m, fmt::format("{} frames: {:.2f} fps, frame mean {:.2f} ms (p50 {:.2f}, p99 {:.2f}), sum of stages {:.2f} ms, "
                       "unaccounted {:.2f} ms; latency p50 {:.2f} p99 {:.2f} ms",
                       r.frames.size(), r.fps, r.frame_mean_ms, r.frame_ms.p50, r.frame_ms.p99, r.sum_of_stages_ms,
                       r.unaccounted_ms, r.latency_ms.p50, r.latency_ms.p99),
        {12, 44});
  const auto& ov = r.profiling;
  label(m, ov.measured ? fmt::format("profiling on {:.2f} fps, off {:.2f} fps: overhead {:.2f}% (by the median frame "
                                     "{:.2f}%; ABBA blocks); dropped {}, errors {}",
                                     ov.on_fps, ov.off_fps, ov.overhead_pct, ov.overhead_p50_pct, r.dropped, r.errors)
                       : fmt::format("profiling overhead not measured; dropped {}, errors {}", r.dropped, r.errors),
        {12, 66});

  // Per-stage bars: the stage's mean share of the frame (filled) and its p50..p99 (whisker), in ms, on
  // one scale; above them one stacked bar of the shares with the unaccounted rest, to the frame's mean.
  const int name_w = 300, x0 = 12 + name_w, x1 = width - 40;
  double scale_max = r.frame_mean_ms;
  for (const auto& s : r.stages) scale_max = std::max(scale_max, shown(s).p99);
  scale_max = std::max(scale_max, 1e-3);
  auto xs = [&](double ms) { return x0 + int(std::lround((x1 - x0) * ms / scale_max)); };
  int y = top + 10;
  label(m, "mean frame, stacked", {12, y + 13});
  right_label(m, fmt::format("{:.3f}", r.frame_mean_ms), x0 - 10, y + 13);
  int x = x0;
  for (size_t i = 0; i < r.stages.size(); ++i) {
    const int w = xs(r.stages[i].mean_ms) - x0;
    cv::rectangle(m, cv::Rect(x, y, std::max(w, 0), row_h - 4), stage_colour(i), cv::FILLED);
    x += w;
  }
  const int rest = std::max(0, xs(r.frame_mean_ms) - x);
  cv::rectangle(m, cv::Rect(x, y, rest, row_h - 4), cv::Scalar(200, 200, 200), cv::FILLED);
  cv::rectangle(m, cv::Rect(x0, y, xs(r.frame_mean_ms) - x0, row_h - 4), cv::Scalar(40, 40, 40), 1);
  y += row_h + 6;
  for (size_t i = 0; i < r.stages.size(); ++i, y += row_h) {
    const StageStats& s = r.stages[i];
    const auto& p = shown(s);
    label(m, fmt::format("{} [{}]", s.name, to_string(s.kind)), {12, y + 12});
    right_label(m, fmt::format("{:.3f}", s.mean_ms), x0 - 10, y + 12);
    cv::rectangle(m, cv::Rect(x0, y + 2, std::max(1, xs(s.mean_ms) - x0), row_h - 6), stage_colour(i), cv::FILLED);
    const int yc = y + row_h / 2;
    cv::line(m, {xs(p.p50), yc}, {xs(p.p99), yc}, cv::Scalar(30, 30, 30), 1, cv::LINE_AA);
    cv::line(m, {xs(p.p50), yc - 4}, {xs(p.p50), yc + 4}, cv::Scalar(30, 30, 30), 1);
    cv::line(m, {xs(p.p99), yc - 4}, {xs(p.p99), yc + 4}, cv::Scalar(30, 30, 30), 1);
  }
  label(m, fmt::format("{} [rest]", "other/unaccounted"), {12, y + 12});
  cv::rectangle(m, cv::Rect(x0, y + 2, std::max(1, xs(std::max(0.0, r.unaccounted_ms)) - x0), row_h - 6),
                cv::Scalar(200, 200, 200), cv::FILLED);
  right_label(m, fmt::format("{:.3f}", r.unaccounted_ms), x0 - 10, y + 12);
  y += row_h;
  // ms axis.
  const double step = nice_step(scale_max, 10);
  cv::line(m, {x0, y + 4}, {x1, y + 4}, cv::Scalar(80, 80, 80), 1);
  for (double v = 0; v <= scale_max + 1e-9; v += step) {
    cv::line(m, {xs(v), y + 2}, {xs(v), y + 8}, cv::Scalar(80, 80, 80), 1);
    label(m, fmt::format("{:g}", v), {xs(v) - 8, y + 22}, 0.38);
  }
  label(m, "ms (bar: mean share per frame, its value left of it; whisker: p50 to p99)", {x1 - 470, y + 38}, 0.38);


  // Timeline: per measured frame the stages' times stacked, and the frame time as a line.
  const int ty0 = top + bars_h + 30, ty1 = ty0 + timeline_h - 40, tx0 = 70, tx1 = width - 30;
  label(m, "frame-time timeline (stacked stages, colours as above; black line: frame time; grey: latency capture to "
           "command)",
        {tx0, ty0 - 10}, 0.45);
  double tmax = 1e-3;
  for (const auto& f : r.frames) tmax = std::max({tmax, f.frame_ms, f.latency_ms});
  tmax *= 1.05;
  const size_t nf = r.frames.size();
  auto fx = [&](double i) { return tx0 + int(std::lround((tx1 - tx0) * i / double(std::max<size_t>(nf, 1)))); };
  auto fy = [&](double ms) { return ty1 - int(std::lround((ty1 - ty0) * ms / tmax)); };
  for (size_t i = 0; i < nf; ++i) {
    const FrameRecord& f = r.frames[i];
    double acc = 0;
    for (size_t k = f.first; k < f.first + f.count; ++k) {
      const double ms = r.samples[k].ms;
      cv::rectangle(m, cv::Point(fx(double(i)), fy(acc + ms)), cv::Point(std::max(fx(double(i + 1)) - 1, fx(double(i))), fy(acc)),
                    stage_colour(size_t(r.samples[k].stage)), cv::FILLED);
      acc += ms;
    }
  }
  std::vector<cv::Point> frame_line, latency_line;
  for (size_t i = 0; i < nf; ++i) {
    frame_line.emplace_back(fx(double(i) + 0.5), fy(r.frames[i].frame_ms));
    latency_line.emplace_back(fx(double(i) + 0.5), fy(r.frames[i].latency_ms));
  }
  cv::polylines(m, latency_line, false, cv::Scalar(150, 150, 150), 1, cv::LINE_AA);
  cv::polylines(m, frame_line, false, cv::Scalar(0, 0, 0), 2, cv::LINE_AA);
  cv::rectangle(m, cv::Point(tx0, ty0), cv::Point(tx1, ty1), cv::Scalar(80, 80, 80), 1);
  const double tstep = nice_step(tmax, 8);
  for (double v = 0; v <= tmax; v += tstep) {
    cv::line(m, {tx0 - 5, fy(v)}, {tx0, fy(v)}, cv::Scalar(80, 80, 80), 1);
    label(m, fmt::format("{:g}", v), {12, fy(v) + 4}, 0.38);
  }
  const double fstep = nice_step(double(nf), 10);
  for (double v = 0; v <= double(nf); v += fstep) {
    cv::line(m, {fx(v), ty1}, {fx(v), ty1 + 5}, cv::Scalar(80, 80, 80), 1);
    label(m, fmt::format("{:g}", v), {fx(v) - 6, ty1 + 20}, 0.38);
  }
  label(m, "ms", {12, ty0 - 10}, 0.38);
  label(m, "measured frame", {tx1 - 110, ty1 + 38}, 0.38);
  io::write_png_rgb(path, m.cols, m.rows, m.ptr<uint8_t>());
}

}  // namespace mrnav::harness
