#pragma once
// What a stage of the frame path can show of its last frame, for the pictures (harness/pictures.hpp
// writes them): the inputs of every picture, and the interface a stage implements to set the ones it
// has. FrameStep::add_pictures (pipeline/frame_step.hpp) asks the GPU extensions and the matcher.
#include <optional>
#include <span>
#include <string>

#include "mrnav/core/geometry.hpp"
#include "mrnav/core/image.hpp"
#include "mrnav/match/grid.hpp"
#include "mrnav/match/lines.hpp"
#include "mrnav/match/similarity.hpp"

namespace mrnav::pipeline {

struct PictureInputs {
  const ImageU8* input = nullptr;               // camera image (working size)
  const FlowField* flow = nullptr;              // pixels per frame
  const FlowField* translational_flow = nullptr;
  const ImageF* inverse_depth = nullptr;        // 1/m; 0, NaN or negative = unknown
  const match::OccupancyGrid* grid = nullptr;   // this frame's
  const match::OccupancyGrid* goal_grid = nullptr;
  std::optional<Pose2> goal_in_robot;           // T_robot_goal as the matcher recovered it (none: no match)
  double confidence = 0.0;                      // of that match
  const match::LineSet* lines = nullptr;        // this frame's lines (on `input`)
  const match::LineSet* goal_lines = nullptr;   // the goal's (on `goal_view` when given)
  const ImageU8* goal_view = nullptr;
  std::span<const match::LineCorrespondence> correspondences;  // goal index -> current index
  std::string match_note;                       // how the lines were matched (shown on the lines picture)
  std::string caption;                          // appended to every title ("pathway flow-grid, frame 12")
  // What inverse_depth is, for its title: the optic-flow pathway's fused estimate, or a depth sensor's.
  std::string inverse_depth_what = "fused inverse depth (optic flow)";
};

// A stage that can show what it built for the last frame (the pathways' matchers: the grid and the goal's
// grid at the recovered pose; the lines and their matches). add_pictures() sets the inputs it has; they
// point into the stage and stay valid until its next frame. Called from the stage's own thread.
class Pictured {
 public:
  virtual ~Pictured() = default;
  virtual void add_pictures(PictureInputs& in) const = 0;
};

}  // namespace mrnav::pipeline
