// mrnav: the command-line tool. Each subcommand lives in its own cmd_*.cpp and registers itself.
#include <cstdio>
#include <cstdlib>
#include <map>

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include "command.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/log.hpp"

namespace mrnav::cli {
std::vector<Entry>& registry() {
  static std::vector<Entry> r;
  return r;
}
void print_json(const std::string& json_line) {
  std::fputs(json_line.c_str(), stdout);
  std::fputc('\n', stdout);
  std::fflush(stdout);
}
}  // namespace mrnav::cli

int main(int argc, char** argv) {
  using namespace mrnav;
  CLI::App app{"mrnav: primate-inspired robot navigation (optic flow and mental rotation) on Vulkan compute"};
  app.require_subcommand(1);
  app.set_help_all_flag("--help-all", "Show help for every subcommand");
  app.set_version_flag("--version", MRNAV_VERSION_STRING);
  std::string log_level = "info";
  std::string device;
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error or off")->capture_default_str();
  app.add_option("--device", device, "Vulkan device: part of its name or its index (also $MRNAV_DEVICE)");

  std::map<std::string, CLI::App*> groups;
  std::vector<std::pair<CLI::App*, cli::Runner>> runners;
  for (const auto& e : cli::registry()) {
    CLI::App* parent = &app;
    if (e.group) {
      auto& g = groups[e.group];
      if (!g) {
        g = app.add_subcommand(e.group, fmt::format("{} commands", e.group));
        g->require_subcommand(1);
      }
      parent = g;
    }
    CLI::App* cmd = parent->add_subcommand(e.name, e.help);
    runners.emplace_back(cmd, e.setup(*cmd));
  }

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return kExitUsage;
  }

  try {
    log::init(log_level);
    if (!device.empty()) ::setenv("MRNAV_DEVICE", device.c_str(), 1);
    for (auto& [cmd, run] : runners)
      if (cmd->parsed()) return run();
    return kExitUsage;
  } catch (const Error& e) {
    std::fprintf(stderr, "mrnav: %s\n", e.what());
    return e.exit_status();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "mrnav: %s\n", e.what());
    return kExitFailed;
  }
}
