#include "mrnav/pipeline/stage_profile.hpp"

#include <algorithm>

#include <fmt/core.h>

#include "mrnav/core/stats.hpp"

namespace mrnav::pipeline {

Percentiles percentiles(std::vector<double> x) {
  if (x.empty()) return {};
  Percentiles p;
  p.p50 = stats::percentile(x, 50);
  p.p90 = stats::percentile(x, 90);
  p.p99 = stats::percentile(x, 99);
  p.max = *std::max_element(x.begin(), x.end());
  return p;
}

Percentiles StageProfile::Ring::percentiles() const {
  const size_t count = std::min<uint64_t>(n, kWindow);
  return pipeline::percentiles(std::vector<double>(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(count)));
}

Percentiles StageProfile::AtomicRing::percentiles() const {
  const size_t count = std::min<uint64_t>(n.load(std::memory_order_acquire), kWindow);
  std::vector<double> x(count);
  for (size_t i = 0; i < count; ++i) x[i] = v[i].load(std::memory_order_relaxed);
  return pipeline::percentiles(std::move(x));
}

void StageProfile::record(std::string_view stage, double cpu_ms, double gpu_ms) {
  std::lock_guard lock(mutex_);
  Stage* s = nullptr;
  for (auto& e : stages_)
    if (e.name == stage) {
      s = &e;
      break;
    }
  if (!s) {
    if (stages_.size() >= kMaxStages) return;
    stages_.push_back(Stage{std::string(stage), {}, {}, 0, false, false});
    s = &stages_.back();
  }
  ++s->count;
  if (cpu_ms >= 0) {
    s->has_cpu = true;
    s->cpu.push(cpu_ms);
  }
  if (gpu_ms >= 0) {
    s->has_gpu = true;
    s->gpu.push(gpu_ms);
  }
}

void StageProfile::record_latency(double ms) { latency_.push(ms); }

void StageProfile::frame_processed_by_gpu(int64_t t_ns) {
  std::lock_guard lock(mutex_);
  gpu_times_[gpu_count_++ % kWindow] = t_ns;
}

StageProfileSnapshot StageProfile::snapshot() const {
  StageProfileSnapshot out;
  {
    std::lock_guard lock(mutex_);
    for (const auto& s : stages_)
      out.stages.push_back({s.name, s.count, s.cpu.percentiles(), s.has_gpu ? s.gpu.percentiles() : Percentiles{},
                            s.has_cpu, s.has_gpu});
    out.latency_ms = latency_.percentiles();
    out.latency_count = latency_.n.load(std::memory_order_acquire);
    const size_t n = std::min<uint64_t>(gpu_count_, kWindow);
    if (n >= 2) {
      const int64_t newest = gpu_times_[(gpu_count_ - 1) % kWindow];
      const int64_t oldest = gpu_times_[(gpu_count_ - n) % kWindow];
      if (newest > oldest) out.fps = double(n - 1) * 1e9 / double(newest - oldest);
    }
  }
  out.frames = frames.load();
  out.processed = processed.load();
  out.dropped_source = dropped_source.load();
  out.dropped_queue = dropped_queue.load();
  out.errors = errors.load();
  return out;
}

namespace {
std::string p50_p99(const Percentiles& p) { return fmt::format("{:.2f}/{:.2f}", p.p50, p.p99); }
}  // namespace

std::string summary_line(const StageProfileSnapshot& s) {
  std::string stages;
  for (const auto& st : s.stages) {
    if (st.name.find('.') != std::string::npos) continue;  // a sub-stage: in brackets after its stage
    stages += fmt::format("{}{} {}", stages.empty() ? "" : ", ", st.name, p50_p99(st.has_cpu ? st.cpu_ms : st.gpu_ms));
    std::string gpu, host;
    const std::string prefix = st.name + ".";
    for (const auto& sub : s.stages) {
      if (sub.name.rfind(prefix, 0) != 0) continue;
      std::string& list = sub.has_gpu ? gpu : host;
      list += fmt::format("{}{} {}", list.empty() ? "" : ", ", sub.name.substr(prefix.size()),
                          p50_p99(sub.has_gpu ? sub.gpu_ms : sub.cpu_ms));
    }
    if (st.has_gpu || !gpu.empty() || !host.empty()) {
      std::string inner = st.has_gpu ? fmt::format("GPU {}", p50_p99(st.gpu_ms)) : "";
      if (!gpu.empty()) inner += fmt::format("{}{}", inner.empty() ? "GPU " : ": ", gpu);
      if (!host.empty()) inner += fmt::format("{}host: {}", inner.empty() ? "" : "; ", host);
      stages += fmt::format(" ({})", inner);
    }
  }
  return fmt::format("{:.1f} fps, latency p50 {:.1f} p99 {:.1f} ms; stage p50/p99 ms: {}; frames {} processed {} dropped "
                     "{}+{} errors {}",
                     s.fps, s.latency_ms.p50, s.latency_ms.p99, stages.empty() ? "no stage timed yet" : stages, s.frames,
                     s.processed, s.dropped_source, s.dropped_queue, s.errors);
}

std::vector<std::string> dump_lines(const StageProfileSnapshot& s) {
  std::vector<std::string> lines;
  lines.push_back(fmt::format("profile: {:.2f} fps; frames {} captured, {} processed, {} lost by the source, {} dropped "
                              "between stages, {} failed",
                              s.fps, s.frames, s.processed, s.dropped_source, s.dropped_queue, s.errors));
  lines.push_back(fmt::format("profile: latency capture->motor ms p50 {:.2f} p90 {:.2f} p99 {:.2f} max {:.2f} ({} samples)",
                              s.latency_ms.p50, s.latency_ms.p90, s.latency_ms.p99, s.latency_ms.max, s.latency_count));
  for (const auto& st : s.stages) {
    std::string line = fmt::format("profile: {:<22} n {:>7}", st.name, st.count);
    if (st.has_cpu)
      line += fmt::format("  cpu ms p50 {:7.3f} p90 {:7.3f} p99 {:7.3f} max {:7.3f}", st.cpu_ms.p50, st.cpu_ms.p90,
                          st.cpu_ms.p99, st.cpu_ms.max);
    if (st.has_gpu)
      line += fmt::format("  gpu ms p50 {:7.3f} p90 {:7.3f} p99 {:7.3f} max {:7.3f}", st.gpu_ms.p50, st.gpu_ms.p90,
                          st.gpu_ms.p99, st.gpu_ms.max);
    lines.push_back(std::move(line));
  }
  return lines;
}

}  // namespace mrnav::pipeline
