#pragma once
// bench --peer: a peer renderer's time-vs-error curves (tools/scripts/bench_mitsuba.py's CSV), as
// pure functions of the text so that a unit test can check them (tests/unit/bench_plot_test.cpp).
// Header-only: `bench` and its test.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <istream>
#include <sstream>
#include <string>
#include <vector>

#include "core/error.h"

namespace sgb::bench {

// One point of a time-vs-error curve (the reference tracer's snapshots, a peer's renders).
struct CurvePoint {
  uint32_t spp = 0;
  double time_ms = 0.0, rel_mse = 0.0;  // relMSE on the surfaces: what the equal-error comparison reads
  double rel_mse_all = 0.0, mean_rel = 0.0, mean_rel_all = 0.0;
};

// One per value of the CSV's `renderer` column, sorted by spp; time_ms: the median render time.
struct PeerCurve {
  std::string name;
  std::vector<CurvePoint> points;
};

// The CSV: a "# size WxH, mode M" line that must name the bench's image (mode combined), a header
// naming at least renderer, spp, time_s_median, relmse_surfaces, relmse_all, then one row per
// render setting. `where` names the input in errors. Throws sgb::InputError (where, line, what).
inline std::vector<PeerCurve> parse_peer_curves(std::istream& in, const std::string& where, uint32_t width,
                                                uint32_t height) {
  std::vector<PeerCurve> curves;
  std::vector<std::string> columns;
  std::string line;
  bool sized = false;
  for (int row = 1; std::getline(in, line); ++row) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    const auto fail = [&](const std::string& what) {
      return InputError(fmt::format("--peer {}: line {}: {}", where, row, what));
    };
    if (line[0] == '#') {
      uint32_t w = 0, h = 0;
      char mode[32] = {};
      if (std::sscanf(line.c_str(), "# size %ux%u, mode %31[a-z]", &w, &h, mode) == 3) {
        if (w != width || h != height || std::string(mode) != "combined")
          throw fail(fmt::format("the peer was measured at {}x{}, mode {}, the bench renders {}x{}, mode combined; "
                                 "measure it at this size (bench_mitsuba.py --width {} --height {})",
                                 w, h, mode, width, height, width, height));
        sized = true;
      }
      continue;
    }
    std::vector<std::string> cells;
    for (size_t a = 0;;) {
      const size_t b = line.find(',', a);
      cells.push_back(line.substr(a, b == std::string::npos ? std::string::npos : b - a));
      if (b == std::string::npos) break;
      a = b + 1;
    }
    if (columns.empty()) {
      columns = cells;
      for (const char* need : {"renderer", "spp", "time_s_median", "relmse_surfaces", "relmse_all"})
        if (std::find(columns.begin(), columns.end(), need) == columns.end())
          throw fail(fmt::format("the header has no column '{}' (expected renderer,spp,time_s_min,time_s_median,"
                                 "relmse_all,relmse_surfaces)", need));
      continue;
    }
    if (cells.size() != columns.size())
      throw fail(fmt::format("{} cells where the header names {}", cells.size(), columns.size()));
    const auto cell = [&](const char* name) {
      return cells[size_t(std::find(columns.begin(), columns.end(), name) - columns.begin())];
    };
    const auto number = [&](const char* name) {
      char* end = nullptr;
      const std::string c = cell(name);
      const double v = std::strtod(c.c_str(), &end);
      if (c.empty() || *end != '\0' || !std::isfinite(v) || v <= 0.0)
        throw fail(fmt::format("{} '{}' is not a positive number", name, c));
      return v;
    };
    CurvePoint p;
    p.spp = uint32_t(number("spp"));
    p.time_ms = number("time_s_median") * 1e3;
    p.rel_mse = number("relmse_surfaces");
    p.rel_mse_all = number("relmse_all");
    const std::string name = cell("renderer");
    if (name.empty()) throw fail("the renderer is empty");
    auto it = std::find_if(curves.begin(), curves.end(), [&](const PeerCurve& c) { return c.name == name; });
    if (it == curves.end()) it = curves.insert(curves.end(), PeerCurve{name, {}});
    it->points.push_back(p);
  }
  if (!sized)
    throw InputError(fmt::format("--peer {}: no '# size WxH, mode combined' line, so its image size is unknown; "
                                 "measure it again with tools/scripts/bench_mitsuba.py", where));
  if (curves.empty()) throw InputError(fmt::format("--peer {}: no curve points", where));
  for (PeerCurve& c : curves)
    std::sort(c.points.begin(), c.points.end(), [](const CurvePoint& a, const CurvePoint& b) { return a.spp < b.spp; });
  return curves;
}

inline std::vector<PeerCurve> read_peer_curves(const std::string& path, uint32_t width, uint32_t height) {
  std::ifstream f(path);
  if (!f) throw InputError(fmt::format("--peer {}: cannot open it (expected tools/scripts/bench_mitsuba.py's CSV)", path));
  return parse_peer_curves(f, path, width, height);
}

}  // namespace sgb::bench
