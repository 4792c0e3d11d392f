#pragma once
// A Gaussian image pyramid on the GPU for the gradient-based egomotion (the IPOL zoom step of
// vision::ImageOps: pre-smoothing at level 0, then blur + bicubic resampling by eta per level). The TV-L1
// flow builds the same kind of pyramid; PyramidLevel takes either.
//
// Contract: built at setup for one image size (allocates every level); record() only records into a
// caller's command list. Single-threaded use (the GPU thread).
#include <memory>
#include <vector>

#include "mrnav/ego/egomotion.hpp"

namespace mrnav::ego {

struct PyramidParams {
  double eta = 0.5;         // zoom factor per level
  int min_width = 40;       // no level narrower or lower than these
  int min_height = 30;
  double presmooth = 0.8;   // Gaussian sigma at level 0 (0: none)
};

// The level sizes and scales for an image (level 0 first).
std::vector<LevelGeometry> pyramid_geometry(int width, int height, const PyramidParams& p);
// CPU twin of ImagePyramid::record (vision::ref, double precision).
std::vector<ImageF> ref_pyramid(const ImageF& image, const PyramidParams& p);

class ImagePyramid {
 public:
  ImagePyramid(gpu::Context& ctx, const vision::ImageOps& ops, int width, int height, const PyramidParams& p = {});
  const std::vector<LevelGeometry>& geometry() const { return geometry_; }
  int levels() const { return static_cast<int>(geometry_.size()); }
  const gpu::Buffer& level(int i) const { return levels_[size_t(i)]; }
  // Builds every level from a float image of level-0 size (which may be any buffer, e.g. the input of a
  // conversion). Ends with a barrier: the levels may be read by the next command.
  void record(gpu::CommandList& cmd, const gpu::Buffer& image) const;

 private:
  const vision::ImageOps& ops_;
  PyramidParams params_;
  std::vector<LevelGeometry> geometry_;
  std::unique_ptr<vision::GaussianTaps> presmooth_;
  std::unique_ptr<vision::GaussianTaps> zoom_;
  std::vector<gpu::Buffer> levels_;
  gpu::Buffer tmp_, smooth_;
};

// The pair's levels for Egomotion::from_gradients.
std::vector<PyramidLevel> pair_levels(const ImagePyramid& a, const ImagePyramid& b);

}  // namespace mrnav::ego
