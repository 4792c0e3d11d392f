#pragma once
// The optic-flow depth pathway's GPU extension (Arkin et al. 2013, Figure 2, left branch;
// docs/pathways/flow-grid.md): for every frame after the first,
//   TV-L1 flow of the previous frame into this one (vision::TvL1Flow, stream mode: its own pyramid,
//   warm start, fixed cost; config [flow], preset video by default)       marks "flow pyramid", "flow"
//   -> egomotion from that flow (the flow fit of ego::EgoPipeline, refined by the epipolar constraint)
//   -> rotational subtraction, inverse depth and its fusion over frames, the compact outputs
//                                 marks "egomotion", "rotational subtraction", "inverse depth", ...
// into its FlowDepthOutput in GpuOutput (depth_m: metres, 0 = unknown; intrinsics; column_depth_m),
// which the grid matcher turns into an occupancy grid exactly as it does a Kinect's depth.
//
// Scale (config ego.scale): "odometry" (default) takes the camera's displacement between the two
// capture times from the robot's odometry handed to GpuStage::process (SIP poses, interpolated, and
// extrapolated past the newest SIP with its velocities); "bases" (or no odometry yet) takes it from the
// translational bases: learned ones (ego.bases) or the ground-plane prior through the camera mount.
// Keyframes (config ego.keyframe_m, keyframe_deg, keyframe_s): the flow, egomotion and depth run only
// on frames where the camera has moved keyframe_m (0.15 m) or turned keyframe_deg (5 degrees) since the
// last keyframe, or keyframe_s (1 s) has passed, or the robot has come to rest away from the depth's
// pose; the frames between hand out the last keyframe pair's depth again. A longer baseline measures
// depth farther: the error of inverse depth from one pair falls as the baseline grows, while fusing
// many short pairs gains only as their square root (their flow errors are alike), and a flow five
// times longer is as easy for TV-L1 with its pyramid. Without odometry every frame is a keyframe.
// The depth of a pair belongs to its first frame, the keyframe before (ego/depth.hpp):
// FlowDepthOutput::stamp says which frame, and the grid matcher takes the goal's pose at that time. A
// pair whose motion is too weak (standing still, turning in place) keeps the fused depth, propagated by
// the motion.
//
// Contract: a pipeline::GpuExtension, used by the GPU thread only. record() records the flow into the
// frame's command buffer; collect() (after the fence) runs the egomotion and depth stage on that flow in
// place (no download; no image pyramids: the gradient estimate is off), which submits and waits on the
// same queue (it needs a CPU solve per pass), and fills the outputs. Nothing is
// allocated per frame; nothing throws on the frame path: a failed submit leaves the outputs empty and
// logs once.
#include <memory>
#include <optional>

#include "mrnav/pipeline/config.hpp"
#include "mrnav/pipeline/gpu_stage.hpp"
#include "mrnav/pipeline/pictured.hpp"
#include "mrnav/vision/tvl1_params.hpp"

namespace mrnav::pathways {

// The daemon config's [flow] table as TV-L1 parameters: the preset, then every key given.
vision::TvL1Params flow_params(const pipeline::DaemonConfig& config);

// What the extension hands the grid matcher for one frame (GpuOutput::output<FlowDepthOutput>()).
struct FlowDepthOutput final : pipeline::ExtensionOutput {
  ImageF depth_m;              // low-resolution metric depth from optic flow (0 = unknown)
  ImageF depth_sigma_m;        // its standard deviation, metres (from the fused inverse depth's variance)
  Intrinsics intrinsics;       // of depth_m
  pipeline::FrameStamp stamp;    // the frame depth_m belongs to (an earlier one; id 0: none)
  double carried_turn_rad = 0.0;  // how far the camera turned since depth_m was last measured
                                  // (carried along the turn by the egomotion, not measured)
  double carried_m = 0.0;      // ... and how far the robot moved since (short baselines carry it too)
  std::vector<float> column_depth_m;  // per-column nearest obstacle depth within the height band
};

class FlowGridExtension final : public pipeline::GpuExtension, public pipeline::Pictured {
 public:
  // Throws InputError for bad flow parameters or a basis file that does not fit the camera.
  explicit FlowGridExtension(const pipeline::DaemonConfig& config);
  ~FlowGridExtension() override;
  const char* name() const override { return "flow-depth"; }
  void setup(gpu::Context& ctx, const std::vector<pipeline::LevelSize>& sizes, uint32_t slots) override;
  void record(gpu::CommandList& cmd, const pipeline::GpuFrame& frame) override;
  void collect(const pipeline::GpuFrame& frame, pipeline::GpuOutput& out) override;

  // For pictures and tests: the last pair's state (empty before the second frame).
  struct Last {
    bool keyframe = false;        // the last frame was a keyframe (the flow ran)
    bool pair = false;            // ... and made a pair with the keyframe before
    bool depth_updated = false;   // its motion was used to measure depth
    bool metric_from_odometry = false;
    double distance_m = 0.0;      // camera displacement used (odometry), 0 without
  };
  const Last& last() const { return last_; }
  // Setup-path downloads of the last pair's flow and translational flow (pictures).
  FlowField flow() const;
  FlowField translational_flow() const;
  ImageF inverse_depth() const;  // fused inverse depth, 1/m, 0 = unknown, on the depth grid
  // Pictures: the last pair's flow, translational flow and fused inverse depth (downloaded; none
  // before the first pair).
  void add_pictures(pipeline::PictureInputs& in) const override;

 private:
  static constexpr double kRestM = 0.002;   // a frame this close to the one before, and turned less than
  static constexpr double kRestDeg = 0.1;   // this, is at rest
  bool is_keyframe(const pipeline::GpuFrame& frame);
  void hand_out(pipeline::GpuOutput& out) const;
  struct State;
  pipeline::DaemonConfig config_;
  vision::TvL1Params flow_params_;
  std::unique_ptr<State> impl_;
  Last last_;
  struct Pictures {
    FlowField flow, translational;
    ImageF inverse_depth;
  };
  mutable Pictures pictures_;  // add_pictures' downloads, valid until the next frame
};

}  // namespace mrnav::pathways
