#pragma once
// The representational pathways (Arkin et al. 2013, Figure 2), each a pipeline::Pathway
// (pipeline/frame_step.hpp: the one interface the daemon and the harnesses see): GPU extensions, a
// Matcher comparing the current representation with the goal's, and the GoToPoseController.
//
//   depth-grid  the Kinect-style depth pathway: the source's metric depth (a Kinect's 11-bit raw depth
//               through KinectDepthTable; the simulator's depth through KinectDepthModel, i.e. the same
//               quantisation and the same table) -> GridBuilder -> occupancy grid -> GridMatcher
//   lines       Fast Line Finder (per-pixel stage on the GPU as the FlfExtension, grouping on the CPU)
//               -> structure mapping / PMHT against the goal's lines -> image similarity -> pose
//   flow-grid   TV-L1 -> egomotion -> inverse depth -> occupancy grid: the same grid matcher fed by
//               the FlowDepthOutput of FlowGridExtension (pathways/flow_grid.hpp); its controller
//               searches creeping forward (controller.flow_search_speed_mps), since flow needs motion
//
// Grid matching is centred on the tracked goal (GoalTracker's prediction for the frame's capture
// time) with a narrow window; without an estimate it searches the wide acquisition window.
//
// Contract: make_pathway() runs at setup (throws InputError naming what is missing); the matchers are
// called from the matcher thread only (or a simulation runner's), once per frame, and never throw.
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "mrnav/pipeline/config.hpp"
#include "mrnav/pipeline/frame_step.hpp"
#include "mrnav/pipeline/kinect.hpp"
#include "mrnav/match/flf.hpp"
#include "mrnav/match/grid.hpp"
#include "mrnav/match/grid_match.hpp"
#include "mrnav/nav/controller.hpp"
#include "mrnav/nav/goal.hpp"

namespace mrnav::pathways {

// Names accepted by --pathway and pipeline.pathway.
inline const std::vector<std::string> kPathways = {"flow-grid", "depth-grid", "lines"};
// Throws InputError for an unknown name.
void check_pathway(const std::string& name);

// What a Kinect would make of metric depth: metres -> the nearest raw 11-bit value
// (pipeline::kinect_metres_to_raw) -> metres by the Kinect source's own table. NaN = no reading.
class KinectDepthModel {
 public:
  explicit KinectDepthModel(double max_depth_m) : table_(max_depth_m), max_depth_m_(max_depth_m) {}
  // `out` is resized only when the size changes.
  void apply(const ImageF& metres, ImageF& out) const;

 private:
  pipeline::KinectDepthTable table_;
  double max_depth_m_;
};

// The config's [representation] / [matcher] values as the match library's parameters.
match::GridParams grid_params(const pipeline::DaemonConfig& config);
// The same for optic-flow depth: the band starts at representation.flow_band_min_m at least (the floor
// near the focus of expansion, where flow depth is poorest, must not rise into the band).
match::GridParams flow_grid_params(const pipeline::DaemonConfig& config);
match::FlfParams flf_params(const pipeline::DaemonConfig& config);

// The FLF per-pixel stage at the working size (match::FlfPixelView's layout): per pixel a label word
// (bits 0-7 bucket in partition A, 8-15 in B, 0xFF none) and the gradient (gx, gy).
struct LinePixels final : pipeline::ExtensionOutput, match::FlfPixels {};

// GPU extension: the FLF per-pixel stage on level 0 of this frame's pyramid, into its LinePixels
// (GpuOutput::output<LinePixels>()). Marks "flf".
class FlfExtension final : public pipeline::GpuExtension {
 public:
  explicit FlfExtension(const match::FlfParams& params);
  const char* name() const override { return "flf"; }
  void setup(gpu::Context& ctx, const std::vector<pipeline::LevelSize>& sizes, uint32_t slots) override;
  void record(gpu::CommandList& cmd, const pipeline::GpuFrame& frame) override;
  void collect(const pipeline::GpuFrame& frame, pipeline::GpuOutput& out) override;

 private:
  match::FlfParams params_;
  std::optional<match::FlfGpu> stage_;  // made at setup, for level 0's size
};

// A pathway built for a goal, with handles on its parts for the simulation runner and goal recording.
struct NavPathway {
  std::string name;
  pipeline::Pathway parts;                  // matcher, controller, GPU extensions (moved into the daemon)
  nav::GoToPoseController* controller = nullptr;  // owned by parts.controller (then by the CpuStage)
  std::shared_ptr<nav::GoalTracker> tracker;
};

// Throws InputError: unknown pathway, or a goal without this pathway's representation.
NavPathway make_pathway(const std::string& name, const pipeline::DaemonConfig& config, const nav::Goal& goal);

// The GPU extensions every pathway needs (for recording a goal of all of them at once).
std::vector<std::unique_ptr<pipeline::GpuExtension>> all_gpu_extensions(const pipeline::DaemonConfig& config);

// Goal representations from one processed frame: each pathway whose input the frame has (sensor depth
// for depth-grid, line pixels for lines). `second` (a later frame at the same pose, may be null) is
// matched against the new goal to record each pathway's residual at the goal.
nav::Goal goal_from_frames(const pipeline::DaemonConfig& config, const pipeline::GpuOutput& first,
                      const pipeline::GpuOutput* second);

// mrnavd --record-goal: the goal of every pathway at the robot's pose, from the configured source
// (config.source; the robot is neither connected nor moved): `frames` frames through the GPU stage with
// every pathway's extensions, the next to last is the goal, the last its residual (goal_from_frames).
// A standing camera gives no optic-flow depth, so no flow-grid goal (warned); `mrnav sim run
// --record-goal` drives up to the goal and records one. Throws InputError (bad source spec, path) or
// Error (the source gave fewer than two frames: what and where; nothing the frames show).
nav::Goal record_goal(const pipeline::DaemonConfig& config, const Clock& clock, int frames = 5);

// mrnavd --goal FILE: pipeline.pathway's parts for the goal in config.goal.file (loaded with
// representation.cell_m as the advice cell size). Throws InputError: no such file, a malformed goal,
// an unknown pathway or a goal without its representation.
pipeline::Pathway pathway_for_goal(const pipeline::DaemonConfig& config);

}  // namespace mrnav::pathways
