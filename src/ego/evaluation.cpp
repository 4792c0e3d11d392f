#include "mrnav/ego/evaluation.hpp"

#include <algorithm>
#include <cmath>

#include "mrnav/core/geometry.hpp"
#include "mrnav/core/stats.hpp"

namespace mrnav::ego {

PairError pair_error(const Motion& estimate, const Motion& truth) {
  PairError e;
  e.rotation_deg = rotation_error_deg(estimate.rotation, truth.rotation);
  const double n = estimate.translation.norm();
  e.direction_deg = n > 0 ? direction_error_deg(estimate.translation, truth.translation) : 90.0;
  Motion scaled = estimate;
  scaled.translation = n > 0 ? Eigen::Vector3d(estimate.translation * (truth.translation.norm() / n))
                             : Eigen::Vector3d::Zero();
  const Eigen::Isometry3d err = truth.pose().inverse() * scaled.pose();
  e.rpe_translation = err.translation().norm();
  e.rpe_rotation_deg = rad2deg(Eigen::AngleAxisd(err.linear()).angle());
  return e;
}

ErrorStats error_stats(const std::vector<double>& v) {
  ErrorStats s;
  s.n = static_cast<int>(v.size());
  if (v.empty()) return s;
  double sum = 0, sum2 = 0;
  for (double x : v) sum += x, sum2 += x * x;
  s.mean = sum / s.n;
  s.rmse = std::sqrt(sum2 / s.n);
  s.std = std::sqrt(std::max(sum2 / s.n - s.mean * s.mean, 0.0));
  s.median = stats::median(v);
  s.p90 = stats::percentile(v, 90);
  s.min = *std::min_element(v.begin(), v.end());
  s.max = *std::max_element(v.begin(), v.end());
  return s;
}

}  // namespace mrnav::ego
