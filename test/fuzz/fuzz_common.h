// Shared helpers of the libFuzzer targets (test/fuzz/*.cpp, scripts/run_fuzz.sh, doc/reliability.md).
//
// A finding is reported by finding(): it prints what was violated and aborts, so libFuzzer writes the input to
// crash-<sha1> and the run fails. A surgnav::Error thrown for bad input is a normal outcome; any other exception
// escaping a function under test is a finding (reported by the FUZZ_GUARD macros with its type and text).
#pragma once

#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <typeinfo>

#include "surgnav/core/errors.h"

namespace surgnav::fuzz {

/// For acceptedOrRefused<Never>: no exception at all is expected (any is a finding).
struct Never {};

[[noreturn]] inline void finding(const char* format, ...) {
  std::fprintf(stderr, "\n==surgnav-fuzz== FINDING: ");
  va_list args;
  va_start(args, format);
  std::vfprintf(stderr, format, args);
  va_end(args);
  std::fprintf(stderr, "\n");
  std::fflush(stderr);
  std::abort();
}

/// Runs fn(); returns true when it returned, false when it threw a surgnav::Error of type AllowedError (the
/// expected refusal). Any other exception is a finding naming `what`.
template <typename AllowedError = surgnav::Error, typename Fn>
bool acceptedOrRefused(const char* what, Fn&& fn) {
  try {
    fn();
    return true;
  } catch (const AllowedError&) {
    return false;
  } catch (const surgnav::Error& e) {
    finding("%s threw surgnav::Error of the wrong type %s: %s", what, typeid(e).name(), e.what());
  } catch (const std::exception& e) {
    finding("%s let a non-surgnav exception escape: %s: %s", what, typeid(e).name(), e.what());
  } catch (...) {
    finding("%s let an unknown exception escape", what);
  }
}

}  // namespace surgnav::fuzz
