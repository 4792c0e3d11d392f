// mrnav sim generate: one generated room (sim/generator.hpp) as a scenario file.
#include <memory>
#include <string>

#include <fmt/core.h>

#include "command.hpp"
#include "mrnav/core/error.hpp"
#include "mrnav/core/io.hpp"
#include "mrnav/sim/generator.hpp"

namespace mrnav::cli {
namespace {

struct GenerateArgs {
  uint64_t seed = 1;
  std::string style = "any", out;
};

Runner setup_generate(CLI::App& cmd) {
  auto a = std::make_shared<GenerateArgs>();
  cmd.add_option("--seed", a->seed, "Room seed (docs/rooms.md: 1-199 development, 1000-1099 held out)")->required();
  cmd.add_option("--style", a->style, "office, corridor, hall or any (one of the three, drawn from the seed)")
      ->capture_default_str();
  cmd.add_option("-o,--output", a->out, "Scenario file to write (default: standard output)");
  return [a] {
    const std::string text = sim::generate_room(a->seed, sim::room_style(a->style));
    if (a->out.empty()) fmt::print("{}", text);
    else io::write_file_atomic(a->out, text.data(), text.size());
    return kExitOk;
  };
}

Register reg_generate("sim", "generate", "Write a generated room (a scenario file) from its seed; docs/rooms.md",
                      setup_generate);

}  // namespace
}  // namespace mrnav::cli
