#include "ego_test_util.hpp"

#include <cmath>

#include <fmt/core.h>

#include "mrnav/core/io.hpp"
#include "mrnav/ego/sequence.hpp"

namespace mrnav::test {

std::optional<TumPair> load_tum_pair() {
  auto dir = data_file("rgbd/tum-fr1-desk-a");
  if (!dir) return std::nullopt;
  // Intrinsics and distortion of the fr1 colour camera (the TUM fr1 calibration, docs/testing.md).
  const auto k = ego::parse_intrinsics("517.3,516.5,318.6,255.3,0.2624,-0.9531,-0.0054,0.0026,1.1633", 640, 480);
  const auto seq = ego::read_sequence(*dir, k);
  TumPair p;
  p.k = seq.camera().intrinsics;
  p.a = seq.frame(0);
  p.b = seq.frame(1);
  p.depth_a = seq.depth(0);
  p.truth = seq.motion(0);
  return p;
}

::testing::AssertionResult unknown_aware_near(const ImageF& gpu, const ImageF& ref, Tolerance tol) {
  if (!gpu.same_size(ref)) return images_near(gpu, ref, tol);
  ImageF g = gpu, r = ref;
  for (size_t i = 0; i < r.size(); ++i) {
    if (std::isnan(r[i]) != std::isnan(g[i]))
      return ::testing::AssertionFailure() << "pixel " << i << ": shader " << g[i] << ", reference " << r[i]
                                           << " (unknown in one only)";
    if (std::isnan(r[i])) g[i] = r[i] = 0.0f;
  }
  return images_near(g, r, tol);
}

FlowField flow_from_depth(const ImageF& depth, const Intrinsics& k, const ego::Motion& motion) {
  const ego::CameraModel cam(k);
  const ego::Transfer xf = ego::Transfer::of(motion);
  FlowField f(k.width, k.height, std::nanf(""));
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      const float z = depth(x, y);
      const auto n = cam.normalized(x, y);
      if (!(z > 0) || !n) continue;
      const Eigen::Vector3d X = xf.m * Eigen::Vector3d(n->x(), n->y(), 1.0) - (1.0 / z) * xf.s;
      if (X.z() <= 0) continue;
      const Eigen::Vector2d q = cam.pixel(X.head<2>() / X.z());
      f.u(x, y) = float(q.x() - x);
      f.v(x, y) = float(q.y() - y);
    }
  return f;
}

::testing::AssertionResult states_near(const ego::DepthState& gpu, const ego::DepthState& ref, double abs, double rel,
                                       double max_bad) {
  if (gpu.size() != ref.size()) return ::testing::AssertionFailure() << "sizes differ";
  size_t bad = 0, first = 0;
  double worst_rho = 0;
  for (size_t i = 0; i < ref.size(); ++i) {
    const auto& g = gpu[i];
    const auto& r = ref[i];
    const double drho = std::abs(double(g[0]) - r[0]);
    const bool ok = g[2] == r[2] && g[3] == r[3] && drho <= abs + rel * std::abs(r[0]) &&
                    std::abs(double(g[1]) - r[1]) <= 1e-30 + rel * 10 * std::abs(r[1]) && g.allFinite();
    if (g[2] == r[2]) worst_rho = std::max(worst_rho, drho);
    if (!ok && bad++ == 0) first = i;
  }
  const double share = double(bad) / double(std::max<size_t>(ref.size(), 1));
  std::string msg = fmt::format("{} of {} pixels differ ({:.3f}%, allowed {:.3f}%), worst rho error {:.3g}", bad,
                                ref.size(), 100 * share, 100 * max_bad, worst_rho);
  if (share <= max_bad) return ::testing::AssertionSuccess() << msg;
  const auto& g = gpu[first];
  const auto& r = ref[first];
  return ::testing::AssertionFailure() << msg
                                       << fmt::format("; first at {}: gpu ({:g} {:g} {:g} {:g}) ref ({:g} {:g} {:g} {:g})",
                                                      first, g[0], g[1], g[2], g[3], r[0], r[1], r[2], r[3]);
}

}  // namespace mrnav::test
