#include "mrnav/pathways/line_pathway.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include "mrnav/core/error.hpp"
#include "mrnav/match/flf.hpp"
#include "mrnav/match/pmht.hpp"
#include "mrnav/match/sme.hpp"
#include "mrnav/pathways/pathways.hpp"
#include "mrnav/pipeline/pictured.hpp"

namespace mrnav::pathways {

using nav::EndDepths;
using nav::Goal;
using nav::GoalTracker;

std::optional<Eigen::Vector2d> floor_point(double u, double v, const Intrinsics& k, const CameraMount& mount,
                                           double max_range_m) {
  const Eigen::Vector3d d = robot_from_camera_rotation(mount.tilt) * k.ray(u, v);
  if (d.z() > -1e-6) return std::nullopt;  // at or above the horizon
  const double lambda = mount.height / -d.z();
  const Eigen::Vector2d p(mount.forward + lambda * d.x(), lambda * d.y());
  if (p.norm() > max_range_m) return std::nullopt;
  return p;
}

LineRegParams line_reg_params(const pipeline::DaemonConfig& config) {
  LineRegParams p;
  p.floor_range_m = config.matcher.line_floor_range_m;
  return p;
}

namespace {

void keep_longest(match::LineSet& lines, int n) {
  std::stable_sort(lines.begin(), lines.end(), [](const match::Line& a, const match::Line& b) { return a.length > b.length; });
  if (int(lines.size()) > n) lines.resize(size_t(n));
}

// The camera the goal's lines were seen with: the recorded one, else the configured camera at the line
// file's image size.
std::optional<Intrinsics> goal_camera(const pipeline::DaemonConfig& c, const Goal& goal) {
  if (goal.intrinsics) return goal.intrinsics;
  if (goal.lines && goal.lines->lines.width > 0 && goal.lines->lines.height > 0)
    return c.camera.intrinsics.scaled(goal.lines->lines.width, goal.lines->lines.height);
  return std::nullopt;
}

constexpr int kMinLifted = 6;   // fewer goal lines in 3D than this: the similarity fallback
// The registration reads every current line up to this many (the longest): far from the goal its lines
// are short and would not be among the longest line_max_lines of the current view.
constexpr int kMaxCurrentLines = 400;
constexpr int kLostFrames = 5;  // tracking failed on this many frames in a row: search again

// Quality of a registration in [0, 1]: enough of the visible goal lines explained, by enough lines.
double fit_quality(const LineRegFit& f) {
  return std::min(1.0, f.coverage / 0.5) * std::min(1.0, f.matched / 8.0);
}

class LineMatcher final : public pipeline::Matcher, public pipeline::Pictured {
 public:
  LineMatcher(const pipeline::DaemonConfig& c, const Goal& goal, std::shared_ptr<GoalTracker> tracker)
      : config_(c), flf_(flf_params(c)), reg_params_(line_reg_params(c)), goal_(goal.lines->lines.lines),
        goal_3d_(goal_lines_3d(c, goal)), tracker_(std::move(tracker)) {
    keep_longest(goal_, c.matcher.line_max_lines);
    sme_.assume_small_rotation = true;  // a ground robot's camera does not roll
    if (int(goal_3d_.size()) < kMinLifted)
      spdlog::info("lines: {} of the goal's {} lines in 3D (no depth, not on the floor): the image similarity "
                   "alone, valid within about a metre of the goal",
                   goal_3d_.size(), goal_.size());
  }
  const char* name() const override { return "lines (FLF, pose-space EM / SME-PMHT)"; }

  // The last frame's lines, the goal's, and what the matcher made of them: the line pairs of the image
  // similarity, or the pose-space registration's count (it keeps no pairs).
  void add_pictures(pipeline::PictureInputs& in) const override {
    in.lines = &current_;
    in.goal_lines = &goal_;
    in.correspondences = pairs_seen_;
    in.match_note = note_;
  }

  pipeline::MatchResult match(const pipeline::GpuOutput& f, const robot::RobotState& robot) override {
    tracker_->observe(robot);
    current_.clear();
    pairs_seen_.clear();
    note_.clear();
    const LinePixels* lp = f.output<LinePixels>();
    if (!lp || lp->label.empty()) return {};
    const int64_t t_lines = parts().begin();
    grouper_.run(lp->view(), flf_, current_);
    keep_longest(current_, kMaxCurrentLines);
    parts().end("lines", t_lines);
    if (current_.size() < 4) return {};
    const auto prediction = tracker_->goal_in_robot_at(f.stamp.t_ns);
    if (int(goal_3d_.size()) < kMinLifted) {
      if (int(current_.size()) > config_.matcher.line_max_lines) current_.resize(size_t(config_.matcher.line_max_lines));
      return match_similarity(f.intrinsics, prediction);
    }

    const Intrinsics& k = f.intrinsics;
    if (!reg_ || reg_->intrinsics().width != k.width || reg_->intrinsics().height != k.height || reg_->intrinsics().fx != k.fx)
      reg_.emplace(goal_3d_, k, config_.camera.mount, reg_params_);

    std::optional<LineRegFit> fit;
    double confidence = 0.0;
    if (prediction) {
      fit = reg_->register_from(current_, *prediction);
      if (fit) confidence = fit_quality(*fit);
      lost_ = confidence >= config_.matcher.min_confidence ? 0 : lost_ + 1;
    }
    if (!prediction || (lost_ >= kLostFrames && lost_ % kLostFrames == 0)) {
      if (auto s = reg_->search(current_); s && (!fit || s->confidence * fit_quality(*s) > confidence)) {
        fit = s;
        confidence = s->confidence * fit_quality(*s);
      }
    }
    if (!fit) return {};
    note_ = fmt::format("pose-space registration: {} of {} visible goal lines matched, coverage {:.2f}, RMS {:.1f} px",
                        fit->matched, fit->visible, fit->coverage, fit->rms_px);
    pipeline::MatchResult r;
    r.valid = true;
    r.goal_in_robot = fit->goal_in_robot;
    r.confidence = confidence;
    r.correspondences = fit->matched;
    r.overlap = fit->coverage;
    r.residual = fit->rms_px;
    return r;
  }

 private:
  // The image similarity alone (the goal has too few lines in 3D).
  pipeline::MatchResult match_similarity(const Intrinsics& k, const std::optional<Pose2>& prediction) {
    const CameraMount& mount = config_.camera.mount;
    const double depth = config_.matcher.line_scene_depth_m;
    const match::LineMatch m =
        prediction ? match::match_pmht(goal_, current_, match::image_similarity_from_pose(*prediction, k, mount, depth))
                   : match::match_lines(goal_, current_, sme_);
    for (const auto& c : m.correspondences)
      if (c.weight >= 0.5) pairs_seen_.push_back(c);  // for the pictures
    note_ = "image similarity (SME / PMHT)";
    const auto& s = m.goal_to_current;
    if (std::abs(rad2deg(s.theta)) > config_.matcher.line_max_rotation_deg || !(s.scale > 0.05 && s.scale < 5.0))
      return {};
    pipeline::MatchResult r;
    r.valid = true;
    r.confidence = m.confidence;
    r.correspondences = int(m.correspondences.size());
    r.residual = m.residual_px;
    // The goal camera's principal ray meets the scene at depth D at P; the current camera sees P at
    // bearing atan((u_p - cx) / fx) and depth D / s; the goal is D behind P along the goal's heading.
    const Eigen::Vector2d p_img = s(Eigen::Vector2d(k.cx, k.cy));
    const double z = depth / s.scale;
    const double x_cam = (p_img.x() - k.cx) / k.fx * z;
    const Eigen::Vector2d p_robot(mount.forward + z, -x_cam);
    // The goal's heading is not in a similarity: the tracked one, else the line of sight to P.
    const double heading = prediction ? prediction->theta : std::atan2(p_robot.y(), p_robot.x() - mount.forward);
    const Eigen::Vector2d dir(std::cos(heading), std::sin(heading));
    const Eigen::Vector2d goal_pos = p_robot - (depth + mount.forward) * dir;
    r.goal_in_robot = Pose2{goal_pos.x(), goal_pos.y(), heading};
    return r;
  }

  const pipeline::DaemonConfig config_;
  match::FlfParams flf_;
  match::SmeParams sme_;
  LineRegParams reg_params_;
  match::LineSet goal_;
  std::vector<Line3> goal_3d_;
  std::optional<LineRegistrar> reg_;  // for the frames' camera, made on the first frame
  std::shared_ptr<GoalTracker> tracker_;
  match::FlfGrouper grouper_;
  match::LineSet current_;
  int lost_ = 0;  // consecutive tracked frames without a confident fit
  std::vector<match::LineCorrespondence> pairs_seen_;  // the last similarity match's, for the pictures
  std::string note_;                                   // what the last match did, for the pictures
};

}  // namespace

std::vector<Line3> goal_lines_3d(const pipeline::DaemonConfig& config, const Goal& goal) {
  if (!goal.lines) return {};
  const auto k = goal_camera(config, goal);
  if (!k) return {};
  // The same selection as the matcher's (the longest), with each line's end depths kept beside it.
  const auto& all = goal.lines->lines.lines;
  const auto& depths = goal.lines->end_depths;
  std::vector<size_t> order(all.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return all[a].length > all[b].length; });
  if (int(order.size()) > config.matcher.line_max_lines) order.resize(size_t(config.matcher.line_max_lines));
  match::LineSet lines;
  std::vector<EndDepths> d;
  for (size_t i : order) {
    lines.push_back(all[i]);
    if (depths.size() == all.size()) d.push_back(depths[i]);
  }
  return lift_goal_lines(lines, d, *k, goal.mount.value_or(config.camera.mount), line_reg_params(config));
}

std::unique_ptr<pipeline::Matcher> make_line_matcher(const pipeline::DaemonConfig& config, const Goal& goal,
                                                   std::shared_ptr<GoalTracker> tracker) {
  if (!goal.lines || goal.lines->lines.lines.empty())
    throw InputError(fmt::format("goal {}: has no lines for the line pathway (it has: {})", goal.name(),
                                 goal.pathways()));
  return std::make_unique<LineMatcher>(config, goal, std::move(tracker));
}

match::LineSet detect_goal_lines(const pipeline::DaemonConfig& config, const pipeline::GpuOutput& frame) {
  match::FlfGrouper grouper;
  match::LineSet lines;
  group_lines(grouper, frame, flf_params(config), config.matcher.line_max_lines, lines);
  return lines;
}

void group_lines(match::FlfGrouper& grouper, const pipeline::GpuOutput& frame, const match::FlfParams& params, int keep,
                 match::LineSet& lines) {
  lines.clear();
  const LinePixels* lp = frame.output<LinePixels>();
  if (!lp || lp->label.empty()) return;
  grouper.run(lp->view(), params, lines);
  keep_longest(lines, keep);
}

}  // namespace mrnav::pathways
