#pragma once
// 2D similarity transforms between line sets and the result both line matchers return.
//
// Image coordinates (x right, y down): theta turns +x toward +y, i.e. clockwise on the screen. A
// positive scale and a rotation never mirror, so a line's polarity (bright side on its left) is kept.
#include <optional>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "mrnav/match/lines.hpp"

namespace mrnav::match {

struct Similarity2 {
  double theta = 0.0;  // radians
  double scale = 1.0;
  double tx = 0.0, ty = 0.0;  // pixels

  // x' = scale * R(theta) x + t
  Eigen::Vector2d operator()(const Eigen::Vector2d& p) const;
  Eigen::Vector2d operator()(double x, double y) const { return (*this)(Eigen::Vector2d(x, y)); }
  // The segment's endpoints mapped, length scaled; attributes and polarity kept.
  Line operator()(const Line& l) const;
  Similarity2 inverse() const;
  // (a * b)(x) = a(b(x))
  Similarity2 operator*(const Similarity2& b) const;
};

// The similarity about a centre c: x' = c + t + s R (x - c).
Similarity2 similarity_about(const Eigen::Vector2d& centre, double theta, double scale, double tx, double ty);

// Weighted Procrustes / Umeyama in 2D (docs/algorithms.md B 4.3): the similarity (rigid with
// with_scale = false) minimising sum w_i |b_i - T a_i|^2. Empty when the weights vanish or the a_i
// coincide.
std::optional<Similarity2> fit_similarity(std::span<const Eigen::Vector2d> a, std::span<const Eigen::Vector2d> b,
                                          std::span<const double> w, bool with_scale = true);

struct LineCorrespondence {
  int goal = -1;     // index into the goal set
  int current = -1;  // index into the current set
  double weight = 0.0;  // matcher's belief in [0, 1] (SME: normalised support; PMHT: posterior weight)
};

// What the SME and PMHT matchers return: the goal set mapped into the current image,
// x_current = goal_to_current(x_goal), i.e. T_{C<-G} in image coordinates.
struct LineMatch {
  Similarity2 goal_to_current;
  std::vector<LineCorrespondence> correspondences;
  int inliers = 0;           // correspondences that fit the transform
  double confidence = 0.0;   // in [0, 1]; see each matcher
  double residual_px = 0.0;  // RMS distance of corresponding current midpoints from their mapped goal lines
  double structural_score = 0.0;  // SME: structural evaluation score of the chosen mapping
  double log_likelihood = 0.0;    // PMHT: final data log-likelihood
  int iterations = 0;             // PMHT: EM iterations run
};

}  // namespace mrnav::match
