#pragma once
// Errors are for people: every sgb::Error says where, what, what was expected and what to do.
// Library code throws; only a tool's main() prints and chooses the exit code.
#include <stdexcept>
#include <string>

namespace sgb {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Bad user input (a file, a flag, a manifest): tools map it to exit code 2 as well, but it is
// kept apart from internal failures so that tests can tell them apart.
class InputError : public Error {
 public:
  using Error::Error;
};

}  // namespace sgb
