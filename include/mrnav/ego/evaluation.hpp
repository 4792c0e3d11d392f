#pragma once
// Errors of monocular two-view motion against ground truth, as `mrnav ego --sequence` and
// `mrnav bench ego` report them: per pair the rotation error and the translation direction error, and
// over a sequence the relative pose error as the evo tool computes it (evo_rpe, delta = the pair gap):
// E_i = (Q_i^-1 Q_{i+gap})^-1 (P_i^-1 P_{i+gap}), with the estimated translation (a direction) given the
// ground truth's length, since a monocular pair has no scale.
#include <vector>

#include "mrnav/ego/motion.hpp"

namespace mrnav::ego {

struct PairError {
  double rotation_deg = 0;   // angle of R_est^T R_true
  double direction_deg = 0;  // angle between the translations; 90 when the estimate has none
  double rpe_translation = 0;  // |trans(E)| in the ground truth's units, the estimate scaled to its length
  double rpe_rotation_deg = 0; // angle(E) (= rotation_deg)
};
PairError pair_error(const Motion& estimate, const Motion& truth);

// evo's statistics of one error over the pairs.
struct ErrorStats {
  double rmse = 0, mean = 0, median = 0, std = 0, min = 0, max = 0, p90 = 0;
  int n = 0;
};
ErrorStats error_stats(const std::vector<double>& v);

}  // namespace mrnav::ego
