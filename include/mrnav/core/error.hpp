#pragma once
// Errors. Two regimes (see STYLE): setup code throws one of these and main() prints one line and exits
// with the status below; the per-frame path returns Expected<T> (a Failure, below) and never throws.
#include <fmt/format.h>

#include <expected>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>

namespace mrnav {

// Exit statuses shared by every program (docs/architecture.md): 0 done, 1 the job ran but failed, 2 bad input or usage.
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailed = 1;
inline constexpr int kExitUsage = 2;

// A failure of the job itself (a device call failed, a file could not be written).
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
  virtual int exit_status() const noexcept { return kExitFailed; }
};

// Bad input or usage: a missing or malformed file, an unknown config key, a device name that matches
// nothing. The message names what and where.
class InputError : public Error {
 public:
  using Error::Error;
  int exit_status() const noexcept override { return kExitUsage; }
};

// The per-frame path's one error (capture to motor command: gpu, the pipeline's GPU stage and FrameStep,
// the grid builder and matchers, FLF detection, the robot's connect and packet parsing): a message that
// names what failed and where. No caller tells one failure from another (each stops the robot and
// reports the message), so there is no kind.
struct Failure {
  std::string what;
};

template <class T = void>
using Expected = std::expected<T, Failure>;

// `return fail("grid: {} columns", n);` or `return fail(message);`
inline std::unexpected<Failure> fail(std::string what) { return std::unexpected(Failure{std::move(what)}); }
template <class Arg, class... Args>
std::unexpected<Failure> fail(fmt::format_string<Arg, Args...> format, Arg&& arg, Args&&... args) {
  return fail(fmt::format(format, std::forward<Arg>(arg), std::forward<Args>(args)...));
}

}  // namespace mrnav

// Logs and messages print a Failure as its text.
template <>
struct fmt::formatter<mrnav::Failure> : fmt::formatter<std::string_view> {
  auto format(const mrnav::Failure& f, fmt::format_context& ctx) const {
    return fmt::formatter<std::string_view>::format(f.what, ctx);
  }
};
