#pragma once
// Errors. Two regimes (see STYLE): setup code throws one of these and main() prints one line and exits
// with the status below; the per-frame path returns std::expected and never throws.
#include <stdexcept>
#include <string>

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

}  // namespace mrnav
