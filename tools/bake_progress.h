#pragma once
// The bake's progress line on stderr, for `bake` and `render --bake on`: one line rewritten in
// place ("maps 1200/39319 vertices (3%), ETA 4m05s", then the PCA's passes), only when stderr is
// a terminal, so that logs and pipes stay clean. Header-only: the tools that bake include it.
#include <fmt/format.h>
#include <unistd.h>

#include <cstdio>
#include <string>

#include "bake/bake_service.h"

namespace sgb::tools {

inline std::string format_duration(double s) {
  if (s < 60.0) return fmt::format("{:.0f}s", s);
  if (s < 3600.0) return fmt::format("{}m{:02}s", int(s / 60), int(s) % 60);
  return fmt::format("{}h{:02}m", int(s / 3600), (int(s) / 60) % 60);
}

class BakeProgressLine {
 public:
  BakeProgressLine() : terminal_(::isatty(STDERR_FILENO) == 1) {}
  ~BakeProgressLine() { clear(); }
  BakeProgressLine(const BakeProgressLine&) = delete;
  BakeProgressLine& operator=(const BakeProgressLine&) = delete;

  // The callback for run_bake, run_shard and load_or_bake; valid while this object lives.
  bake::BakeProgressFn callback() {
    return [this](const bake::BakeProgress& p) {
      if (!terminal_) return;
      std::string line;
      if (p.stage == bake::BakeStage::Maps) {
        const double eta_s = p.done ? p.stage_ms * 1e-3 * double(p.total - p.done) / double(p.done) : 0.0;
        line = fmt::format("maps {}/{} vertices ({:.0f}%), ETA {}", p.done, p.total,
                           p.total ? 100.0 * double(p.done) / double(p.total) : 100.0,
                           p.done ? format_duration(eta_s) : "?");
      } else if (p.stage == bake::BakeStage::Pca) {
        line = fmt::format("pca pass {} (at most {}), {}", p.done, p.total, format_duration(p.stage_ms * 1e-3));
      } else {
        line = to_string(p.stage);
      }
      std::fprintf(stderr, "\r\033[Kbake: %s", line.c_str());
      std::fflush(stderr);
      shown_ = true;
    };
  }
  // Erases the line (before the caller prints its summary).
  void clear() {
    if (shown_) std::fprintf(stderr, "\r\033[K");
    shown_ = false;
  }

 private:
  bool terminal_;
  bool shown_ = false;
};

}  // namespace sgb::tools
