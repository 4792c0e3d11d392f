#include "mrnav/robot/sonar.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>

#include "mrnav/core/geometry.hpp"

namespace mrnav::robot {

const Chassis& chassis_for_subclass(std::string_view subclass) {
  auto lower = [](char ch) { return static_cast<char>(std::tolower(static_cast<unsigned char>(ch))); };
  const bool at = subclass.size() >= 4 && lower(subclass[0]) == 'p' && subclass[1] == '3' &&
                  lower(subclass[2]) == 'a' && lower(subclass[3]) == 't';
  return at ? kP3at : kP3dx;
}

SonarClearance sonar_clearance(const SonarEchoes& echoes, const Chassis& chassis, int direction, double curvature,
                               double margin_m, int64_t now_ns, int64_t max_age_ns) {
  const double dir = direction >= 0 ? 1.0 : -1.0;
  const double edge = direction >= 0 ? chassis.front : chassis.rear;
  const double other = direction >= 0 ? chassis.rear : chassis.front;
  const double half = chassis.half_width + std::max(margin_m, 0.0);
  const bool arc = std::isfinite(curvature) && std::abs(curvature) > 0.02;  // radius under 50 m
  const double radius = arc ? 1.0 / curvature : 0.0;
  const double facing = std::cos(deg2rad(80.0));
  SonarClearance c;
  c.free_m = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < chassis.sonars.size(); ++i) {
    const SonarUnit& s = chassis.sonars[i];
    if (dir * std::cos(s.heading) < facing) continue;
    const SonarEcho& e = echoes[i];
    if (e.t_ns == 0 || now_ns - e.t_ns > max_age_ns) {
      c.stale = int(i);
      c.free_m = 0.0;
      c.nearest = -1;
      return c;
    }
    if (!(e.range_m < kSonarMaxRangeM)) continue;  // nothing echoed (or a NaN: no echo either)
    constexpr int kSteps = 10;                      // 2.5 degrees apart over the beam
    for (int k = -kSteps / 2; k <= kSteps / 2; ++k) {
      const double a = s.heading + kSonarHalfBeamRad * (2.0 * k / kSteps);
      const double x = s.x + std::max(e.range_m, 0.0) * std::cos(a), y = s.y + std::max(e.range_m, 0.0) * std::sin(a);
      const double fx = dir * x;  // along the way of travel
      double ahead;
      if (std::abs(y) <= chassis.half_width && fx >= -other && fx <= edge) {
        ahead = 0.0;  // inside the body's outline: touching
      } else if (!arc) {
        if (fx < edge || std::abs(y) > half) continue;  // beside or behind, or out of the corridor
        ahead = fx - edge;
      } else {
        // The path's centre of rotation on the left at distance r (mirrored so): the body sweeps the
        // band of radii from r - half to its outer front corner. A point in the band and ahead of the
        // centre's radial line is in the way at the centre's arc length to it less the edge; one
        // beside the body's front may be passed by its leading edge, but is taken as in the way.
        const double r = std::abs(radius), fy = radius > 0 ? y : -y;
        const double rho = std::hypot(fx, r - fy), turn = std::atan2(fx, r - fy);
        const double outer = std::hypot(r + half, edge);
        if (rho < r - half || rho > outer || turn < 0.0) continue;
        ahead = std::max(r * turn - edge, 0.0);
      }
      if (ahead < c.free_m) c.free_m = ahead, c.nearest = int(i);
    }
  }
  return c;
}

}  // namespace mrnav::robot
