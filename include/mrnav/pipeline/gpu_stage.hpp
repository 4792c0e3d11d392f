#pragma once
// The daemon's GPU stage: one command buffer per frame, recorded in a gpu::FrameRing slot.
//
//   upload  the frame's bytes into a host-visible buffer (direct where device memory is mapped)
//   convert 8-bit grey/YUYV/RGB -> float grey (vision::ImageOps::to_float)            mark "convert"
//   resize  to the working size when the input differs (Gaussian anti-alias, bicubic)   mark "resize"
//   pyramid levels 1.. by the IPOL zoom step (Gaussian, bicubic at 1/zoom)             mark "pyramid"
//   then every GpuExtension records its passes (flow, egomotion, inverse depth, line pixels) and, after
//   the fence, copies its compact results for the CPU into its own output in GpuOutput.
// Timing (for the profile, on unless set_timing(false)): GPU time per cmd.mark() from timestamps
// (GpuOutput::gpu_stages) and the host's own work as CPU time (GpuOutput::host_stages): "upload" (the
// frame's bytes), "record" (the command buffer, extensions included), the parts extensions time in
// collect() themselves, and "collect" (the rest of the read-back, less any GPU work an extension runs
// and reports from collect()). Waiting for the fence is not a stage: the GPU's stages cover it. A mark
// name repeated within a frame is reported as "<extension name> <mark>" for the later owner.
//
// Plug-in point for the later stages: implement GpuExtension and pass it to GpuStage. It sees this frame's
// pyramid and the previous frame's (device buffers, float grey 0..255, level 0 = working size), records
// into the same command buffer (name its stages with cmd.mark()), and fills its own output in GpuOutput
// (an ExtensionOutput of its own type).
//
// Contract: built at setup on the thread that owns the gpu::Context; afterwards only the GPU thread calls
// process(). Frames go one at a time (submit, wait): the pyramid scratch buffers are shared between
// slots, so two frames are never in flight together. process() never throws.
//
// Resampling convention (vision::ref::resample): output pixel x samples input x * s, s = in / out; the
// working intrinsics follow it (fx' = fx / s, cx' = cx / s).
#include <deque>
#include <expected>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "mrnav/core/error.hpp"
#include "mrnav/core/geometry.hpp"
#include "mrnav/pipeline/source.hpp"
#include "mrnav/pipeline/stage_profile.hpp"
#include "mrnav/gpu/frame_ring.hpp"
#include "mrnav/gpu/staged_buffer.hpp"
#include "mrnav/robot/arcos_client.hpp"
#include "mrnav/vision/image_ops.hpp"

namespace mrnav::pipeline {

struct PyramidShape {
  int width = 320;   // working size (level 0)
  int height = 240;
  int levels = 4;
  double zoom = 0.5;  // level k+1 = zoom * level k (ref::zoom_size)
};

struct LevelSize {
  int width = 0;
  int height = 0;
};
std::vector<LevelSize> pyramid_sizes(const PyramidShape& shape);

struct Pyramid {
  std::vector<gpu::Buffer> levels;  // float grey, row-major, sizes[k]
  std::vector<LevelSize> sizes;
};

// A GPU extension's own output for one frame: each extension that hands something to the CPU side
// declares its struct (derived from this) beside it, fills it in collect() (GpuOutput::output_of<T>()),
// and its pathway's matcher reads it (GpuOutput::output<T>()). What one pathway needs stays its own.
struct ExtensionOutput {
  virtual ~ExtensionOutput() = default;
};

// What the CPU side receives for one frame: what every pathway has (the frame, its working size and
// intrinsics, the sensor's depth, the stage times), and each extension's own output.
struct GpuOutput {
  FrameStamp stamp;
  int width = 0;   // working size
  int height = 0;
  Intrinsics intrinsics;        // of the working size
  ImageF sensor_depth_m;        // the source's own metric depth (Kinect), at its resolution; empty if none
  int64_t sensor_depth_t_ns = 0;
  uint32_t dropped_before = 0;  // frames the source lost before this one
  std::vector<gpu::StageTime> gpu_stages;  // GPU time per marked stage (empty without timestamps)
  double gpu_ms = 0.0;          // sum of gpu_stages
  std::vector<gpu::StageTime> gpu_dispatches;  // with a trace: GPU time per dispatch, copy and fill, by kernel
  StageTimes host_stages;       // CPU time of the host's parts of the stage (empty while timing is off)

  // The extensions' outputs, each made on the first frame that reaches this GpuOutput (an output slot
  // is reused frame after frame, so nothing is allocated per frame once every slot has seen one).
  std::vector<std::unique_ptr<ExtensionOutput>> extensions;
  // The output of type T; nullptr when no extension made one (the pathway's extension is not plugged in).
  template <class T>
  const T* output() const {
    for (const auto& e : extensions)
      if (const auto* t = dynamic_cast<const T*>(e.get())) return t;
    return nullptr;
  }
  // For the extension in collect(): its output in this slot, made (default-constructed) the first time.
  template <class T>
  T& output_of() {
    for (auto& e : extensions)
      if (auto* t = dynamic_cast<T*>(e.get())) return *t;
    return static_cast<T&>(*extensions.emplace_back(std::make_unique<T>()));
  }
};

struct GpuFrame {
  FrameStamp stamp;
  uint32_t slot = 0;                 // FrameRing slot index, for per-slot buffers
  const Pyramid* current = nullptr;  // this frame
  const Pyramid* previous = nullptr; // the frame before, nullptr on the first frame
  const Frame* frame = nullptr;      // the CPU frame (sensor depth, original size)
  const Intrinsics* intrinsics = nullptr;  // of level 0
  const robot::RobotState* robot = nullptr;  // the newest odometry when the frame was processed, or null
};

class GpuExtension {
 public:
  virtual ~GpuExtension() = default;
  virtual const char* name() const = 0;
  // Setup (may throw): allocate buffers for the pyramid sizes and this many FrameRing slots.
  virtual void setup(gpu::Context& ctx, const std::vector<LevelSize>& sizes, uint32_t slots) = 0;
  // Frame path (never throws): record after the pyramid; the pyramid's writes are already made visible
  // to compute shaders by a barrier.
  virtual void record(gpu::CommandList& cmd, const GpuFrame& frame) = 0;
  // Frame path, after the fence: copy results for the CPU into its output in `out` (out.output_of<T>()).
  virtual void collect(const GpuFrame& frame, GpuOutput& out) = 0;
  // Levels of the stage's pyramid this extension reads (1: the working-size image alone). The stage
  // builds the most that any of its extensions reads (all of them when it has none: tools and tests);
  // the levels above are not written.
  virtual int pyramid_levels() const { return 1; }

  // CPU work inside collect() that the extension times itself (parts().begin() / end("name")); GpuStage
  // clears it before collect() and reports the parts as host stages of their own.
  StageTimes& parts() { return parts_; }

 private:
  StageTimes parts_;
};

class GpuStage {
 public:
  GpuStage(gpu::Context& ctx, const PyramidShape& shape, const Intrinsics& camera,
           std::vector<std::unique_ptr<GpuExtension>> extensions = {});
  ~GpuStage();
  GpuStage(const GpuStage&) = delete;
  GpuStage& operator=(const GpuStage&) = delete;

  // Runs the frame through the GPU and fills `out`. An error (device lost, GPU stalled, a frame with no
  // pixels) is returned, never thrown. `robot`: the newest odometry, for extensions that use it (the
  // optic-flow pathway's scale); null when there is none.
  Expected<> process(const Frame& frame, GpuOutput& out, const robot::RobotState* robot = nullptr);

  const PyramidShape& shape() const { return shape_; }
  const std::vector<LevelSize>& sizes() const { return sizes_; }
  // Intrinsics of level 0 for an input of this size.
  Intrinsics working_intrinsics(int input_width, int input_height) const;
  // Tests and pictures: the last processed frame's pyramid, downloaded (setup-time call).
  std::vector<ImageF> download_pyramid() const;
  // Profiling on (default: GPU timestamps, host stage times) or off (neither), from the GPU thread.
  void set_timing(bool on);
  // With timing on, also a timestamp per dispatch (GpuOutput::gpu_dispatches; `mrnav profile --trace`).
  void set_trace(bool on);
  // A frame whose GPU work has not finished after this long is an error ("GPU stalled"); default 10 s.
  void set_stall_limit_ns(int64_t ns) { stall_limit_ns_ = ns; }
  bool timing() const { return timing_; }
  const std::vector<std::unique_ptr<GpuExtension>>& extensions() const { return extensions_; }

 private:
  bool ensure_input(uint32_t slot, size_t bytes, int width, int height);

  gpu::Context& ctx_;
  PyramidShape shape_;
  Intrinsics camera_;
  std::vector<LevelSize> sizes_;
  size_t built_levels_ = 1;  // the pyramid levels the extensions read (GpuExtension::pyramid_levels)
  vision::ImageOps ops_;
  std::vector<std::unique_ptr<vision::GaussianTaps>> level_taps_;  // one per pyramid step (same sigma)
  std::unique_ptr<vision::Downsize> downsize_;                     // for the current input size
  int resize_for_width_ = 0, resize_for_height_ = 0;
  gpu::FrameRing ring_;
  struct SlotBuffers {
    gpu::StagedBuffer input;  // raw frame bytes as the convert shader reads them
    size_t input_bytes = 0;
  };
  std::vector<SlotBuffers> slots_;
  // The converted input when it is resized (grown when a larger input arrives).
  gpu::Buffer full_;
  size_t full_pixels_ = 0;
  // Working-size scratch for the pyramid blur.
  gpu::Buffer tmp_, smooth_;
  Pyramid pyramids_[2];
  int current_ = 0;
  bool have_previous_ = false;
  std::vector<std::unique_ptr<GpuExtension>> extensions_;
  bool timing_ = true;
  bool trace_ = false;
  int64_t stall_limit_ns_ = 10'000'000'000;
  // Which marks each extension made (the count of marks before its record(), then the total) and how
  // many stage times it appended in collect(): to tell a repeated mark name by its owner.
  std::vector<uint32_t> mark_owner_;
  std::vector<size_t> collected_;
  struct QualifiedName {
    const GpuExtension* owner;
    const char* mark;
    std::string name;
  };
  std::deque<QualifiedName> qualified_;  // made once per (owner, mark); a deque keeps c_str() stable
  void qualify_stage_names(std::vector<gpu::StageTime>& stages);
};

// CPU reference of the stage (vision::ref in double precision): the pyramid the GPU stage computes.
std::vector<ImageF> reference_pyramid(const Frame& frame, const PyramidShape& shape);

}  // namespace mrnav::pipeline
