#pragma once
// Pictures of the pipeline's stages for people (`--dump DIR` on `mrnav profile`, `mrnav flow` and
// `mrnav sim run`): one PNG per stage and frame, named <frame>-<what>.png with the frame number
// zero-padded to five digits, each with a title band saying what it shows:
//   input               the camera image at the working size
//   flow                the TV-L1 flow, Middlebury colour wheel (viz::flow_to_rgb), with the wheel and the
//                       magnitude at full saturation as a key
//   translational-flow  the flow less its rotational part (u - B w), on the same scale as the flow
//   inverse-depth       the fused inverse depth (1/m) through viz::scalar_to_rgb, unknown black, with a
//                       colour bar labelled in metres
//   grid                the occupancy grid in the robot frame (forward up the picture, left to the left):
//                       unknown, seen free, occupied; the goal's grid drawn over it at the recovered goal
//                       pose (where the matcher found one), the robot and the goal pose
//   lines               the goal view with the goal's lines beside the current image with its lines;
//                       corresponding lines in one colour, joined across
// A picture is written only when its inputs are given; small images are enlarged (nearest neighbour)
// so that the key and labels stay readable. Files are written atomically (core io).
#include <cstdint>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "mrnav/core/geometry.hpp"
#include "mrnav/core/image.hpp"
#include "mrnav/pipeline/frame_step.hpp"
#include "mrnav/pipeline/pictured.hpp"

namespace mrnav::harness {

using pipeline::PictureInputs;
using pipeline::Pictured;

using pipeline::inverse_of_depth;

// Writes the pictures the inputs allow into `dir` (created if missing); returns the files written.
// Throws Error when the folder or a file cannot be written.
std::vector<std::filesystem::path> write_pictures(const std::filesystem::path& dir, int64_t frame,
                                                  const PictureInputs& in);

// Which frames to dump: listed numbers and/or every Nth (0 = none by period).
struct DumpSelection {
  std::vector<int64_t> frames;
  int64_t every = 0;
  bool wants(int64_t frame) const;
  bool empty() const { return frames.empty() && every <= 0; }
};
// "0,10,20" (a list of frame numbers) or "every:N". Throws InputError naming `option` and the text.
DumpSelection parse_dump_frames(const std::string& text, const char* option = "--dump-frames");

}  // namespace mrnav::harness
