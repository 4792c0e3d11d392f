#include "mrnav/pipeline/source.hpp"

#include <algorithm>
#include <chrono>
#include <map>
#include <mutex>
#include <thread>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/pipeline/kinect.hpp"
#include "mrnav/pipeline/v4l2.hpp"

namespace mrnav::pipeline {

void Frame::shape(int w, int h, vision::PixelFormat f, int row) {
  width = w;
  height = h;
  format = f;
  row_bytes = row;
  const size_t need = bytes();
  if (pixels.size() < need) pixels.resize(need);
}

std::string frame_size_problem(int width, int height) {
  if (width >= 1 && height >= 1 && width <= kMaxSourceSide && height <= kMaxSourceSide) return "";
  return fmt::format("{}x{}: a frame must be 1x1 to {}x{}", width, height, kMaxSourceSide, kMaxSourceSide);
}

SourceSpec parse_source_spec(const std::string& spec) {
  const size_t colon = spec.find(':');
  const std::string kind = colon == std::string::npos ? spec : spec.substr(0, colon);
  const std::string arg = colon == std::string::npos ? "" : spec.substr(colon + 1);
  const bool known = kind == "v4l2" || kind == "kinect" || kind == "dir" || kind == "sim";
  if (!known || arg.empty())
    throw InputError(fmt::format("source '{}': expected v4l2:/dev/videoN, kinect:N, dir:PATH or sim:SCENARIO", spec));
  if (kind == "kinect" && !std::all_of(arg.begin(), arg.end(), [](char c) { return c >= '0' && c <= '9'; }))
    throw InputError(fmt::format("source '{}': the Kinect index must be a number (kinect:0)", spec));
  return {kind, arg};
}

namespace {
std::mutex& registry_mutex() {
  static std::mutex m;
  return m;
}
std::map<std::string, SourceFactory>& registry() {
  static std::map<std::string, SourceFactory> r;
  return r;
}
}  // namespace

void register_source(const std::string& kind, SourceFactory factory) {
  std::lock_guard lock(registry_mutex());
  registry()[kind] = std::move(factory);
}

std::unique_ptr<FrameSource> open_source(const SourceOptions& options, const Clock& clock) {
  const SourceSpec spec = parse_source_spec(options.spec);
  {
    std::lock_guard lock(registry_mutex());
    if (auto it = registry().find(spec.kind); it != registry().end()) return it->second(spec, options, clock);
  }
  if (spec.kind == "dir") return std::make_unique<DirSource>(spec.arg, options.fps, options.loop, clock);
  if (spec.kind == "v4l2") return std::make_unique<V4l2Source>(spec.arg, options.v4l2, make_kernel_v4l2(), clock);
  if (spec.kind == "kinect") return std::make_unique<KinectSource>(std::stoi(spec.arg), options.kinect, clock);
  throw InputError(fmt::format("source '{}': this mrnavd has no simulator source built in (the simulator registers "
                               "'sim' when it is linked)",
                               options.spec));
}

// ---------------------------------------------------------------------------------------------------
// DirSource

DirSource::DirSource(const std::filesystem::path& dir, double fps, bool loop, const Clock& clock)
    : dir_(dir), fps_(fps), loop_(loop), clock_(clock) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw InputError(fmt::format("dir:{}: not a directory", dir.string()));
  static const char* const kExtensions[] = {".png", ".jpg", ".jpeg", ".pgm", ".ppm", ".bmp", ".tif", ".tiff"};
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (!e.is_regular_file()) continue;
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    if (std::find(std::begin(kExtensions), std::end(kExtensions), ext) != std::end(kExtensions)) files_.push_back(e.path());
  }
  if (ec) throw InputError(fmt::format("dir:{}: cannot list: {}", dir.string(), ec.message()));
  if (files_.empty())
    throw InputError(fmt::format("dir:{}: no images (png, jpg, jpeg, pgm, ppm, bmp, tif)", dir.string()));
  std::sort(files_.begin(), files_.end());
  if (!(fps_ > 0)) throw InputError(fmt::format("dir:{}: frame rate {} must be positive", dir.string(), fps_));
  next_due_ns_ = clock_.now_ns();
}

CaptureResult DirSource::capture(Frame& frame, int timeout_ms) {
  if (next_ >= files_.size()) {
    if (!loop_) return {CaptureStatus::End, fmt::format("dir:{}: all {} images shown", dir_.string(), files_.size())};
    next_ = 0;
  }
  const int64_t now = clock_.now_ns();
  if (now < next_due_ns_) {
    const int64_t wait_ns = next_due_ns_ - now;
    if (wait_ns > int64_t{timeout_ms} * 1'000'000) {
      std::this_thread::sleep_for(std::chrono::milliseconds(timeout_ms));
      return {CaptureStatus::Timeout, {}};
    }
    std::this_thread::sleep_for(std::chrono::nanoseconds(wait_ns));
  }
  // Pace from the schedule, not from when we got here, so the rate holds; after a stall, start afresh.
  const int64_t period = static_cast<int64_t>(1e9 / fps_);
  next_due_ns_ = std::max(next_due_ns_ + period, clock_.now_ns());
  const auto& path = files_[next_++];
  ImageU8 img;
  try {
    img = io::read_gray(path);
  } catch (const std::exception& e) {
    return {CaptureStatus::Error, e.what()};
  }
  if (const std::string why = frame_size_problem(img.width(), img.height()); !why.empty())
    return {CaptureStatus::Error, fmt::format("{}: {}", path.string(), why)};
  frame.shape(img.width(), img.height(), vision::PixelFormat::Grey, img.width());
  std::copy(img.pixels().begin(), img.pixels().end(), frame.pixels.begin());
  frame.stamp.t_ns = clock_.now_ns();
  frame.depth_m = ImageF();
  frame.dropped_before = 0;
  ++frames_;
  return {CaptureStatus::Frame, {}};
}

std::string DirSource::describe() const {
  return fmt::format("dir {} ({} images, {:g} fps{})", dir_.string(), files_.size(), fps_, loop_ ? ", looped" : "");
}

}  // namespace mrnav::pipeline
