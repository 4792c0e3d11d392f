#pragma once
// Helpers shared by the ego tests: the comparison of reduction sums, the TUM pair.
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "mrnav/ego/egomotion.hpp"
#include "mrnav/gpu/buffer.hpp"
#include "kernel_test.hpp"  // to_gpu, from_gpu
#include "test_support.hpp"

namespace mrnav::test {

// Reduction sums agree when every slot is within rel of its natural scale: sqrt(H_aa H_bb) for Gram
// entries, sqrt(H_aa sum r^2) for the right-hand side, the value itself for the scalar sums; histogram
// bins within 2 pixels + 0.1% of the valid pixels.
inline ::testing::AssertionResult sums_near(const ego::Sums& gpu, const ego::Sums& ref, double rel) {
  double diag[6];
  int k = 0;
  for (int a = 0; a < 6; ++a)
    for (int b = a; b < 6; ++b, ++k)
      if (a == b) diag[a] = std::abs(ref[size_t(k)]);
  double worst = 0;
  int worst_slot = -1;
  k = 0;
  auto check = [&](int slot, double scale) {
    const double e = std::abs(gpu[size_t(slot)] - ref[size_t(slot)]) / (scale + 1e-30);
    if (!(e <= worst) || !std::isfinite(gpu[size_t(slot)])) worst = std::isfinite(e) ? e : 1e300, worst_slot = slot;
  };
  for (int a = 0; a < 6; ++a)
    for (int b = a; b < 6; ++b) check(k++, std::sqrt(diag[a] * diag[b]) + 1e-12);
  for (int a = 0; a < 6; ++a) check(ego::kSlotB + a, std::sqrt(diag[a] * std::abs(ref[ego::kSlotWr2])) + 1e-12);
  for (int s = ego::kSlotWr2; s < ego::kSlotHistogram; ++s) check(s, std::abs(ref[size_t(s)]) + 1e-9);
  // Histogram bins: a residual on a bin edge may fall either side in float: allow 2 + 0.1% of the pixels.
  for (int s = ego::kSlotHistogram; s < ego::kSlots; ++s)
    check(s, (2.0 + 1e-3 * std::abs(ref[ego::kSlotCount])) / rel);
  std::string msg = "worst slot " + std::to_string(worst_slot) + " relative error " + std::to_string(worst) +
                    " (tolerance " + std::to_string(rel) + "), valid pixels gpu " +
                    std::to_string(gpu[ego::kSlotCount]) + " ref " + std::to_string(ref[ego::kSlotCount]);
  if (worst <= rel) return ::testing::AssertionSuccess() << msg;
  return ::testing::AssertionFailure() << msg << "; slot gpu " << gpu[size_t(worst_slot)] << " ref "
                                       << ref[size_t(worst_slot)];
}

// The shared TUM fr1/desk pair (README of the data): intrinsics with distortion, poses world-from-camera.
struct TumPair {
  ImageF a, b;        // grey, 0..255
  ImageF depth_a;     // metres, 0 = none
  Intrinsics k;
  ego::Motion truth;  // A (prev) -> B (curr)
};
std::optional<TumPair> load_tum_pair();

// images_near for flow-like images where NaN marks unknown: NaN must match NaN, the rest images_near.
::testing::AssertionResult unknown_aware_near(const ImageF& gpu, const ImageF& ref, Tolerance tol);

// The flow that a depth image of A (metres, 0 = none -> NaN flow) and a motion imply (exact transfer).
FlowField flow_from_depth(const ImageF& depth, const Intrinsics& k, const ego::Motion& motion);

// Depth states agree: count and rejection tally equal, rho within abs + rel |rho|, variance within rel;
// at most `max_bad` of the pixels may differ (decisions at a gate in float vs double).
::testing::AssertionResult states_near(const ego::DepthState& gpu, const ego::DepthState& ref, double abs, double rel,
                                       double max_bad);

}  // namespace mrnav::test
