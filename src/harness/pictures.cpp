// Pictures of the pipeline's stages (pictures.hpp): OpenCV drawing in RGB order, written through core io.
#include "mrnav/harness/pictures.hpp"

#include <algorithm>
#include <cmath>
#include <regex>

#include <fmt/core.h>
#include <opencv2/imgproc.hpp>

#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/core/stats.hpp"
#include "mrnav/core/viz.hpp"

namespace mrnav::harness {

namespace fs = std::filesystem;

namespace {

constexpr int kMinWidth = 640;  // pictures narrower than this are enlarged by a whole factor
constexpr int kBand = 24;       // title band height, pixels
const cv::Scalar kText(235, 235, 235);
const cv::Scalar kBandColour(25, 25, 25);

int enlarge_factor(int width) { return std::max(1, (kMinWidth + width - 1) / std::max(width, 1)); }

cv::Mat from_rgb(const viz::Rgb& rgb) {
  cv::Mat m(rgb.height, rgb.width, CV_8UC3);
  std::copy(rgb.pixels.begin(), rgb.pixels.end(), m.data);
  return m;
}

cv::Mat from_grey(const ImageU8& grey, double gain = 1.0) {
  cv::Mat m(grey.height(), grey.width(), CV_8UC3);
  for (int y = 0; y < grey.height(); ++y)
    for (int x = 0; x < grey.width(); ++x) {
      const auto g = static_cast<uint8_t>(std::lround(gain * grey(x, y)));
      m.at<cv::Vec3b>(y, x) = {g, g, g};
    }
  return m;
}

cv::Mat enlarged(const cv::Mat& m, int factor) {
  if (factor <= 1) return m.clone();
  cv::Mat out;
  cv::resize(m, out, cv::Size(m.cols * factor, m.rows * factor), 0, 0, cv::INTER_NEAREST);
  return out;
}

void text(cv::Mat& m, const std::string& s, cv::Point at, double size = 0.45, const cv::Scalar& colour = kText) {
  cv::putText(m, s, at, cv::FONT_HERSHEY_SIMPLEX, size, colour, 1, cv::LINE_AA);
}

// `s` broken at spaces into lines no wider than `width` pixels in the title font.
std::vector<std::string> wrapped(const std::string& s, int width) {
  std::vector<std::string> out;
  std::string line;
  size_t i = 0;
  while (i < s.size()) {
    const size_t j = std::min(s.find(' ', i), s.size());
    const std::string word = s.substr(i, j - i);
    const std::string longer = line.empty() ? word : line + " " + word;
    int base = 0;
    if (!line.empty() && cv::getTextSize(longer, cv::FONT_HERSHEY_SIMPLEX, 0.45, 1, &base).width > width) {
      out.push_back(line);
      line = word;
    } else {
      line = longer;
    }
    i = j + 1;
  }
  if (!line.empty() || out.empty()) out.push_back(line);
  return out;
}

// The picture with a title band above it (and more lines below the title when given), each line wrapped
// to the picture's width.
cv::Mat titled(const cv::Mat& body, const std::vector<std::string>& lines) {
  const int width = std::max(body.cols, kMinWidth);
  std::vector<std::string> rows;
  for (const auto& l : lines)
    for (auto& r : wrapped(l, width - 12)) rows.push_back(std::move(r));
  const int band = kBand * int(std::max<size_t>(1, rows.size()));
  cv::Mat out(body.rows + band, width, CV_8UC3, kBandColour);
  body.copyTo(out(cv::Rect(0, band, body.cols, body.rows)));
  for (size_t i = 0; i < rows.size(); ++i) text(out, rows[i], {6, int(i) * kBand + 17});
  return out;
}

std::string with_caption(const std::string& title, const std::string& caption) {
  return caption.empty() ? title : fmt::format("{} ({})", title, caption);
}

fs::path picture_path(const fs::path& dir, int64_t frame, const char* what) {
  return dir / fmt::format("{:05d}-{}.png", frame, what);
}

void save(const fs::path& path, const cv::Mat& rgb) {
  io::write_png_rgb(path, rgb.cols, rgb.rows, rgb.ptr<uint8_t>());
}

// The magnitude shown at full saturation: the 99th percentile of the known magnitudes (so that a few
// wild vectors do not wash the picture out); 1 px when there is nothing.
float flow_scale(const FlowField& f) {
  std::vector<double> m;
  m.reserve(f.u.size());
  for (size_t i = 0; i < f.u.size(); ++i) {
    if (flow_known(f.u[i], f.v[i])) m.push_back(std::hypot(double(f.u[i]), double(f.v[i])));
  }
  if (m.empty()) return 1.0f;
  return std::max(0.05f, float(stats::percentile(m, 99)));
}

// The colour wheel key: a disc of radius r whose colour is the flow (dx, dy) at full saturation r.
cv::Mat wheel_key(int r) {
  FlowField disc;
  disc.u = ImageF(2 * r + 1, 2 * r + 1, 0.0f);
  disc.v = ImageF(2 * r + 1, 2 * r + 1, 0.0f);
  for (int y = 0; y <= 2 * r; ++y)
    for (int x = 0; x <= 2 * r; ++x) {
      const bool inside = (x - r) * (x - r) + (y - r) * (y - r) <= r * r;
      disc.u(x, y) = inside ? float(x - r) : std::numeric_limits<float>::quiet_NaN();
      disc.v(x, y) = inside ? float(y - r) : std::numeric_limits<float>::quiet_NaN();
    }
  cv::Mat key = from_rgb(viz::flow_to_rgb(disc, float(r)));
  for (int y = 0; y <= 2 * r; ++y)
    for (int x = 0; x <= 2 * r; ++x)
      if ((x - r) * (x - r) + (y - r) * (y - r) > r * r) key.at<cv::Vec3b>(y, x) = {25, 25, 25};
  return key;
}

cv::Mat flow_picture(const FlowField& flow, float scale, const std::string& title) {
  const int f = enlarge_factor(flow.width());
  cv::Mat body = enlarged(from_rgb(viz::flow_to_rgb(flow, scale)), f);
  const cv::Mat key = wheel_key(28);
  const int x0 = body.cols - key.cols - 8, y0 = 8;
  if (x0 > 0 && y0 + key.rows < body.rows) {
    cv::rectangle(body, cv::Rect(x0 - 3, y0 - 3, key.cols + 6, key.rows + 6), cv::Scalar(25, 25, 25), cv::FILLED);
    key.copyTo(body(cv::Rect(x0, y0, key.cols, key.rows)));
  }
  size_t known = 0;
  for (size_t i = 0; i < flow.u.size(); ++i) known += flow_known(flow.u[i], flow.v[i]);
  return titled(body, {title, fmt::format("hue = direction (key: top right), full saturation = {:.2f} px/frame; "
                                          "{:.0f}% of pixels known",
                                          scale, 100.0 * double(known) / double(std::max<size_t>(1, flow.u.size())))});
}

cv::Mat inverse_depth_picture(const ImageF& rho_in, const std::string& title) {
  ImageF rho = rho_in;
  std::vector<double> known;
  for (size_t i = 0; i < rho.size(); ++i) {
    if (std::isfinite(rho[i]) && rho[i] > 0) known.push_back(rho[i]);
    else rho[i] = std::numeric_limits<float>::quiet_NaN();
  }
  const float hi = known.empty() ? 1.0f : std::max(1e-3f, float(stats::percentile(known, 99)));
  const int f = enlarge_factor(rho.width());
  cv::Mat img = enlarged(from_rgb(viz::scalar_to_rgb(rho, 0.0f, hi)), f);
  // Colour bar under the image: inverse depth 0 (far) to hi (near), labelled in metres.
  const int bar_h = 14, label_h = 20;
  cv::Mat body(img.rows + bar_h + label_h + 6, img.cols, CV_8UC3, kBandColour);
  img.copyTo(body(cv::Rect(0, 0, img.cols, img.rows)));
  ImageF ramp(img.cols, 1);
  for (int x = 0; x < img.cols; ++x) ramp(x, 0) = hi * float(x) / float(std::max(1, img.cols - 1));
  cv::Mat bar = from_rgb(viz::scalar_to_rgb(ramp, 0.0f, hi));
  cv::resize(bar, bar, cv::Size(img.cols, bar_h), 0, 0, cv::INTER_NEAREST);
  bar.copyTo(body(cv::Rect(0, img.rows + 3, img.cols, bar_h)));
  for (int k = 0; k <= 4; ++k) {
    const double r = hi * k / 4.0;
    const int x = std::clamp(int(std::lround((img.cols - 1) * k / 4.0)), 0, img.cols - 1);
    const std::string label = k == 0 ? "far" : fmt::format("{:.2g} m", 1.0 / r);
    const int w = int(label.size()) * 8;
    text(body, label, {std::clamp(x - w / 2, 2, img.cols - w - 2), img.rows + bar_h + label_h}, 0.42);
  }
  return titled(body, {title, fmt::format("inverse depth 0 to {:.3g} 1/m (labels: depth); black: unknown; {:.0f}% known",
                                          hi, 100.0 * double(known.size()) / double(std::max<size_t>(1, rho.size())))});
}

// Robot-frame metres to picture pixels: forward (x) up, left (y) to the left.
struct GridView {
  match::GridGeometry geo;
  int s;  // pixels per cell
  cv::Point2d px(double x, double y) const {
    return {(geo.y0 + geo.ny * geo.cell - y) / geo.cell * s, (geo.x0 + geo.nx * geo.cell - x) / geo.cell * s};
  }
  cv::Point pt(double x, double y) const {
    const auto p = px(x, y);
    return {int(std::lround(p.x)), int(std::lround(p.y))};
  }
};

void draw_pose(cv::Mat& m, const GridView& v, const Pose2& p, const cv::Scalar& colour, double length_m) {
  cv::circle(m, v.pt(p.x, p.y), 4, colour, 2, cv::LINE_AA);
  cv::arrowedLine(m, v.pt(p.x, p.y), v.pt(p.x + length_m * std::cos(p.theta), p.y + length_m * std::sin(p.theta)),
                  colour, 2, cv::LINE_AA, 0, 0.3);
}

cv::Mat grid_picture(const PictureInputs& in, const std::string& title) {
  const match::OccupancyGrid& g = *in.grid;
  const auto& geo = g.geo;
  const int s = std::clamp(800 / std::max(geo.nx, geo.ny), 1, 8);
  const GridView v{geo, s};
  cv::Mat m(geo.nx * s, geo.ny * s, CV_8UC3, cv::Scalar(30, 30, 30));
  // The goal's occupied cells in this grid, through T_robot_goal.
  ImageU8 goal_mask(geo.nx, geo.ny, 0);
  int goal_cells = 0;
  if (in.goal_grid && in.goal_in_robot) {
    for (const Eigen::Vector2d& p : in.goal_grid->occupied_points()) {
      const Eigen::Vector2d q = *in.goal_in_robot * p;
      const int ix = geo.ix_of(q.x()), iy = geo.iy_of(q.y());
      if (geo.contains(ix, iy) && !goal_mask(ix, iy)) goal_mask(ix, iy) = 1, ++goal_cells;
    }
  }
  // Unknown and seen free first, then the one-metre rings around the robot (for scale), then the
  // occupied cells over them.
  auto cell = [&](int ix, int iy, const cv::Scalar& c) {
    cv::rectangle(m, cv::Rect((geo.ny - 1 - iy) * s, (geo.nx - 1 - ix) * s, s, s), c, cv::FILLED);
  };
  for (int ix = 0; ix < geo.nx; ++ix)
    for (int iy = 0; iy < geo.ny; ++iy)
      if (g.seen(ix, iy)) cell(ix, iy, cv::Scalar(85, 85, 85));
  for (int r = 1; r <= int(geo.nx * geo.cell); ++r) {
    cv::circle(m, v.pt(0, 0), int(std::lround(r / geo.cell * s)), cv::Scalar(60, 60, 110), 1, cv::LINE_AA);
    const cv::Point at = v.pt(r, 0) + cv::Point(3, -3);
    if (at.y > 10) text(m, fmt::format("{} m", r), at, 0.38, cv::Scalar(120, 120, 190));
  }
  int both = 0;
  for (int ix = 0; ix < geo.nx; ++ix)
    for (int iy = 0; iy < geo.ny; ++iy) {
      const bool occ = g.occupied(ix, iy) != 0, goal = goal_mask(ix, iy) != 0;
      if (occ && goal) cell(ix, iy, cv::Scalar(255, 220, 0)), ++both;
      else if (occ) cell(ix, iy, cv::Scalar(250, 250, 250));
      else if (goal) cell(ix, iy, cv::Scalar(0, 190, 255));
    }
  draw_pose(m, v, Pose2{}, cv::Scalar(60, 220, 60), 0.4);
  if (in.goal_in_robot) draw_pose(m, v, *in.goal_in_robot, cv::Scalar(255, 60, 255), 0.4);
  std::string second = "white: occupied now; grey: seen free; dark: unknown; green: robot";
  std::string third;
  if (in.goal_grid && in.goal_in_robot) {
    const Pose2& p = *in.goal_in_robot;
    third = fmt::format("cyan: goal's occupied cells at the recovered goal pose (magenta: {:.2f} m, {:.2f} m, {:.1f} deg, "
                        "confidence {:.2f}); yellow: both ({} of {})",
                        p.x, p.y, rad2deg(p.theta), in.confidence, both, goal_cells);
  } else if (in.goal_grid) {
    third = "no match this frame: the goal's grid is not drawn";
  }
  std::vector<std::string> lines{title, second};
  if (!third.empty()) lines.push_back(third);
  return titled(m, lines);
}

cv::Scalar pair_colour(size_t i) {
  // Golden-angle hues at full saturation, as RGB.
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(double(int(i * 137.508) % 360) / 2.0, 255, 255)), rgb;
  cv::cvtColor(hsv, rgb, cv::COLOR_HSV2RGB);
  const auto c = rgb.at<cv::Vec3b>(0, 0);
  return cv::Scalar(c[0], c[1], c[2]);
}

void draw_segment(cv::Mat& m, const match::Line& l, int f, cv::Point offset, const cv::Scalar& colour, int thickness) {
  auto p = [&](double x, double y) { return cv::Point(int(std::lround(x * f)), int(std::lround(y * f))) + offset; };
  cv::line(m, p(l.x1, l.y1), p(l.x2, l.y2), colour, thickness, cv::LINE_AA);
}

cv::Mat lines_picture(const PictureInputs& in, const std::string& title) {
  const ImageU8& cur = *in.input;
  const bool with_goal = in.goal_lines != nullptr;
  // Two views side by side: each at least kMinWidth wide, so that the lines stay visible.
  const int f = enlarge_factor(cur.width());
  const cv::Mat right = enlarged(from_grey(cur, 0.55), f);
  cv::Mat left;
  if (with_goal) {
    if (in.goal_view && !in.goal_view->empty()) {
      left = enlarged(from_grey(*in.goal_view, 0.55), f);
    } else {
      left = cv::Mat(right.rows, right.cols, CV_8UC3, cv::Scalar(40, 40, 40));
    }
  }
  const int gap = with_goal ? 8 : 0;
  cv::Mat m(std::max(right.rows, left.rows), right.cols + left.cols + gap, CV_8UC3, kBandColour);
  if (with_goal) left.copyTo(m(cv::Rect(0, 0, left.cols, left.rows)));
  const cv::Point off_r(left.cols + gap, 0), off_l(0, 0);
  right.copyTo(m(cv::Rect(off_r.x, 0, right.cols, right.rows)));
  const cv::Scalar unmatched(235, 235, 235);
  std::vector<int> goal_pair(with_goal ? in.goal_lines->size() : 0, -1), cur_pair(in.lines ? in.lines->size() : 0, -1);
  int pairs = 0;
  for (size_t i = 0; i < in.correspondences.size(); ++i) {
    const auto& c = in.correspondences[i];
    if (c.goal < 0 || c.current < 0 || size_t(c.goal) >= goal_pair.size() || size_t(c.current) >= cur_pair.size()) continue;
    goal_pair[size_t(c.goal)] = int(i), cur_pair[size_t(c.current)] = int(i), ++pairs;
  }
  if (in.lines)
    for (size_t i = 0; i < in.lines->size(); ++i)
      draw_segment(m, (*in.lines)[i], f, off_r, cur_pair[i] >= 0 ? pair_colour(size_t(cur_pair[i])) : unmatched,
                   cur_pair[i] >= 0 ? 2 : 1);
  if (with_goal)
    for (size_t i = 0; i < in.goal_lines->size(); ++i)
      draw_segment(m, (*in.goal_lines)[i], f, off_l, goal_pair[i] >= 0 ? pair_colour(size_t(goal_pair[i])) : unmatched,
                   goal_pair[i] >= 0 ? 2 : 1);
  // Join the midpoints of corresponding lines across the two views.
  if (with_goal && in.lines)
    for (size_t i = 0; i < in.correspondences.size(); ++i) {
      const auto& c = in.correspondences[i];
      if (c.goal < 0 || c.current < 0 || size_t(c.goal) >= goal_pair.size() || size_t(c.current) >= cur_pair.size())
        continue;
      const match::Line& a = (*in.goal_lines)[size_t(c.goal)];
      const match::Line& b = (*in.lines)[size_t(c.current)];
      const cv::Point pa(int(std::lround(a.mid_x() * f)), int(std::lround(a.mid_y() * f)));
      const cv::Point pb(int(std::lround(b.mid_x() * f)) + off_r.x, int(std::lround(b.mid_y() * f)));
      cv::line(m, pa, pb, pair_colour(i), 1, cv::LINE_AA);
    }
  std::vector<std::string> lines{title};
  if (!in.match_note.empty()) lines.push_back(in.match_note);
  if (with_goal)
    lines.push_back(fmt::format("left: goal view, {} goal lines; right: this frame, {} lines; {} corresponding pairs in "
                                "one colour each, joined; white: unmatched",
                                in.goal_lines->size(), in.lines ? in.lines->size() : 0, pairs));
  else
    lines.push_back(fmt::format("{} lines (Fast Line Finder); no goal lines to match", in.lines ? in.lines->size() : 0));
  return titled(m, lines);
}

}  // namespace

std::vector<fs::path> write_pictures(const fs::path& dir, int64_t frame, const PictureInputs& in) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw Error(fmt::format("pictures: cannot create {}: {}", dir.string(), ec.message()));
  std::vector<fs::path> written;
  auto put = [&](const char* what, const cv::Mat& picture) {
    const fs::path p = picture_path(dir, frame, what);
    save(p, picture);
    written.push_back(p);
  };
  const std::string at = fmt::format("frame {}", frame);
  if (in.input && !in.input->empty()) {
    const int f = enlarge_factor(in.input->width());
    put("input", titled(enlarged(from_grey(*in.input), f),
                        {with_caption(fmt::format("{}: camera image {}x{}", at, in.input->width(), in.input->height()),
                                      in.caption)}));
  }
  const float scale = in.flow ? flow_scale(*in.flow) : in.translational_flow ? flow_scale(*in.translational_flow) : 1.0f;
  if (in.flow && !in.flow->u.empty())
    put("flow", flow_picture(*in.flow, scale, with_caption(fmt::format("{}: TV-L1 optic flow from the previous frame", at),
                                                           in.caption)));
  if (in.translational_flow && !in.translational_flow->u.empty())
    put("translational-flow",
        flow_picture(*in.translational_flow, scale,
                     with_caption(fmt::format("{}: translational flow (flow less rotation), scale of the flow", at),
                                  in.caption)));
  if (in.inverse_depth && !in.inverse_depth->empty())
    put("inverse-depth",
        inverse_depth_picture(*in.inverse_depth,
                              with_caption(fmt::format("{}: {} {}x{}", at, in.inverse_depth_what, in.inverse_depth->width(),
                                                       in.inverse_depth->height()),
                                           in.caption)));
  if (in.grid)
    put("grid", grid_picture(in, with_caption(fmt::format("{}: occupancy grid, robot frame (forward up), {:g} m cells", at,
                                                          in.grid->geo.cell),
                                              in.caption)));
  if (in.lines && in.input && !in.input->empty())
    put("lines", lines_picture(in, with_caption(fmt::format("{}: lines and their matches", at), in.caption)));
  return written;
}

bool DumpSelection::wants(int64_t frame) const {
  if (every > 0 && frame % every == 0) return true;
  return std::find(frames.begin(), frames.end(), frame) != frames.end();
}

DumpSelection parse_dump_frames(const std::string& text, const char* option) {
  DumpSelection d;
  std::smatch m;
  if (std::regex_match(text, m, std::regex(R"(\s*every:(\d{1,9})\s*)"))) {
    d.every = std::stoll(m[1]);
    if (d.every < 1) throw InputError(fmt::format("{} '{}': every:N needs N >= 1", option, text));
    return d;
  }
  if (!std::regex_match(text, std::regex(R"(\s*\d{1,9}(\s*,\s*\d{1,9})*\s*)")))
    throw InputError(fmt::format("{} '{}': expected frame numbers such as 0,10,20 or every:N", option, text));
  const std::regex num(R"(\d+)");
  for (auto it = std::sregex_iterator(text.begin(), text.end(), num); it != std::sregex_iterator(); ++it)
    d.frames.push_back(std::stoll(it->str()));
  return d;
}

}  // namespace mrnav::harness
