#pragma once
// Small helpers the test files share: the message of an expected exception, captured warnings.
#include <gtest/gtest.h>

#include <algorithm>
#include <exception>
#include <string>
#include <string_view>
#include <vector>

#include "core/log.h"

namespace sgb::test {

// Runs f, expects an exception of type E and returns its message (a failure names what happened
// instead: no exception, or one of another type).
template <class E, class F>
std::string thrown_message(F&& f) {
  try {
    f();
  } catch (const E& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected another exception type, got: " << e.what();
    return {};
  }
  ADD_FAILURE() << "expected an exception, none was thrown";
  return {};
}

// Captures warnings for the scope, then restores the previous sink.
class WarningCapture {
 public:
  WarningCapture() {
    previous_ = set_log_sink([this](LogLevel level, std::string_view message) {
      if (level == LogLevel::Warning) warnings.emplace_back(message);
    });
  }
  ~WarningCapture() { set_log_sink(std::move(previous_)); }
  WarningCapture(const WarningCapture&) = delete;
  WarningCapture& operator=(const WarningCapture&) = delete;

  size_t count_containing(const std::string& text) const {
    return size_t(std::count_if(warnings.begin(), warnings.end(),
                                [&](const std::string& w) { return w.find(text) != std::string::npos; }));
  }
  std::string all() const {
    std::string s;
    for (const auto& w : warnings) s += "\n  " + w;
    return s;
  }
  std::vector<std::string> warnings;

 private:
  LogSink previous_;
};

}  // namespace sgb::test
