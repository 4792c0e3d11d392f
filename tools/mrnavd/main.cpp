// mrnavd: the navigation daemon. Config file in, robot moves (see include/mrnav/daemon/daemon.hpp and the
// README section "mrnavd on a robot").
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <string>

#include <CLI/CLI.hpp>
#include <fmt/core.h>

#include "mrnav/core/error.hpp"
#include "mrnav/core/log.hpp"
#include "mrnav/pipeline/config.hpp"
#include "mrnav/daemon/daemon.hpp"
#include "mrnav/pathways/pathways.hpp"

int main(int argc, char** argv) {
  using namespace mrnav;
  // Before anything starts a thread (the Vulkan driver does): signals are taken by the main loop.
  daemon::block_signals();

  CLI::App app{"mrnavd: primate-inspired navigation daemon (optic flow and mental rotation) for a Pioneer 3"};
  std::string config_path = MRNAVD_DEFAULT_CONFIG;
  std::string check_path;
  pipeline::Overrides o;
  std::string serial, source, goal, level, record_goal, state_dir;
  bool confirm_motors = false, config_reference = false;
  int baud = 0;
  app.add_option("--config", config_path, "Configuration file")->capture_default_str();
  app.add_option("--check-config", check_path, "Validate FILE (with the overrides given) and exit: 0 valid, 2 not");
  app.add_option("--serial", serial, "Robot serial device (tty, pty) or tcp:HOST:PORT; overrides robot.port");
  app.add_option("--baud", baud, "Serial baud: 9600, 19200, 38400, 57600 or 115200; overrides robot.baud");
  app.add_option("--source", source, "v4l2:/dev/videoN, kinect:N, dir:PATH or sim:SCENARIO; overrides source.uri");
  app.add_option("--goal", goal, "Goal file; overrides goal.file (without a goal the robot stands still)");
  app.add_option("--record-goal", record_goal,
                 "Record the goal of every pathway at the robot's pose from the source (the robot is not moved) "
                 "into FILE (goal.json and files beside it), and exit");
  app.add_option("--state-dir", state_dir,
                 "Directory of the motors marker; overrides robot.state_dir (default $STATE_DIRECTORY)");
  app.add_flag("--confirm-motors", confirm_motors,
               "After an unclean exit: remove the motors marker so that the next start enables the motors, and exit "
               "(SIGUSR2 confirms them in a running mrnavd)");
  app.add_option("--log-level", level, "trace, debug, info, warn, error or off; overrides log.level");
  app.add_flag("--config-reference", config_reference,
               "Print every configuration key with its default, unit, range and meaning (markdown) and exit");
  app.set_version_flag("--version", MRNAV_VERSION_STRING);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return kExitUsage;
  }
  if (config_reference) {
    std::fputs(pipeline::config_reference().c_str(), stdout);
    return kExitOk;
  }
  if (!serial.empty() || app.count("--serial")) o.serial = serial;
  if (app.count("--baud")) o.baud = baud;
  if (app.count("--source")) o.source = source;
  if (app.count("--goal")) o.goal = goal;
  if (app.count("--log-level")) o.log_level = level;
  if (app.count("--state-dir")) o.state_dir = state_dir;

  try {
    log::init(o.log_level.value_or("info"));
    if (!check_path.empty()) {
      auto config = pipeline::load_config(check_path);
      pipeline::apply_overrides(config, o);
      std::printf("%s: ok\n", check_path.c_str());
      return kExitOk;
    }
    auto config = pipeline::load_config(config_path);
    pipeline::apply_overrides(config, o);
    log::set_level(config.log.level);
    MonotonicClock clock;
    if (confirm_motors) {
      const auto dir = pipeline::state_dir(config);
      if (dir.empty()) throw InputError("--confirm-motors: no state directory (robot.state_dir, --state-dir or $STATE_DIRECTORY)");
      const auto marker = pipeline::motors_marker(dir);
      std::error_code ec;
      if (!std::filesystem::remove(marker, ec)) {
        if (ec) throw Error(fmt::format("--confirm-motors: cannot remove {}: {}", marker.string(), ec.message()));
        std::printf("mrnavd: %s: no marker, nothing to confirm\n", marker.string().c_str());
      } else {
        std::printf("mrnavd: motors confirmed (%s removed); the next start enables them\n", marker.string().c_str());
      }
      return kExitOk;
    }
    if (!record_goal.empty()) {
      const nav::Goal g = pathways::record_goal(config, clock);
      nav::save_goal(record_goal, g);
      std::printf("mrnavd: goal recorded in %s: %s\n", record_goal.c_str(), g.pathways().c_str());
      return kExitOk;
    }
    // --goal FILE drives with pipeline.pathway's matcher and controller; without, the robot stands still.
    pipeline::Pathway pathway = config.goal.file.empty() ? pipeline::Pathway{} : pathways::pathway_for_goal(config);
    daemon::Daemon d(std::move(config), clock, std::move(pathway));
    return d.run();
  } catch (const Error& e) {
    std::fprintf(stderr, "mrnavd: %s\n", e.what());
    return e.exit_status();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "mrnavd: %s\n", e.what());
    return kExitFailed;
  }
}
