#include "mrnav/match/grid_match.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"

namespace mrnav::match {

void GridMatchParams::validate() const {
  auto bad = [](const char* name, double v, const char* range) {
    throw InputError(fmt::format("grid match parameter {}: {} is out of range {}", name, v, range));
  };
  if (!(max_rotation_deg >= 0 && max_rotation_deg <= 180)) bad("max_rotation_deg", max_rotation_deg, "[0, 180]");
  if (!(rotation_step_deg >= 0 && rotation_step_deg <= 45)) bad("rotation_step_deg", rotation_step_deg, "[0, 45]");
  if (!(max_translation_m >= 0 && max_translation_m <= 50)) bad("max_translation_m", max_translation_m, "[0, 50] m");
  if (!(sigma_m > 0 && sigma_m <= 10)) bad("sigma_m", sigma_m, "(0, 10] m");
  if (!(unknown_score >= 0 && unknown_score < 1)) bad("unknown_score", unknown_score, "[0, 1)");
  if (levels < 0 || levels > 10) bad("levels", levels, "[0, 10]");
  if (!(posterior_temperature > 0 && posterior_temperature <= 10))
    bad("posterior_temperature", posterior_temperature, "(0, 10]");
  if (!(rival_radius_m >= 0 && rival_radius_m <= 50)) bad("rival_radius_m", rival_radius_m, "[0, 50] m");
  if (!(rival_rotation_deg >= 0 && rival_rotation_deg <= 180)) bad("rival_rotation_deg", rival_rotation_deg, "[0, 180]");
}

namespace {

// 1D squared distance transform of f (Felzenszwalb & Huttenlocher, "Distance Transforms of Sampled
// Functions", 2012): the lower envelope of the parabolas (q - p)^2 + f(p).
void dt_1d(const double* f, int n, double* out, std::vector<int>& v, std::vector<double>& z) {
  v.resize(size_t(n));
  z.resize(size_t(n) + 1);
  auto cross = [&](int q, int p) { return ((f[q] + double(q) * q) - (f[p] + double(p) * p)) / (2.0 * (q - p)); };
  int k = 0;
  v[0] = 0;
  z[0] = -std::numeric_limits<double>::infinity();
  z[1] = std::numeric_limits<double>::infinity();
  for (int q = 1; q < n; ++q) {
    double s = cross(q, v[size_t(k)]);
    while (s <= z[size_t(k)]) {
      --k;
      s = cross(q, v[size_t(k)]);
    }
    ++k;
    v[size_t(k)] = q;
    z[size_t(k)] = s;
    z[size_t(k) + 1] = std::numeric_limits<double>::infinity();
  }
  k = 0;
  for (int q = 0; q < n; ++q) {
    while (z[size_t(k) + 1] < q) ++k;
    const int p = v[size_t(k)];
    out[q] = double(q - p) * (q - p) + f[p];
  }
}

}  // namespace

ImageD squared_distance_transform(const ImageU8& mask) {
  const int w = mask.width(), h = mask.height();
  constexpr double kFar = 1e20;
  ImageD d(w, h);
  for (size_t i = 0; i < mask.size(); ++i) d[i] = mask[i] ? 0.0 : kFar;
  std::vector<int> v;
  std::vector<double> z, f(size_t(std::max(w, h))), out(size_t(std::max(w, h)));
  for (int x = 0; x < w; ++x) {
    for (int y = 0; y < h; ++y) f[size_t(y)] = d(x, y);
    dt_1d(f.data(), h, out.data(), v, z);
    for (int y = 0; y < h; ++y) d(x, y) = std::min(out[size_t(y)], kFar);
  }
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) f[size_t(x)] = d(x, y);
    dt_1d(f.data(), w, out.data(), v, z);
    for (int x = 0; x < w; ++x) d(x, y) = std::min(out[size_t(x)], kFar);
  }
  return d;
}

GridMatcher::GridMatcher(const OccupancyGrid& goal, const GridMatchParams& params)
    : params_(params), geo_(goal.geo), goal_seen_(goal.seen) {
  params_.validate();
  if (goal.occupied.width() != geo_.nx || goal.occupied.height() != geo_.ny || !goal.seen.same_size(goal.occupied))
    throw InputError("grid matcher: goal grid images do not match its geometry");
  if (goal.occupied_count() == 0) throw InputError("grid matcher: the goal grid has no occupied cells");
  window_ = int(std::ceil(params_.max_translation_m / geo_.cell - 1e-9));
  levels_ = params_.levels;
  if (levels_ == 0) {
    // Blocks up to about the window's half-width: coarser bounds are too loose to prune anything.
    levels_ = 1;
    while ((1 << (levels_ + 1)) <= std::max(2, window_) && levels_ < 6) ++levels_;
  }
  const int block = 1 << levels_;
  pad_ = 2 * window_ + block + 1;
  const int tw = geo_.nx + 2 * pad_, th = geo_.ny + 2 * pad_;
  stride_ = tw;
  unknown_ = uint16_t(std::lround(params_.unknown_score * kGridScoreScale));

  // Level 0: the distance kernel over the padded domain (obstacles only inside the goal grid).
  ImageU8 occ(tw, th, 0);
  for (int iy = 0; iy < geo_.ny; ++iy)
    for (int ix = 0; ix < geo_.nx; ++ix) occ(ix + pad_, iy + pad_) = goal.occupied(ix, iy);
  const ImageD d2 = squared_distance_transform(occ);
  const double k = geo_.cell * geo_.cell / (2.0 * params_.sigma_m * params_.sigma_m);
  tables_.assign(size_t(levels_) + 1, std::vector<uint16_t>(size_t(tw) * size_t(th)));
  auto& t0 = tables_[0];
  for (int y = 0; y < th; ++y)
    for (int x = 0; x < tw; ++x) {
      uint16_t v = uint16_t(std::lround(std::exp(-d2(x, y) * k) * kGridScoreScale));
      const int ix = x - pad_, iy = y - pad_;
      const bool seen = geo_.contains(ix, iy) && goal.seen(ix, iy);
      if (!seen) v = std::max(v, unknown_);
      t0[size_t(y) * size_t(tw) + size_t(x)] = v;
    }
  if (goal.spread.same_size(goal.occupied)) widen_along_rays(goal, t0);
  // Level h from h - 1: max over a shift of 2^(h-1) in x, then in y (beyond the table: unknown).
  std::vector<uint16_t> tmp(t0.size());
  for (int h = 1; h <= levels_; ++h) {
    const int s = 1 << (h - 1);
    const auto& src = tables_[size_t(h) - 1];
    auto& dst = tables_[size_t(h)];
    for (int y = 0; y < th; ++y)
      for (int x = 0; x < tw; ++x) {
        const size_t i = size_t(y) * size_t(tw) + size_t(x);
        tmp[i] = std::max(src[i], x + s < tw ? src[i + size_t(s)] : unknown_);
      }
    for (int y = 0; y < th; ++y)
      for (int x = 0; x < tw; ++x) {
        const size_t i = size_t(y) * size_t(tw) + size_t(x);
        dst[i] = std::max(tmp[i], y + s < th ? tmp[i + size_t(s) * size_t(tw)] : unknown_);
      }
  }
}

void GridMatcher::widen_along_rays(const OccupancyGrid& goal, std::vector<uint16_t>& t0) const {
  // Each occupied goal cell with a spread s: the kernel exp(-a^2 / (2 (sigma^2 + s^2)) - c^2 / (2 sigma^2)),
  // a along the ray from the goal's camera and c across it, out to kWidenSigmas of its long axis; the
  // table keeps the largest value at each point, as the distance kernel does.
  const double sigma = params_.sigma_m;
  for (int iy = 0; iy < geo_.ny; ++iy)
    for (int ix = 0; ix < geo_.nx; ++ix) {
      const double s = std::min(double(goal.spread(ix, iy)), kMaxSpreadM);
      if (!goal.occupied(ix, iy) || !(s > 0.0)) continue;
      const Eigen::Vector2d c = geo_.centre(ix, iy), ray = c - goal.spread_origin;
      if (ray.norm() <= 0.0) continue;
      const Eigen::Vector2d u = ray.normalized();
      const double along2 = 2.0 * (sigma * sigma + s * s), across2 = 2.0 * sigma * sigma;
      const int r = int(std::ceil(kWidenSigmas * std::sqrt(0.5 * along2) / geo_.cell));
      for (int dy = -r; dy <= r; ++dy)
        for (int dx = -r; dx <= r; ++dx) {
          const int x = ix + dx + pad_, y = iy + dy + pad_;
          if (x < 0 || y < 0 || x >= stride_ || size_t(y) * size_t(stride_) >= t0.size()) continue;
          const Eigen::Vector2d d(dx * geo_.cell, dy * geo_.cell);
          const double a = d.dot(u), b = d.x() * u.y() - d.y() * u.x();
          const auto v = uint16_t(std::lround(std::exp(-a * a / along2 - b * b / across2) * kGridScoreScale));
          uint16_t& t = t0[size_t(y) * size_t(stride_) + size_t(x)];
          t = std::max(t, v);
        }
    }
}

// The current points rotated by one candidate rotation, as table offsets at translation (0, 0).
struct GridMatcher::Rotated {
  int index = 0;                 // rotation index j (theta = j * step)
  std::vector<int32_t> offsets;  // table index of each active point
  int inactive = 0;              // points that cannot reach the goal grid at any translation
};

int64_t GridMatcher::score(const Rotated& r, int level, int kx, int ky) const {
  const uint16_t* t = tables_[size_t(level)].data() + (ptrdiff_t(ky) * stride_ + kx);
  int64_t s = int64_t(r.inactive) * unknown_;
  for (int32_t o : r.offsets) s += t[o];
  return s;
}

double GridMatcher::sample(const Eigen::Vector2d& q, Eigen::Vector2d* grad) const {
  // Table index space: cell (ix, iy) centre at (ix + pad, iy + pad).
  const double u = (q.x() - geo_.x0) / geo_.cell - 0.5 + pad_, v = (q.y() - geo_.y0) / geo_.cell - 0.5 + pad_;
  const int x = int(std::floor(u)), y = int(std::floor(v));
  const int th = int(tables_[0].size() / size_t(stride_));
  if (x < 0 || y < 0 || x + 1 >= stride_ || y + 1 >= th) {
    if (grad) grad->setZero();
    return unknown_;
  }
  const double fx = u - x, fy = v - y;
  const uint16_t* t = tables_[0].data() + size_t(y) * size_t(stride_) + size_t(x);
  const double a = t[0], b = t[1], c = t[stride_], d = t[stride_ + 1];
  if (grad) *grad = Eigen::Vector2d((b - a) * (1 - fy) + (d - c) * fy, (c - a) * (1 - fx) + (d - b) * fx) / geo_.cell;
  return a * (1 - fx) * (1 - fy) + b * fx * (1 - fy) + c * (1 - fx) * fy + d * fx * fy;
}

Pose2 GridMatcher::refine(const std::vector<Eigen::Vector2d>& pts, const Pose2& start, double step) const {
  // Minimise sum (1 - L(T p))^2 over (tx, ty, theta), L in [0, 1].
  auto cost = [&](const Pose2& t) {
    double c = 0;
    for (const auto& p : pts) {
      const double r = 1.0 - sample(t * p, nullptr) / kGridScoreScale;
      c += r * r;
    }
    return c;
  };
  Pose2 best = start;
  double best_cost = cost(start), lambda = 1e-3;
  for (int it = 0; it < 10; ++it) {
    Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    const double c = std::cos(best.theta), s = std::sin(best.theta);
    for (const auto& p : pts) {
      Eigen::Vector2d grad;
      const double r = 1.0 - sample(best * p, &grad) / kGridScoreScale;
      const Eigen::Vector2d dq_dtheta(-s * p.x() - c * p.y(), c * p.x() - s * p.y());
      const Eigen::Vector3d j = -Eigen::Vector3d(grad.x(), grad.y(), grad.dot(dq_dtheta)) / kGridScoreScale;
      h += j * j.transpose(), g += j * r;
    }
    bool improved = false;
    for (int tries = 0; tries < 5 && !improved; ++tries) {
      Eigen::Matrix3d a = h;
      a.diagonal() *= 1.0 + lambda;
      a.diagonal().array() += 1e-12;
      const Eigen::Vector3d d = -a.ldlt().solve(g);
      const Pose2 cand{best.x + d.x(), best.y + d.y(), best.theta + d.z()};
      const bool inside = std::abs(cand.x - start.x) <= geo_.cell && std::abs(cand.y - start.y) <= geo_.cell &&
                          std::abs(cand.theta - start.theta) <= step;
      const double cc = inside ? cost(cand) : 1e300;
      if (cc < best_cost) {
        best = cand, best_cost = cc, lambda *= 0.3, improved = true;
      } else {
        lambda *= 10;
      }
    }
    if (!improved) break;
  }
  return best;
}

GridMatcher::Peak GridMatcher::search(const std::vector<Rotated>& rots, const Exclusion* ex, int64_t& evals) const {
  const int w = window_, block = 1 << levels_;
  // Best so far and its lattice position; ties go to the first in (rotation, tx, ty) order.
  Peak best{-1, 0, 0, 0};
  auto before = [](int j1, int x1, int y1, int j2, int x2, int y2) {
    return j1 != j2 ? j1 < j2 : x1 != x2 ? x1 < x2 : y1 < y2;
  };
  // Lattice block (rotation j, translations [kx, kx + size) x [ky, ky + size)) inside the exclusion.
  auto excluded = [&](int j, int kx, int ky, int size) {
    return ex && std::abs(j - ex->j) <= ex->steps && kx >= ex->kx - ex->cells && kx + size - 1 <= ex->kx + ex->cells &&
           ky >= ex->ky - ex->cells && ky + size - 1 <= ex->ky + ex->cells;
  };
  auto offer = [&](int64_t s, int j, int kx, int ky) {
    if (excluded(j, kx, ky, 1)) return;
    if (s > best.score || (s == best.score && before(j, kx, ky, best.j, best.kx, best.ky))) best = {s, j, kx, ky};
  };
  evals = 0;
  if (params_.brute_force) {
    for (const Rotated& r : rots)
      for (int kx = -w; kx <= w; ++kx)
        for (int ky = -w; ky <= w; ++ky) offer(score(r, 0, kx, ky), r.index, kx, ky);
    evals = int64_t(rots.size()) * (2 * w + 1) * (2 * w + 1);
    return best;
  }
  struct Cand {
    int64_t bound;
    int rot;  // index into rots
    int kx, ky;
  };
  auto order = [&](const Cand& a, const Cand& b) {
    if (a.bound != b.bound) return a.bound > b.bound;
    return before(rots[size_t(a.rot)].index, a.kx, a.ky, rots[size_t(b.rot)].index, b.kx, b.ky);
  };
  // Cannot contain anything better than the best (a block's first lattice point is its smallest).
  auto hopeless = [&](const Cand& c) {
    return c.bound < best.score ||
           (c.bound == best.score && !before(rots[size_t(c.rot)].index, c.kx, c.ky, best.j, best.kx, best.ky));
  };
  std::vector<Cand> top;
  top.reserve(rots.size() * size_t((2 * w) / block + 1) * size_t((2 * w) / block + 1));
  for (int ri = 0; ri < int(rots.size()); ++ri)
    for (int kx = -w; kx <= w; kx += block)
      for (int ky = -w; ky <= w; ky += block) {
        if (excluded(rots[size_t(ri)].index, kx, ky, block)) continue;
        top.push_back({score(rots[size_t(ri)], levels_, kx, ky), ri, kx, ky});
        ++evals;
      }
  std::sort(top.begin(), top.end(), order);
  // Depth first, best bound first.
  auto descend = [&](auto&& self, const Cand& c, int level) -> void {
    const Rotated& r = rots[size_t(c.rot)];
    if (level == 0) {
      offer(c.bound, r.index, c.kx, c.ky);
      return;
    }
    Cand kids[4];
    int n = 0;
    const int half = 1 << (level - 1);
    for (int dx : {0, half})
      for (int dy : {0, half}) {
        const int kx = c.kx + dx, ky = c.ky + dy;
        if (kx > w || ky > w || excluded(r.index, kx, ky, half)) continue;
        kids[n++] = {score(r, level - 1, kx, ky), c.rot, kx, ky};
        ++evals;
      }
    for (int i = 1; i < n; ++i)  // insertion sort of at most four
      for (int k = i; k > 0 && order(kids[k], kids[k - 1]); --k) std::swap(kids[k], kids[k - 1]);
    for (int i = 0; i < n; ++i) {
      if (hopeless(kids[i])) break;
      self(self, kids[i], level - 1);
    }
  };
  for (const Cand& c : top) {
    if (hopeless(c)) break;
    descend(descend, c, levels_);
  }
  return best;
}

Expected<GridMatch> GridMatcher::match(const OccupancyGrid& current) const {
  return match(current, Pose2{});
}

Expected<GridMatch> GridMatcher::match(const OccupancyGrid& current, const Pose2& prior) const {
  std::vector<Eigen::Vector2d> pts = current.occupied_points();
  if (pts.empty()) return fail("grid match: the current grid has no occupied cells");
  const double cell = geo_.cell;
  double d_max = cell;
  for (const auto& p : pts) d_max = std::max(d_max, p.norm());
  // From here on the points are in the predicted goal frame; the search finds the correction.
  const bool has_prior = prior.x != 0.0 || prior.y != 0.0 || prior.theta != 0.0;
  if (has_prior)
    for (auto& p : pts) p = prior * p;
  const double step = params_.rotation_step_deg > 0 ? deg2rad(params_.rotation_step_deg)
                                                    : std::acos(1.0 - cell * cell / (2.0 * d_max * d_max));
  const int rot_half = int(std::floor(deg2rad(params_.max_rotation_deg) / step + 1e-9));
  const int w = window_, block = 1 << levels_;
  const double norm = double(pts.size()) * kGridScoreScale;

  // Rotate once per rotation; translations are integer offsets into the tables.
  std::vector<Rotated> rots(size_t(2 * rot_half + 1));
  for (int j = -rot_half; j <= rot_half; ++j) {
    Rotated& r = rots[size_t(j + rot_half)];
    r.index = j;
    r.offsets.reserve(pts.size());
    const double c = std::cos(j * step), s = std::sin(j * step);
    for (const auto& p : pts) {
      const int bx = int(std::floor((c * p.x() - s * p.y() - geo_.x0) / cell));
      const int by = int(std::floor((s * p.x() + c * p.y() - geo_.y0) / cell));
      // Active when some translation in the window can bring it onto the goal grid; then every
      // lookup b + k + block offset stays inside the padded table.
      if (bx >= -w - block && bx < geo_.nx + w && by >= -w - block && by < geo_.ny + w)
        r.offsets.push_back(int32_t((by + pad_) * stride_ + (bx + pad_)));
      else
        ++r.inactive;
    }
  }

  GridMatch m;
  m.points = int(pts.size());
  m.rotation_step = step;
  const int64_t side = 2 * w + 1;
  m.brute_force_evaluations = int64_t(rots.size()) * side * side;
  const Peak p1 = search(rots, nullptr, m.evaluations);
  const int best_j = p1.j, best_kx = p1.kx, best_ky = p1.ky;
  const int64_t best = p1.score;
  m.rotation_index = best_j, m.tx_cells = best_kx, m.ty_cells = best_ky;
  m.raw_score = best;
  m.score = double(best) / norm;
  const Pose2 correction{best_kx * cell, best_ky * cell, best_j * step};
  m.discrete = correction * prior;

  // Below the lattice: Gauss-Newton on the bilinearly interpolated table (as Cartographer refines its
  // correlative match), kept within one lattice step of the optimum.
  m.current_in_goal = refine(pts, correction, step) * prior;
  m.goal_in_current = m.current_in_goal.inverse();

  // Local posterior around the optimum: covariance of goal_in_current.
  double wsum = 0;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d second = Eigen::Matrix3d::Zero();
  for (int dj = -2; dj <= 2; ++dj) {
    const int j = best_j + dj;
    if (j < -rot_half || j > rot_half) continue;
    for (int dx = -3; dx <= 3; ++dx)
      for (int dy = -3; dy <= 3; ++dy) {
        const int kx = best_kx + dx, ky = best_ky + dy;
        if (kx < -w || kx > w || ky < -w || ky > w) continue;
        const double sc = double(score(rots[size_t(j + rot_half)], 0, kx, ky)) / norm;
        const double wt = std::exp((sc - m.score) / params_.posterior_temperature);
        const Pose2 g = (Pose2{kx * cell, ky * cell, j * step} * prior).inverse();
        const Eigen::Vector3d v(g.x, g.y, g.theta);
        wsum += wt, mean += wt * v, second += wt * v * v.transpose();
      }
  }
  mean /= wsum;
  m.covariance = second / wsum - mean * mean.transpose();

  // Peak against its best rival outside the neighbourhood: a second exact search that ignores lattice
  // points within kRivalCells cells and kRivalSteps rotation steps of the optimum.
  const int rival_cells = params_.rival_radius_m > 0 ? std::max(1, int(std::lround(params_.rival_radius_m / cell))) : kRivalCells;
  const int rival_steps =
      params_.rival_rotation_deg > 0 ? std::max(1, int(std::lround(deg2rad(params_.rival_rotation_deg) / step))) : kRivalSteps;
  const Exclusion ex{best_j, best_kx, best_ky, rival_steps, rival_cells};
  const Peak p2 = search(rots, &ex, m.rival_evaluations);
  const double null_score = params_.unknown_score;
  m.rival_score = p2.score >= 0 ? double(p2.score) / norm : null_score;
  m.confidence = m.score > null_score ? std::clamp((m.score - m.rival_score) / (m.score - null_score), 0.0, 1.0) : 0.0;

  // Overlap: points landing in goal-seen cells at the optimum.
  int inside = 0;
  const double c = std::cos(best_j * step), s = std::sin(best_j * step);
  for (const auto& p : pts) {
    const int ix = geo_.ix_of(c * p.x() - s * p.y() + best_kx * cell);
    const int iy = geo_.iy_of(s * p.x() + c * p.y() + best_ky * cell);
    if (geo_.contains(ix, iy) && goal_seen_(ix, iy)) ++inside;
  }
  m.overlap = double(inside) / double(pts.size());
  return m;
}

}  // namespace mrnav::match
