#pragma once
// What `bench` plots, as pure functions (no Vulkan, no files), so that a unit test can check them:
// the Pareto front of time-vs-error points, decade-aligned log axes, and a hand-written SVG of a
// log-log time-vs-error plot (series of markers, optionally joined by a line, a Pareto step line,
// ringed and labelled points, a legend). Header-only: `bench` and tests/unit/bench_plot_test.cpp.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <span>
#include <string>
#include <vector>

namespace sgb::bench {

struct TimeError {
  double time_ms = 0.0;
  double error = 0.0;
};

inline bool plottable(const TimeError& p) {
  return std::isfinite(p.time_ms) && std::isfinite(p.error) && p.time_ms > 0.0 && p.error > 0.0;
}

// The indices of the points on the Pareto front (lower error at lower time), sorted by time and
// then error. A point is on it when no other point has both time <= and error <= with one of the
// two strictly less; so equal points are all on it (neither dominates the other). Points that
// cannot go on a log plot (non-finite, <= 0) are never on it and dominate nothing.
inline std::vector<size_t> pareto_front(std::span<const TimeError> points) {
  std::vector<size_t> front;
  for (size_t i = 0; i < points.size(); ++i) {
    if (!plottable(points[i])) continue;
    bool dominated = false;
    for (size_t j = 0; j < points.size() && !dominated; ++j) {
      if (j == i || !plottable(points[j])) continue;
      const TimeError& a = points[j];
      const TimeError& b = points[i];
      dominated = a.time_ms <= b.time_ms && a.error <= b.error && (a.time_ms < b.time_ms || a.error < b.error);
    }
    if (!dominated) front.push_back(i);
  }
  std::sort(front.begin(), front.end(), [&](size_t a, size_t b) {
    if (points[a].time_ms != points[b].time_ms) return points[a].time_ms < points[b].time_ms;
    if (points[a].error != points[b].error) return points[a].error < points[b].error;
    return a < b;
  });
  return front;
}

// A log axis whose ends are powers of ten (so every decade tick is a grid line and the ends are
// labelled), mapping values to pixels: lo -> p0, hi -> p1 (p1 < p0 for a y axis pointing up).
struct LogAxis {
  double lo = 1.0, hi = 10.0;
  double p0 = 0.0, p1 = 1.0;
  double map(double v) const {
    const double w = (std::log10(v) - std::log10(lo)) / (std::log10(hi) - std::log10(lo));
    return p0 + w * (p1 - p0);
  }
};

// The decades around [min_value, max_value] (both > 0): lo = 10^floor(log10 min), hi =
// 10^ceil(log10 max), at least one decade apart. A tiny epsilon keeps exact powers of ten (whose
// log10 rounds to 1.9999999) on their own decade instead of widening the axis.
inline LogAxis log_axis(double min_value, double max_value, double p0, double p1) {
  if (!(min_value > 0.0) || !(max_value > 0.0) || !std::isfinite(min_value) || !std::isfinite(max_value)) {
    min_value = 1.0;
    max_value = 10.0;
  }
  if (max_value < min_value) std::swap(min_value, max_value);
  const double eps = 1e-9;
  double lo_exp = std::floor(std::log10(min_value) + eps);
  double hi_exp = std::ceil(std::log10(max_value) - eps);
  if (hi_exp <= lo_exp) hi_exp = lo_exp + 1.0;
  return LogAxis{std::pow(10.0, lo_exp), std::pow(10.0, hi_exp), p0, p1};
}

// lo, 10 lo, ..., hi.
inline std::vector<double> decade_ticks(const LogAxis& axis) {
  std::vector<double> ticks;
  const int a = int(std::lround(std::log10(axis.lo))), b = int(std::lround(std::log10(axis.hi)));
  for (int e = a; e <= b; ++e) ticks.push_back(std::pow(10.0, e));
  return ticks;
}

// 2..9 times each decade below hi: the faint grid between decade lines.
inline std::vector<double> minor_ticks(const LogAxis& axis) {
  std::vector<double> ticks;
  for (double d : decade_ticks(axis))
    for (int k = 2; k <= 9 && d * k < axis.hi * (1 - 1e-9); ++k) ticks.push_back(d * k);
  return ticks;
}

// A decade's label: plain digits from 0.01 to 10000, else 1e-3 style.
inline std::string decade_label(double v) {
  const int e = int(std::lround(std::log10(v)));
  if (e >= 0 && e <= 4) return fmt::format("{}", int64_t(std::llround(v)));
  if (e >= -2 && e < 0) return fmt::format("{:.{}f}", v, -e);
  return fmt::format("1e{}", e);
}

// Pixel coordinates as written into the SVG (one decimal: the test parses them back).
inline std::string svg_number(double v) { return fmt::format("{:.1f}", v); }

inline std::string xml_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

// An axis-aligned box in pixels (a marker or a label), for placing labels where they overlap least.
struct Box {
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  double overlap(const Box& o) const {
    const double w = std::min(x1, o.x1) - std::max(x0, o.x0), h = std::min(y1, o.y1) - std::max(y0, o.y0);
    return w > 0 && h > 0 ? w * h : 0.0;
  }
};

// The box of a label drawn at baseline (x, y): its width estimated from DejaVu Sans' mean advance
// (0.6 em; 0.66 bold), which is close enough to keep labels apart without measuring text.
inline Box label_box(double x, double y, const std::string& text, double font_px, bool bold, bool anchor_end) {
  const double w = double(text.size()) * font_px * (bold ? 0.66 : 0.6);
  const double x0 = anchor_end ? x - w : x;
  return Box{x0, y - 0.8 * font_px, x0 + w, y + 0.25 * font_px};
}

struct LabelPlacement {
  double x = 0, y = 0;
  bool anchor_end = false;
  bool displaced = false;  // not the first spot: the plot draws a leader line to the marker
};

// Where a label of a marker at (x, y), radius r, goes: the first of eight spots around the marker
// (right-up first, the conventional one) that overlaps nothing in `taken` and stays inside
// `area`, else the spot that overlaps least. The chosen box is added to `taken`.
inline LabelPlacement place_label(double x, double y, double r, const std::string& text, double font_px, bool bold,
                                  const Box& area, std::vector<Box>& taken) {
  const double g = r + 3;
  const LabelPlacement spots[] = {
      {x + g, y - g + 2, false},       {x + g, y + 0.35 * font_px, false},   {x + g, y + g + 0.6 * font_px, false},
      {x - g, y - g + 2, true},        {x - g, y + 0.35 * font_px, true},    {x - g, y + g + 0.6 * font_px, true},
      {x + g, y - g - font_px, false}, {x + g, y + g + 1.6 * font_px, false}};
  LabelPlacement best = spots[0];
  double best_cost = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < std::size(spots); ++i) {
    LabelPlacement p = spots[i];
    p.displaced = i > 0;
    const Box b = label_box(p.x, p.y, text, font_px, bold, p.anchor_end);
    double cost = 0.0;
    for (const Box& t : taken) cost += b.overlap(t);
    // Outside the plot area counts as overlap (the legend and the axis labels live there).
    const double inside = b.overlap(area), whole = (b.x1 - b.x0) * (b.y1 - b.y0);
    cost += whole - inside;
    if (cost < best_cost - 1e-9) {
      best_cost = cost;
      best = p;
    }
    if (cost == 0.0) break;
  }
  taken.push_back(label_box(best.x, best.y, text, font_px, bold, best.anchor_end));
  return best;
}

struct PlotPoint {
  double time_ms = 0.0;
  double error = 0.0;
  std::string label;      // drawn beside the marker (small); empty: none
  bool ringed = false;    // a ring around the marker (the Pareto front's points)
  bool emphasis = false;  // a larger marker and a bold label (the default setting)
};

struct Series {
  std::string name;     // the legend's entry; '\n' breaks it into lines
  std::string color;    // any SVG colour
  bool line = false;    // join the points in order (the reference curve)
  bool square = false;  // square markers instead of circles
  std::vector<PlotPoint> points;
};

struct Plot {
  std::string title;
  std::vector<std::string> subtitle;  // lines under the title
  std::string x_label = "time (ms)", y_label = "relMSE";
  std::vector<Series> series;
  std::vector<TimeError> front;  // the Pareto front, sorted by time: drawn as a step line
  std::string front_name = "Pareto front";
  // Layout (pixels): the SVG's size and the plot area inside it (the legend goes right of it).
  double width = 980, height = 640;
  double left = 80, right = 720, top = 88, bottom = 588;
};

// The axes a plot gets: the decades around every plottable point (and the front).
inline std::pair<LogAxis, LogAxis> plot_axes(const Plot& plot) {
  double tmin = std::numeric_limits<double>::infinity(), tmax = 0.0;
  double emin = std::numeric_limits<double>::infinity(), emax = 0.0;
  const auto add = [&](const TimeError& p) {
    if (!plottable(p)) return;
    tmin = std::min(tmin, p.time_ms);
    tmax = std::max(tmax, p.time_ms);
    emin = std::min(emin, p.error);
    emax = std::max(emax, p.error);
  };
  for (const Series& s : plot.series)
    for (const PlotPoint& p : s.points) add({p.time_ms, p.error});
  for (const TimeError& p : plot.front) add(p);
  if (tmax == 0.0) tmin = 1.0, tmax = 10.0, emin = 0.1, emax = 1.0;
  return {log_axis(tmin, tmax, plot.left, plot.right), log_axis(emin, emax, plot.bottom, plot.top)};
}

// The whole SVG document. Elements the test looks for carry classes: "xtick"/"ytick" (decade grid
// lines), "point" (a marker; data-series names its series), "ring", "front" (the step line),
// "curve" (a series' line), "legend".
inline std::string svg_plot(const Plot& plot) {
  const auto [xa, ya] = plot_axes(plot);
  const auto N = svg_number;
  std::string s;
  s += fmt::format(
      "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" "
      "height=\"{}\" viewBox=\"0 0 {} {}\" font-family=\"DejaVu Sans, Arial, sans-serif\">\n",
      N(plot.width), N(plot.height), N(plot.width), N(plot.height));
  s +=
      fmt::format("<rect x=\"0\" y=\"0\" width=\"{}\" height=\"{}\" fill=\"white\"/>\n", N(plot.width), N(plot.height));
  s += fmt::format("<text x=\"{}\" y=\"28\" font-size=\"16\" font-weight=\"bold\">{}</text>\n", N(plot.left),
                   xml_escape(plot.title));
  for (size_t i = 0; i < plot.subtitle.size(); ++i)
    s += fmt::format("<text x=\"{}\" y=\"{}\" font-size=\"12\" fill=\"#444\">{}</text>\n", N(plot.left), N(48 + 16 * i),
                     xml_escape(plot.subtitle[i]));

  // Grid: faint minor lines, then the decades (labelled).
  s += "<g stroke=\"#eee\" stroke-width=\"1\">\n";
  for (double v : minor_ticks(xa))
    s +=
        fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{0}\" y2=\"{2}\"/>\n", N(xa.map(v)), N(plot.top), N(plot.bottom));
  for (double v : minor_ticks(ya))
    s +=
        fmt::format("<line x1=\"{1}\" y1=\"{0}\" x2=\"{2}\" y2=\"{0}\"/>\n", N(ya.map(v)), N(plot.left), N(plot.right));
  s += "</g>\n<g stroke=\"#bbb\" stroke-width=\"1\">\n";
  for (double v : decade_ticks(xa))
    s += fmt::format("<line class=\"xtick\" x1=\"{0}\" y1=\"{1}\" x2=\"{0}\" y2=\"{2}\"/>\n", N(xa.map(v)), N(plot.top),
                     N(plot.bottom + 5));
  for (double v : decade_ticks(ya))
    s += fmt::format("<line class=\"ytick\" x1=\"{1}\" y1=\"{0}\" x2=\"{2}\" y2=\"{0}\"/>\n", N(ya.map(v)),
                     N(plot.left - 5), N(plot.right));
  s += "</g>\n<g font-size=\"12\" fill=\"#222\">\n";
  for (double v : decade_ticks(xa))
    s += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n", N(xa.map(v)), N(plot.bottom + 20),
                     decade_label(v));
  for (double v : decade_ticks(ya))
    s += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{}</text>\n", N(plot.left - 8), N(ya.map(v) + 4),
                     decade_label(v));
  s += "</g>\n";
  s += fmt::format("<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#333\"/>\n", N(plot.left),
                   N(plot.top), N(plot.right - plot.left), N(plot.bottom - plot.top));
  s += fmt::format("<text x=\"{}\" y=\"{}\" font-size=\"13\" text-anchor=\"middle\">{}</text>\n",
                   N(0.5 * (plot.left + plot.right)), N(plot.bottom + 42), xml_escape(plot.x_label));
  s += fmt::format(
      "<text x=\"{0}\" y=\"{1}\" font-size=\"13\" text-anchor=\"middle\" transform=\"rotate(-90 {0} {1})\">{2}"
      "</text>\n",
      N(plot.left - 55), N(0.5 * (plot.top + plot.bottom)), xml_escape(plot.y_label));

  // What labels must not cover: markers, and the front's segments (thin boxes), collected below.
  std::vector<Box> taken;

  // The Pareto front as a step line: from each point right to the next one's time, then down to
  // its error (the best error a time budget buys).
  if (!plot.front.empty()) {
    std::string d;
    double px = 0, py = 0;
    for (size_t i = 0; i < plot.front.size(); ++i) {
      const TimeError& p = plot.front[i];
      if (!plottable(p)) continue;
      const double x = xa.map(p.time_ms), y = ya.map(p.error);
      if (d.empty()) {
        d = fmt::format("M {} {}", N(x), N(y));
      } else {
        d += fmt::format(" H {} V {}", N(x), N(y));
        taken.push_back(Box{px, py - 1, x, py + 1});
        taken.push_back(Box{x - 1, std::min(py, y), x + 1, std::max(py, y)});
      }
      px = x;
      py = y;
    }
    s += fmt::format(
        "<path class=\"front\" d=\"{}\" fill=\"none\" stroke=\"#222\" stroke-width=\"1.5\" "
        "stroke-dasharray=\"6 3\"/>\n",
        d);
  }

  // Markers first (and their boxes, which labels avoid), then the labels: emphasised ones first, so
  // that they get the best spots.
  struct PendingLabel {
    double x, y, r;
    const PlotPoint* p;
    const Series* series;
  };
  std::vector<PendingLabel> labels;
  for (const Series& se : plot.series) {
    const std::string name = xml_escape(se.name);
    if (se.line && se.points.size() > 1) {
      std::string pts;
      for (const PlotPoint& p : se.points)
        if (plottable({p.time_ms, p.error})) pts += fmt::format("{},{} ", N(xa.map(p.time_ms)), N(ya.map(p.error)));
      s += fmt::format("<polyline class=\"curve\" points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"2\"/>\n",
                       pts, se.color);
    }
    for (const PlotPoint& p : se.points) {
      if (!plottable({p.time_ms, p.error})) continue;
      const double x = xa.map(p.time_ms), y = ya.map(p.error);
      const double r = p.emphasis ? 6.5 : 4.5;
      if (se.square)
        s += fmt::format(
            "<rect class=\"point\" data-series=\"{}\" x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"{}\" "
            "stroke=\"white\" stroke-width=\"0.8\"/>\n",
            name, N(x - r * 0.8), N(y - r * 0.8), N(r * 1.6), N(r * 1.6), se.color);
      else
        s += fmt::format(
            "<circle class=\"point\" data-series=\"{}\" cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"{}\" stroke=\"white\" "
            "stroke-width=\"0.8\"/>\n",
            name, N(x), N(y), N(r), se.color);
      if (p.ringed)
        s += fmt::format(
            "<circle class=\"ring\" cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"none\" stroke=\"#222\" "
            "stroke-width=\"1.5\"/>\n",
            N(x), N(y), N(r + 4));
      const double rr = p.ringed ? r + 4 : r;
      taken.push_back(Box{x - rr, y - rr, x + rr, y + rr});
      if (!p.label.empty()) labels.push_back({x, y, rr, &p, &se});
    }
  }
  std::stable_sort(labels.begin(), labels.end(),
                   [](const PendingLabel& a, const PendingLabel& b) { return a.p->emphasis && !b.p->emphasis; });
  const Box area{plot.left, plot.top, plot.right, plot.bottom};
  for (const PendingLabel& l : labels) {
    const double font = l.p->emphasis ? 12 : 9;
    const LabelPlacement at = place_label(l.x, l.y, l.r, l.p->label, font, l.p->emphasis, area, taken);
    // In a cluster a displaced label can sit nearer another marker than its own: its colour is its
    // series', and a thin leader runs from the marker's edge to the label's box.
    const std::string color = l.p->emphasis ? "#000" : l.series->color;
    if (at.displaced) {
      const Box b = label_box(at.x, at.y, l.p->label, font, l.p->emphasis, at.anchor_end);
      const double bx = std::clamp(l.x, b.x0, b.x1), by = std::clamp(l.y, b.y0, b.y1);
      const double dx = bx - l.x, dy = by - l.y, d = std::hypot(dx, dy);
      if (d > l.r + 1.0)
        s += fmt::format("<line class=\"leader\" x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"{}\" "
                         "stroke-width=\"0.8\"/>\n",
                         N(l.x + dx / d * l.r), N(l.y + dy / d * l.r), N(bx), N(by), color);
    }
    // A white halo (the stroke painted under the fill) keeps a label readable over grid lines and rings.
    s += fmt::format(
        "<text class=\"label\" x=\"{}\" y=\"{}\" font-size=\"{}\" fill=\"{}\" stroke=\"white\" stroke-width=\"2.5\" "
        "paint-order=\"stroke\"{}{}>{}</text>\n",
        N(at.x), N(at.y), font, color, l.p->emphasis ? " font-weight=\"bold\"" : "",
        at.anchor_end ? " text-anchor=\"end\"" : "", xml_escape(l.p->label));
  }

  // Legend, right of the plot area: one row per series, then the front and the ring.
  const double lx = plot.right + 20;
  double ly = plot.top + 10;
  s += "<g class=\"legend\" font-size=\"12\">\n";
  for (const Series& se : plot.series) {
    if (se.line)
      s += fmt::format("<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"{}\" stroke-width=\"2\"/>\n", N(lx),
                       N(ly), N(lx + 20), N(ly), se.color);
    if (se.square)
      s += fmt::format("<rect x=\"{}\" y=\"{}\" width=\"7\" height=\"7\" fill=\"{}\"/>\n", N(lx + 6.5), N(ly - 3.5),
                       se.color);
    else
      s += fmt::format("<circle cx=\"{}\" cy=\"{}\" r=\"4.5\" fill=\"{}\"/>\n", N(lx + 10), N(ly), se.color);
    // One line per '\n' of the name.
    size_t begin = 0;
    for (;;) {
      const size_t end = se.name.find('\n', begin);
      s += fmt::format("<text x=\"{}\" y=\"{}\"{}>{}</text>\n", N(lx + 28), N(ly + 4),
                       begin ? " font-size=\"10\" fill=\"#444\"" : "",
                       xml_escape(se.name.substr(begin, end == std::string::npos ? std::string::npos : end - begin)));
      if (end == std::string::npos) break;
      begin = end + 1;
      ly += 14;
    }
    ly += 20;
  }
  if (!plot.front.empty()) {
    s += fmt::format(
        "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#222\" stroke-width=\"1.5\" "
        "stroke-dasharray=\"6 3\"/>\n",
        N(lx), N(ly), N(lx + 20), N(ly));
    s += fmt::format("<text x=\"{}\" y=\"{}\">{}</text>\n", N(lx + 28), N(ly + 4), xml_escape(plot.front_name));
    ly += 20;
    s += fmt::format("<circle cx=\"{}\" cy=\"{}\" r=\"8\" fill=\"none\" stroke=\"#222\" stroke-width=\"1.5\"/>\n",
                     N(lx + 10), N(ly));
    s += fmt::format("<text x=\"{}\" y=\"{}\">on the front</text>\n", N(lx + 28), N(ly + 4));
  }
  s += "</g>\n</svg>\n";
  return s;
}

}  // namespace sgb::bench
