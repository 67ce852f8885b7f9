#include "core/log.h"

#include <cstdio>
#include <mutex>

namespace sgb {
namespace {

std::mutex g_mutex;

void default_sink(LogLevel level, std::string_view message) {
  std::fprintf(stderr, "%s%.*s\n", level == LogLevel::Warning ? "warning: " : "",
               static_cast<int>(message.size()), message.data());
}

LogSink& sink() {
  static LogSink s = default_sink;
  return s;
}

}  // namespace

LogSink set_log_sink(LogSink new_sink) {
  std::lock_guard lock(g_mutex);
  LogSink old = std::move(sink());
  sink() = new_sink ? std::move(new_sink) : LogSink(default_sink);
  return old;
}

void log_info(std::string_view message) {
  std::lock_guard lock(g_mutex);
  sink()(LogLevel::Info, message);
}

void log_warning(std::string_view message) {
  std::lock_guard lock(g_mutex);
  sink()(LogLevel::Warning, message);
}

}  // namespace sgb
