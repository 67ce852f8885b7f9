#pragma once
// Warnings and progress messages. Library code never prints directly: it calls these, and the
// sink (stderr by default) is chosen by the tool or the test. Tests capture warnings to assert them.
#include <functional>
#include <string>
#include <string_view>

namespace sgb {

enum class LogLevel { Info, Warning };

using LogSink = std::function<void(LogLevel, std::string_view)>;

// Replaces the sink; returns the previous one so that a scope can restore it.
LogSink set_log_sink(LogSink sink);
void log_info(std::string_view message);
void log_warning(std::string_view message);

}  // namespace sgb
