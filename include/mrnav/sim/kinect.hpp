#pragma once
// The simulated Kinect v1's depth errors (sim::KinectSpec; docs/simulator.md), applied to a rendered
// frame's exact depth in this order:
//   dark    no reading where the surface's grey level before the camera's gain is below dark_level;
//   offset  the depth as the IR camera sees it, ir_offset_m to the left of the colour camera (a pure
//           sideways shift, u' = u + fx t / z, each row forward-warped with a z-test; neighbours on one
//           surface fill the pixels between them, so only disoccluded pixels are left without reading);
//   edges   no reading where a neighbour's depth differs by more than edge_jump (relative), nor where the
//           IR projector, baseline_m to the right of the IR camera, cannot see the surface (its shadow
//           beside every near object, fx b (1/z_near - 1/z_far) pixels wide);
//   noise   Gaussian noise on the disparity f b / z in the device's own pixels (kKinectFocalPx), so the
//           depth's std dev is z^2 sigma / (f b).
// 0 = no reading (pathways::KinectDepthModel then turns it into the Kinect's no-data value).
//
// Contract: built at setup for one image size; apply() allocates nothing once `out` has its size, and
// its output depends only on the frame, the frame index and the seed.
#include <cstdint>
#include <vector>

#include "mrnav/core/geometry.hpp"
#include "mrnav/core/image.hpp"
#include "mrnav/sim/renderer.hpp"
#include "mrnav/sim/scenario.hpp"

namespace mrnav::sim {

// The Kinect v1 depth camera's focal length at its 640x480 resolution (pixels).
inline constexpr double kKinectFocalPx = 580.0;

class KinectSensor {
 public:
  KinectSensor(const KinectSpec& spec, const Intrinsics& k, uint64_t seed);
  bool ideal() const { return !(spec_.noise || spec_.edges || spec_.dark || spec_.offset); }
  // The depth the Kinect would report for `frame` (its depth, grey and exposure), metres, 0 = none.
  void apply(const RenderedFrame& frame, uint64_t frame_index, ImageF& out);

 private:
  void offset(const ImageF& in, ImageF& out) const;
  void edges(const ImageF& in, ImageF& out) const;

  KinectSpec spec_;
  Intrinsics k_;
  uint64_t seed_;
  ImageF a_, b_;  // scratch
};

}  // namespace mrnav::sim
