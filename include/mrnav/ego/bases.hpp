#pragma once
// Translational basis flows (Roberts, Potthast, Dellaert 2009; Arkin et al. 2013, 3.1). The motion field
// gives the translational flow of a static scene as rho(x) A(x) t (camera_model.hpp): its basis flows are
// fixed by the intrinsics up to one scalar field, the scene's typical inverse depth rho(x) seen from each
// pixel. A Bases object is that field for one camera and image size, from one of:
//   - a prior: the floor plane seen from the camera mount (height and tilt), capped by a constant depth
//     (the nearest of the floor and a wall at `constant_depth`); a constant depth alone without a mount;
//   - learning (`mrnav bases learn`): per pixel, the least-squares rho over a sequence with known motion
//     and flow, min sum_i |u_t,i - rho a_i|^2 + lambda (rho - rho_prior)^2, so where the motion never
//     excites a pixel (near the focus of expansion, out of view) it keeps the prior; optionally smoothed
//     by information-weighted Gaussian filtering;
//   - a depth image of frame A (--depth), with the prior where it has no reading.
// The rotational bases need no file: they follow from the intrinsics (and distortion) alone.
//
// File: little-endian binary, "MRNAVBAS", u32 version (1), u32 width, height, 9 f64 intrinsics (fx fy cx
// cy k1 k2 p1 p2 k3), u32 source, u32 metric, u32 n + n bytes of description, then width*height f32 rho
// and width*height f32 information. Loading for another image size or camera is an InputError saying so.
#include <filesystem>
#include <optional>
#include <string>

#include "mrnav/core/geometry.hpp"
#include "mrnav/core/image.hpp"
#include "mrnav/ego/motion.hpp"

namespace mrnav::ego {

enum class BasisSource : uint32_t { Prior = 0, Learned = 1, Depth = 2 };
const char* to_string(BasisSource s);

struct Bases {
  Intrinsics intrinsics;
  ImageF rho;          // basis inverse depth, 1/m when metric
  ImageF information;  // sum |a|^2 of the data behind each pixel (0 for a prior)
  BasisSource source = BasisSource::Prior;
  bool metric = false;  // true when rho is in 1/m (from a mount, metric learning or a depth image)
  std::string description;
};

struct PriorParams {
  double constant_depth = 3.0;  // metres: the wall beyond which no floor is seen
};
// Floor plane from the mount + constant depth (metric), or constant depth alone without a mount.
Bases prior_bases(const Intrinsics& k, const std::optional<CameraMount>& mount, const PriorParams& p = {});
// A depth image of A (metres, 0 = none) as basis; pixels without depth take `fallback`.
Bases depth_bases(const ImageF& depth, const Bases& fallback);

void save_bases(const std::filesystem::path& path, const Bases& bases);
// Throws InputError for a file that is not a bases file, another version, or another camera/size.
Bases load_bases(const std::filesystem::path& path, const Intrinsics& expected);

struct LearnParams {
  double lambda_rel = 0.05;   // regularisation weight, relative to the mean information per pixel
  double smooth_sigma = 1.5;  // pixels (0: no smoothing)
};

// Accumulates per-pixel evidence from frame pairs with known motion and flow (learning on the CPU,
// with the kernels' references).
class BasisLearner {
 public:
  explicit BasisLearner(const Intrinsics& k);
  // flow: exact or estimated flow of the pair (unknown = NaN); motion: its ground-truth motion (metres).
  void add_pair(const FlowField& flow, const Motion& motion);
  int pairs() const { return pairs_; }
  Bases finish(const Bases& prior, const LearnParams& p) const;

 private:
  Intrinsics k_;
  std::vector<float> nmap_;
  ImageD sum_a2_, sum_a2_rho_;
  int pairs_ = 0;
};

}  // namespace mrnav::ego
