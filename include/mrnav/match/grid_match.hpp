#pragma once
// Correlative grid matching (Olson 2009, "Real-time correlative scan matching"; the exact
// multi-resolution search as Cartographer's branch and bound).
//
// The search finds T_GC = (theta, tx, ty), current robot frame -> goal robot frame, maximising the
// score  S(T) = sum over the current occupied cells p of  L(T p),  where L is a lookup table over the
// goal grid: L = exp(-d^2 / (2 sigma^2)) with d the distance to the nearest goal-occupied cell, and
// L = max(that, unknown_score) where the goal saw nothing (outside its visibility mask or its grid),
// so that a point the goal could not have seen neither counts as a hit nor as a miss. A goal grid with a
// spread (OccupancyGrid::spread, optic-flow depth) widens each cell's kernel along its camera ray. Rotations step
// by Olson's acos(1 - r^2 / (2 d_max^2)) (r the cell size, d_max the farthest current point) within
// +-max_rotation; translations step by one cell within +-max_translation.
//
// Exact search: tables L_h(c) = max of L over the 2^h x 2^h block of cells starting at c bound the
// score of every translation in a block; candidates are expanded depth first, best bound first, and a
// block is dropped when its bound cannot beat the best full-resolution score found. The result is the
// brute-force optimum, ties broken the same way (the first in (rotation, tx, ty) order).
//
// What the controller reads: goal_in_current = T_CG = T_GC^-1, the goal's pose in the current robot
// frame (robot 1 m directly behind the goal => (1, 0, 0)), as in docs/algorithms.md B 6.
#include <cstdint>
#include <expected>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "mrnav/core/error.hpp"
#include "mrnav/core/geometry.hpp"
#include "mrnav/match/grid.hpp"

namespace mrnav::match {

struct GridMatchParams {
  double max_rotation_deg = 30.0;    // search window +-, degrees
  double rotation_step_deg = 0.0;    // 0: Olson's step from the cell size and the farthest current point
  double max_translation_m = 1.5;    // search window +- in x and y, metres
  double sigma_m = 0.05;             // width of the distance kernel of the goal table, metres
  double unknown_score = 0.3;        // table value where the goal saw nothing, in [0, 1)
  bool brute_force = false;          // score every candidate (for tests)
  int levels = 0;                    // branch-and-bound depth (block 2^levels cells); 0 = automatic
  double posterior_temperature = 0.01;  // posterior weight exp((s - s_best) / T), s the normalised score
  // The rival of the confidence lies farther than this from the optimum: 0 = kRivalCells cells and
  // kRivalSteps rotation steps. A wider exclusion asks "is there another pose" rather than "how sharp is
  // this peak" (coarse, noisy depth gives broad peaks).
  double rival_radius_m = 0.0;
  double rival_rotation_deg = 0.0;

  // Throws InputError naming the parameter and its range.
  void validate() const;
};

struct GridMatch {
  Pose2 goal_in_current;  // T_CG, refined below the lattice (Gauss-Newton on the interpolated table)
  Pose2 current_in_goal;  // T_GC, refined
  Pose2 discrete;         // T_GC at the optimum on the search lattice
  int rotation_index = 0;  // optimum: theta = rotation_index * rotation_step
  int tx_cells = 0, ty_cells = 0;  // optimum: t = cells * cell size
  double rotation_step = 0.0;      // radians
  int64_t raw_score = 0;           // sum of table values (integers, table scale kGridScoreScale)
  double score = 0.0;              // raw_score / (points * scale), in [0, 1]
  // Peak against its best rival: confidence = (score - rival_score) / (score - unknown_score) in
  // [0, 1], where rival_score is the best normalised score farther than kRivalCells cells or
  // kRivalSteps rotation steps (or the rival_* parameters) from the optimum (a second exact search).
  // Near 0: another pose explains
  // the view as well (a corridor, a lone wall), do not trust the step.
  double confidence = 0.0;
  double rival_score = 0.0;
  // Covariance of (x, y, theta) of goal_in_current under the local posterior exp((s - score) / T)
  // over +-2 rotation steps and +-3 cells (so bounded by that window).
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  double overlap = 0.0;    // fraction of current points that land where the goal saw, at the optimum
  int points = 0;          // current occupied cells scored
  int64_t evaluations = 0;              // candidate scores computed by the search (bounds included)
  int64_t brute_force_evaluations = 0;  // candidates on the lattice (what brute force computes)
  int64_t rival_evaluations = 0;        // the rival search's
};

inline constexpr int kRivalCells = 3;
inline constexpr int kRivalSteps = 3;

inline constexpr int kGridScoreScale = 10000;

// Contract: built once per goal at setup (distance transform, table pyramid); match() is the
// per-frame call, const, never throws, and may run on any thread concurrently with other match()
// calls on the same matcher.
class GridMatcher {
 public:
  GridMatcher(const OccupancyGrid& goal, const GridMatchParams& params);

  Expected<GridMatch> match(const OccupancyGrid& current) const;
  // The same with the search centred on a prediction of T_GC (a tracked goal, odometry): the current
  // points are mapped by `prior` first, so the windows are +-max_translation and +-max_rotation around
  // it. Every pose of the result is the full transform (the search's correction composed with the
  // prior); rotation_index and tx_cells / ty_cells are the correction's lattice position.
  Expected<GridMatch> match(const OccupancyGrid& current, const Pose2& prior_current_in_goal) const;

  const GridMatchParams& params() const { return params_; }
  const GridGeometry& goal_geometry() const { return geo_; }
  int levels() const { return levels_; }

 private:
  struct Rotated;
  struct Peak {
    int64_t score;
    int j, kx, ky;
  };
  struct Exclusion {
    int j, kx, ky, steps, cells;
  };
  // The exact (or, with brute_force, exhaustive) search; lattice points inside `ex` are skipped.
  Peak search(const std::vector<Rotated>& rots, const Exclusion* ex, int64_t& evals) const;
  // A goal grid with a spread (OccupancyGrid::spread): each occupied cell's kernel in the level-0 table
  // widened along the ray from the goal's camera, so that far, uncertain depth matches loosely.
  void widen_along_rays(const OccupancyGrid& goal, std::vector<uint16_t>& t0) const;
  static constexpr double kMaxSpreadM = 1.0;  // a cell's spread counts up to this (the kernel's extent)
  static constexpr double kWidenSigmas = 3.0;
  int64_t score(const Rotated& r, int level, int kx, int ky) const;
  // Bilinear table value (and its gradient per metre) at a goal-frame point.
  double sample(const Eigen::Vector2d& q, Eigen::Vector2d* grad) const;
  Pose2 refine(const std::vector<Eigen::Vector2d>& pts, const Pose2& start, double step) const;

  GridMatchParams params_;
  GridGeometry geo_;
  ImageU8 goal_seen_;
  int window_ = 0;  // W: translations -W..W cells
  int levels_ = 0;
  int pad_ = 0;     // table margin around the goal grid, cells
  int stride_ = 0;  // table row length
  uint16_t unknown_ = 0;
  std::vector<std::vector<uint16_t>> tables_;  // level h: max over 2^h x 2^h blocks
};

// Squared Euclidean distance (in cells) from every cell to the nearest nonzero cell of `mask`
// (Felzenszwalb & Huttenlocher 2012); +inf-like large values when the mask is empty.
ImageD squared_distance_transform(const ImageU8& mask);

}  // namespace mrnav::match
