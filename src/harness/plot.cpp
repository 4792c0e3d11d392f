// Floor plans of missions (mission.hpp): OpenCV drawing, written through core io (atomic PNG).
#include <algorithm>
#include <cmath>

#include <fmt/core.h>
#include <opencv2/imgproc.hpp>

#include "mrnav/core/io.hpp"
#include "mrnav/harness/mission.hpp"
#include "mrnav/sim/scene.hpp"

namespace mrnav::harness {

namespace {

// World (x forward, y left) to picture: x to the right, y up, so the plan reads like a map.
struct Plan {
  double x0, y1, scale;  // world x of the left edge, world y of the top edge, pixels per metre
  int margin = 40;
  cv::Mat img;

  explicit Plan(const sim::Scenario& s, double px_per_m = 70.0) : x0(s.room.x_min), y1(s.room.y_max), scale(px_per_m) {
    const int w = int(std::ceil((s.room.x_max - s.room.x_min) * scale)) + 2 * margin;
    const int h = int(std::ceil((s.room.y_max - s.room.y_min) * scale)) + 2 * margin + 30;
    // (30 px more at the top for the title lines)
    img = cv::Mat(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
  }
  cv::Point2d px(double x, double y) const { return {margin + (x - x0) * scale, margin + 30 + (y1 - y) * scale}; }
  cv::Point pt(double x, double y) const {
    const auto p = px(x, y);
    return {int(std::lround(p.x)), int(std::lround(p.y))};
  }

  void floor_plan(const sim::Scenario& s) {
    const sim::Scene scene(s);
    cv::rectangle(img, pt(s.room.x_min, s.room.y_max), pt(s.room.x_max, s.room.y_min), cv::Scalar(40, 40, 40), 3);
    // One-metre grid for scale.
    for (double x = std::ceil(s.room.x_min); x <= s.room.x_max; x += 1.0)
      cv::line(img, pt(x, s.room.y_min), pt(x, s.room.y_max), cv::Scalar(235, 235, 235), 1);
    for (double y = std::ceil(s.room.y_min); y <= s.room.y_max; y += 1.0)
      cv::line(img, pt(s.room.x_min, y), pt(s.room.x_max, y), cv::Scalar(235, 235, 235), 1);
    for (const auto& o : scene.obstacles()) {
      const double c = std::cos(o.yaw), sn = std::sin(o.yaw);
      std::vector<cv::Point> poly;
      for (auto [a, b] : {std::pair{-1, -1}, {1, -1}, {1, 1}, {-1, 1}}) {
        const double lx = a * o.half_x, ly = b * o.half_y;
        poly.push_back(pt(o.centre.x() + c * lx - sn * ly, o.centre.y() + sn * lx + c * ly));
      }
      cv::fillConvexPoly(img, poly, cv::Scalar(170, 170, 170));
      cv::polylines(img, poly, true, cv::Scalar(80, 80, 80), 1, cv::LINE_AA);
      cv::putText(img, o.name, poly[2] + cv::Point(2, -2), cv::FONT_HERSHEY_SIMPLEX, 0.35, cv::Scalar(90, 90, 90), 1,
                  cv::LINE_AA);
    }
  }

  void pose(const Pose2& p, const cv::Scalar& colour, double length_m = 0.35, int thickness = 2) {
    cv::circle(img, pt(p.x, p.y), 5, colour, thickness, cv::LINE_AA);
    cv::arrowedLine(img, pt(p.x, p.y), pt(p.x + length_m * std::cos(p.theta), p.y + length_m * std::sin(p.theta)),
                    colour, thickness, cv::LINE_AA, 0, 0.3);
  }

  void path(const MissionResult& r, const cv::Scalar& colour, int thickness = 2) {
    std::vector<cv::Point> pts;
    pts.push_back(pt(r.start.x, r.start.y));
    for (const auto& s : r.path) pts.push_back(pt(s.truth.x, s.truth.y));
    pts.push_back(pt(r.final_pose.x, r.final_pose.y));
    cv::polylines(img, pts, false, colour, thickness, cv::LINE_AA);
  }

  void title(const std::string& text, const std::string& legend) {
    cv::putText(img, text, {margin, 22}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    cv::putText(img, legend, {margin, 44}, cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(90, 90, 90), 1, cv::LINE_AA);
  }

  void save(const std::filesystem::path& png) {
    cv::Mat rgb;
    cv::cvtColor(img, rgb, cv::COLOR_BGR2RGB);
    io::write_png_rgb(png, rgb.cols, rgb.rows, rgb.data);
  }
};

// BGR colours.
const cv::Scalar kStart(40, 160, 40), kGoal(30, 30, 220), kPath(200, 110, 20), kFinal(0, 0, 0), kEstimate(0, 150, 255),
    kFailed(60, 60, 230);

}  // namespace

void plot_mission(const std::filesystem::path& png, const sim::Scenario& s, const MissionResult& r) {
  Plan plan(s);
  plan.floor_plan(s);
  cv::circle(plan.img, plan.pt(r.goal.x, r.goal.y), int(std::lround(0.10 * plan.scale)), kGoal, 1, cv::LINE_AA);
  // Where the robot believed the goal was, every tenth frame.
  for (size_t i = 0; i < r.path.size(); i += 10)
    if (r.path[i].has_estimate) {
      const auto p = plan.pt(r.path[i].goal_estimate.x, r.path[i].goal_estimate.y);
      cv::drawMarker(plan.img, p, kEstimate, cv::MARKER_TILTED_CROSS, 7, 1, cv::LINE_AA);
    }
  plan.path(r, kPath);
  plan.pose(r.start, kStart);
  plan.pose(r.goal, kGoal);
  plan.pose(r.final_pose, kFinal, 0.3, 1);
  plan.title(fmt::format("{}: {} in {:.1f} s, error {:.3f} m, {:.1f} deg{}", r.pathway,
                         r.reached ? "goal reached" : "goal NOT reached", r.sim_time_s, r.position_error_m,
                         r.heading_error_deg, r.reached ? "" : ": " + r.stopped),
             "green: start, red: goal (10 cm circle), blue: path, black: end, orange: the robot's goal estimates; 1 m grid");
  plan.save(png);
}

void plot_sweep(const std::filesystem::path& png, const sim::Scenario& s, const std::vector<MissionResult>& runs) {
  Plan plan(s);
  plan.floor_plan(s);
  int reached = 0;
  for (const auto& r : runs) {
    reached += r.reached;
    plan.path(r, r.reached ? kPath : kFailed, 1);
    plan.pose(r.start, kStart, 0.25, 1);
    plan.pose(r.final_pose, r.reached ? kFinal : kFailed, 0.25, 1);
  }
  if (!runs.empty()) {
    cv::circle(plan.img, plan.pt(runs[0].goal.x, runs[0].goal.y), int(std::lround(0.10 * plan.scale)), kGoal, 1,
               cv::LINE_AA);
    plan.pose(runs[0].goal, kGoal);
  }
  plan.title(fmt::format("{} sweep: {} of {} reached", runs.empty() ? "" : runs[0].pathway, reached, runs.size()),
             "green: starts, blue: reached, red: failed (path and end), red arrow: goal; 1 m grid");
  plan.save(png);
}

}  // namespace mrnav::harness
