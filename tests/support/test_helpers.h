#pragma once
// Small helpers the test files share: the message of an expected exception, captured warnings,
// a fresh folder per test, base64 for data URIs.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "core/log.h"

// A message that names what was missing and where it was looked for.
#define EXPECT_CONTAINS(haystack, needle)                                          \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos)                 \
      << "expected to find \"" << (needle) << "\" in:\n  " << (haystack)

// Two 3-vectors (glm, any precision) within tol of each other, printed when not.
#define EXPECT_VEC3_NEAR(a, b, tol)                                                                     \
  EXPECT_LE(glm::length(glm::dvec3(a) - glm::dvec3(b)), (tol))                                          \
      << "got (" << (a).x << ", " << (a).y << ", " << (a).z << "), expected (" << (b).x << ", " << (b).y \
      << ", " << (b).z << ")"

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

// A fresh, empty folder for the current test: <test output>/<folder>/<suite>.<test>.
inline std::filesystem::path fresh_test_dir(const std::string& folder) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const std::filesystem::path dir = std::filesystem::path(SGB_TEST_OUTPUT_DIR) / folder /
                                    (std::string(info->test_suite_name()) + "." + info->name());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

// Standard base64 (RFC 4648, with padding), for glTF data URIs.
inline std::string base64(const std::vector<unsigned char>& data) {
  static const char* digits = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (size_t i = 0; i < data.size(); i += 3) {
    uint32_t v = uint32_t(data[i]) << 16;
    if (i + 1 < data.size()) v |= uint32_t(data[i + 1]) << 8;
    if (i + 2 < data.size()) v |= data[i + 2];
    out += digits[(v >> 18) & 63];
    out += digits[(v >> 12) & 63];
    out += i + 1 < data.size() ? digits[(v >> 6) & 63] : '=';
    out += i + 2 < data.size() ? digits[v & 63] : '=';
  }
  return out;
}

}  // namespace sgb::test
