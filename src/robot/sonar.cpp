#include "mrnav/robot/sonar.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "mrnav/core/geometry.hpp"

namespace mrnav::robot {

namespace {

constexpr SonarUnit unit(double x_mm, double y_mm, double heading_deg) {
  return {x_mm * 1e-3, y_mm * 1e-3, heading_deg * kPi / 180.0};
}

constexpr Chassis kP3dx{"p3dx",
                        0.210,
                        0.301,
                        0.2125,
                        {unit(69, 136, 90), unit(114, 119, 50), unit(148, 78, 30), unit(166, 27, 10),
                         unit(166, -27, -10), unit(148, -78, -30), unit(114, -119, -50), unit(69, -136, -90),
                         unit(-157, -136, -90), unit(-203, -119, -130), unit(-237, -78, -150),
                         unit(-255, -27, -170), unit(-255, 27, 170), unit(-237, 78, 150), unit(-203, 119, 130),
                         unit(-157, 136, 90)}};

constexpr Chassis kP3at{"p3at",
                        0.313,
                        0.313,
                        0.2525,
                        {unit(147, 136, 90), unit(193, 119, 50), unit(227, 79, 30), unit(245, 27, 10),
                         unit(245, -27, -10), unit(227, -79, -30), unit(193, -119, -50), unit(147, -136, -90),
                         unit(-144, -136, -90), unit(-189, -119, -130), unit(-223, -79, -150),
                         unit(-241, -27, -170), unit(-241, 27, 170), unit(-223, 79, 150), unit(-189, 119, 130),
                         unit(-144, 136, 90)}};

}  // namespace

const Chassis& chassis_for_subclass(std::string_view subclass) {
  const bool at = subclass.size() >= 4 && (subclass[0] == 'p' || subclass[0] == 'P') && subclass[1] == '3' &&
                  (subclass[2] == 'a' || subclass[2] == 'A') && (subclass[3] == 't' || subclass[3] == 'T');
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
