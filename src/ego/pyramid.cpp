#include "mrnav/ego/pyramid.hpp"

#include "mrnav/core/error.hpp"

namespace mrnav::ego {

std::vector<LevelGeometry> pyramid_geometry(int width, int height, const PyramidParams& p) {
  if (!(p.eta > 0 && p.eta < 1)) throw InputError("pyramid: eta must lie in (0, 1)");
  std::vector<LevelGeometry> g{{width, height, 1.0, 1.0}};
  for (;;) {
    const int w = vision::ref::zoom_size(g.back().width, p.eta), h = vision::ref::zoom_size(g.back().height, p.eta);
    if (w < p.min_width || h < p.min_height) break;
    g.push_back({w, h, g.back().scale_x / p.eta, g.back().scale_y / p.eta});
  }
  return g;
}

std::vector<ImageF> ref_pyramid(const ImageF& image, const PyramidParams& p) {
  const auto g = pyramid_geometry(image.width(), image.height(), p);
  std::vector<ImageF> out{p.presmooth > 0 ? vision::ref::gaussian(image, p.presmooth) : image};
  for (size_t i = 1; i < g.size(); ++i) out.push_back(vision::ref::zoom_out(out.back(), p.eta));
  return out;
}

ImagePyramid::ImagePyramid(gpu::Context& ctx, const vision::ImageOps& ops, int width, int height,
                           const PyramidParams& p)
    : ops_(ops), params_(p), geometry_(pyramid_geometry(width, height, p)) {
  if (p.presmooth > 0) presmooth_ = std::make_unique<vision::GaussianTaps>(ctx, p.presmooth);
  zoom_ = std::make_unique<vision::GaussianTaps>(ctx, vision::ref::zoom_sigma(p.eta));
  for (const auto& g : geometry_) levels_.emplace_back(ctx, vision::float_bytes(g.width, g.height));
  tmp_ = gpu::Buffer(ctx, vision::float_bytes(width, height));
  smooth_ = gpu::Buffer(ctx, vision::float_bytes(width, height));
}

void ImagePyramid::record(gpu::CommandList& cmd, const gpu::Buffer& image) const {
  const auto& g0 = geometry_[0];
  if (presmooth_) {
    ops_.gaussian(cmd, *presmooth_, image, tmp_, levels_[0], g0.width, g0.height);
  } else {
    // image written by earlier work, read by this copy
    cmd.barrier(gpu::Hazard::ComputeToTransfer);
    cmd.copy(image, levels_[0], vision::float_bytes(g0.width, g0.height));
    // level 0 written by the copy, read by the next blur
    cmd.barrier(gpu::Hazard::TransferToCompute);
  }
  for (size_t i = 1; i < geometry_.size(); ++i) {
    // level i-1 written by the previous step, read by this blur (tmp_ and smooth_ reused)
    cmd.barrier(gpu::Hazard::ComputeToCompute);
    const auto& s = geometry_[i - 1];
    const auto& d = geometry_[i];
    ops_.zoom_out(cmd, *zoom_, levels_[i - 1], tmp_, smooth_, levels_[i], s.width, s.height, d.width, d.height,
                  params_.eta);
  }
  // every level written, read by the estimator
  cmd.barrier(gpu::Hazard::ComputeToCompute);
}

std::vector<PyramidLevel> pair_levels(const ImagePyramid& a, const ImagePyramid& b) {
  std::vector<PyramidLevel> out;
  for (int i = 0; i < std::min(a.levels(), b.levels()); ++i)
    out.push_back({&a.level(i), &b.level(i), a.geometry()[size_t(i)]});
  return out;
}

}  // namespace mrnav::ego
