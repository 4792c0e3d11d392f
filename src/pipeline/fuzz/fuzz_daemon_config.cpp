// libFuzzer: mrnavd's configuration loader (toml++ through mrnav::config, and the daemon's schema) on
// arbitrary text. Any input either loads or raises one InputError whose message is one line naming the
// source; nothing else may escape, and overrides are validated the same way.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "mrnav/core/error.hpp"
#include "mrnav/pipeline/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    auto c = mrnav::pipeline::parse_config(text, "fuzz.toml");
    // A config that loads has every value in range; the driver and motor options follow from it.
    const auto p = mrnav::pipeline::pioneer_options(c);
    const auto m = mrnav::pipeline::motor_options(c);
    if (p.bauds.empty() || m.pulse_ns <= 0 || m.pulse_ns > 500'000'000) __builtin_trap();
    mrnav::pipeline::Overrides o;
    o.source = std::string(text.substr(0, std::min<size_t>(text.size(), 40)));
    try {
      mrnav::pipeline::apply_overrides(c, o);
    } catch (const mrnav::InputError&) {
    }
  } catch (const mrnav::InputError& e) {
    const std::string_view what = e.what();
    if (what.find('\n') != std::string_view::npos || what.substr(0, 9) != "fuzz.toml") __builtin_trap();
  }
  return 0;
}
