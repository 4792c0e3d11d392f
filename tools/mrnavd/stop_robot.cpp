// mrnavd-stop-robot: systemd's ExecStopPost= helper (config/mrnavd.service). After mrnavd ended without a
// clean stop (SIGKILL, the watchdog's abort, an OOM kill, a crash: $SERVICE_RESULT is not "success") a
// robot still open from it may be driving on its last setpoint: open the port again and send VEL 0,
// RVEL 0, STOP, CLOSE. A program of its own, linking only what it needs, so that it starts in a few
// milliseconds rather than mrnavd's hundreds (its GPU and camera libraries): the stop must reach the robot
// within 500 ms (tests/daemon/test_mrnavd.cpp, StopRobotHelperStopsARobotLeftDriving).
//
//   mrnavd-stop-robot [--config FILE] [--serial PORT]   exit 0 sent (or nothing to do), 1 failed, 2 bad usage
//
// It reads robot.port and robot.baud only (mrnavd checked the whole file when it started).
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

#include "mrnav/core/config.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/time.hpp"
#include "mrnav/robot/arcos_client.hpp"
#include "mrnav/robot/stream.hpp"

int main(int argc, char** argv) {
  using namespace mrnav;
  std::string config_path = MRNAVD_DEFAULT_CONFIG;
  std::string serial;
  for (int i = 1; i < argc; ++i) {
    const std::string_view a = argv[i];
    if (i + 1 < argc && a == "--config") config_path = argv[++i];
    else if (i + 1 < argc && a == "--serial") serial = argv[++i];
    else {
      std::fprintf(stderr, "usage: mrnavd-stop-robot [--config FILE] [--serial PORT]\n");
      return kExitUsage;
    }
  }
  if (const char* result = std::getenv("SERVICE_RESULT"); result && std::string_view(result) == "success") return kExitOk;
  try {
    const auto doc = config::Document::load(config_path);
    const config::Table t = doc.root().table("robot");
    // The defaults of config/mrnavd.toml's [robot] (DaemonConfig::Robot).
    const std::string port = serial.empty() ? t.string("port", "/dev/pioneer") : serial;
    const int baud = static_cast<int>(t.integer("baud", 9600, {1, 1e7}));
    MonotonicClock clock;
    robot::ArcosClient robot(robot::open_stream(port, baud), robot::ArcosClientOptions{});
    const bool ok = robot.shutdown(clock.now_ns());
    std::fprintf(stderr, "mrnavd-stop-robot: %s on %s\n", ok ? "VEL 0, RVEL 0, STOP, CLOSE sent" : "the stop sequence failed",
                 robot.stream().name().c_str());
    return ok ? kExitOk : kExitFailed;
  } catch (const Error& e) {
    std::fprintf(stderr, "mrnavd-stop-robot: %s\n", e.what());
    return e.exit_status();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "mrnavd-stop-robot: %s\n", e.what());
    return kExitFailed;
  }
}
