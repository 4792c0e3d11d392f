#pragma once
// The line pathway's matcher: Fast Line Finder lines of the current frame (grouped on the CPU from the
// GPU's per-pixel stage, the FlfExtension's LinePixels) against the goal's lines, to the goal's pose in the
// robot frame.
//
//  1. Goal lines in 3D (pathways/line_registration.hpp): lifted once at setup, at the depth the goal
//     recording saw at their ends (GoalLines::end_depths) or, without depth, on the floor through the
//     camera mount where both ends lie below the horizon (the ground plane "where the lines allow").
//  2. With a tracked goal (GoalTracker's prediction for the frame's capture time): EM registration in
//     pose space from the prediction (PMHT-style association of current lines to projected goal
//     lines, the pose as the unknown): cheap enough for every frame (`mrnav bench lines`).
//  3. Without one, or when tracking has failed on kLostFrames frames in a row (then on every
//     kLostFrames-th frame): the grid search over goal poses, then EM from its best maxima (costly).
//  Confidence: the fit's quality, min(1, coverage / 0.5) * min(1, matched / 8), times the search's
//  margin over its best rival when it comes from the search. Residual: the RMS distance in pixels of
//  the matched lines. Correspondences: the matched goal lines. Overlap: the coverage.
//  4. A goal with fewer than kMinLifted lines in 3D (drawn advice lines above the horizon, a goal
//     without a camera) falls back to the image similarity: structure mapping then PMHT
//     (match::match_lines) without a tracked goal, PMHT from the similarity the prediction implies
//     (match::image_similarity_from_pose at matcher.line_scene_depth_m) with one; the goal's position
//     from the similarity at that scene depth (valid within about a metre of the goal, where the scene
//     is nearly one depth), its heading the tracked one (or the line of sight).
//
// Contract: built at setup (make_line_matcher may throw InputError); match() is called from one thread
// per frame and never throws. It allocates only when the frame size changes.
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "mrnav/pipeline/config.hpp"
#include "mrnav/pipeline/cpu_stage.hpp"
#include "mrnav/match/flf.hpp"
#include "mrnav/match/lines.hpp"
#include "mrnav/nav/controller.hpp"
#include "mrnav/nav/goal.hpp"
#include "mrnav/pathways/line_registration.hpp"

namespace mrnav::pathways {

// The floor point a pixel sees (robot frame, metres): the ray through (u, v) meets z = 0. nullopt at or
// above the horizon and beyond max_range_m.
std::optional<Eigen::Vector2d> floor_point(double u, double v, const Intrinsics& k, const CameraMount& mount,
                                           double max_range_m);

// The registration parameters from the configuration (matcher.line_floor_range_m).
LineRegParams line_reg_params(const pipeline::DaemonConfig& config);

// The goal's lines in 3D as the line pathway uses them (the longest matcher.line_max_lines, lifted with
// the goal's camera, mount and end depths); empty when the goal has no camera to lift them with.
std::vector<Line3> goal_lines_3d(const pipeline::DaemonConfig& config, const nav::Goal& goal);

// Throws InputError when the goal has no lines.
std::unique_ptr<pipeline::Matcher> make_line_matcher(const pipeline::DaemonConfig& config, const nav::Goal& goal,
                                                   std::shared_ptr<nav::GoalTracker> tracker);

// The lines the pathway keeps from a processed frame: FLF grouping of its line pixels, the longest
// matcher.line_max_lines.
match::LineSet detect_goal_lines(const pipeline::DaemonConfig& config, const pipeline::GpuOutput& frame);
// The same into `lines` with a grouper that keeps its work arrays between calls (the profiler's frame
// loop): the `keep` longest, none without line pixels.
void group_lines(match::FlfGrouper& grouper, const pipeline::GpuOutput& frame, const match::FlfParams& params, int keep,
                 match::LineSet& lines);

}  // namespace mrnav::pathways
