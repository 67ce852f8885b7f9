// The benchmark's plot helpers (tools/bench_plot.h): the Pareto front of hand-made points (ties,
// a dominated point, points at equal time or equal error, unplottable points), the decade-aligned
// log axes, and the SVG: well-formed (tags balance, text escaped), every point drawn where the axes
// put it, the decade ticks at the right pixels for a known range, the front as a step line.
#include "bench_peer.h"
#include "bench_plot.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

using namespace sgb::bench;

namespace {

// Values of `attr` of the elements whose class is `cls`, in document order.
std::vector<double> attribute_values(const std::string& svg, const std::string& cls, const std::string& attr) {
  std::vector<double> out;
  const std::regex element("<[a-z]+ class=\"" + cls + "\"[^>]*>");
  const std::regex value(" " + attr + "=\"([-0-9.]+)\"");
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), element); it != std::sregex_iterator(); ++it) {
    const std::string e = it->str();
    std::smatch m;
    if (std::regex_search(e, m, value)) out.push_back(std::stod(m[1].str()));
  }
  return out;
}

size_t count(const std::string& s, const std::string& what) {
  size_t n = 0;
  for (size_t p = s.find(what); p != std::string::npos; p = s.find(what, p + 1)) ++n;
  return n;
}

// Tags balance (a stack of open elements), the root is <svg>, and every '&' starts an entity.
::testing::AssertionResult well_formed(const std::string& s) {
  std::vector<std::string> open;
  bool root_seen = false;
  for (size_t p = s.find('<'); p != std::string::npos; p = s.find('<', p + 1)) {
    const size_t q = s.find('>', p);
    if (q == std::string::npos) return ::testing::AssertionFailure() << "unterminated tag at " << p;
    const std::string tag = s.substr(p + 1, q - p - 1);
    if (tag.empty()) return ::testing::AssertionFailure() << "empty tag at " << p;
    if (tag[0] == '?') continue;  // the XML declaration
    if (tag[0] == '/') {
      const std::string name = tag.substr(1);
      if (open.empty() || open.back() != name)
        return ::testing::AssertionFailure() << "</" << name << "> closes " << (open.empty() ? "nothing" : open.back());
      open.pop_back();
      continue;
    }
    const std::string name = tag.substr(0, tag.find_first_of(" \n/"));
    if (!root_seen) {
      if (name != "svg") return ::testing::AssertionFailure() << "root element is <" << name << ">";
      root_seen = true;
    } else if (open.empty()) {
      return ::testing::AssertionFailure() << "<" << name << "> after the root closed";
    }
    if (tag.back() != '/') open.push_back(name);
  }
  if (!open.empty()) return ::testing::AssertionFailure() << "<" << open.back() << "> never closed";
  if (!root_seen) return ::testing::AssertionFailure() << "no root element";
  for (size_t p = s.find('&'); p != std::string::npos; p = s.find('&', p + 1)) {
    const size_t semi = s.find(';', p);
    if (semi == std::string::npos || semi - p > 6) return ::testing::AssertionFailure() << "bare '&' at " << p;
  }
  return ::testing::AssertionSuccess();
}

}  // namespace

TEST(BenchPlot, ParetoFrontOfHandMadePoints) {
  const std::vector<TimeError> pts = {
      {10, 0.5},    // 0: fastest: on the front
      {20, 0.1},    // 1: on
      {20, 0.1},    // 2: a tie with 1: neither dominates, both on
      {25, 0.2},    // 3: dominated by 1 (faster and lower)
      {20, 0.3},    // 4: same time as 1, higher error: dominated
      {40, 0.1},    // 5: same error as 1, slower: dominated
      {80, 0.01},   // 6: on
      {5, 1.0},     // 7: fastest of all: on
      {100, 0.01},  // 8: same error as 6, slower: dominated
  };
  const std::vector<size_t> front = pareto_front(pts);
  EXPECT_EQ(front, (std::vector<size_t>{7, 0, 1, 2, 6}));

  // Along the front time grows and error falls.
  for (size_t i = 1; i < front.size(); ++i) {
    EXPECT_LE(pts[front[i - 1]].time_ms, pts[front[i]].time_ms);
    EXPECT_GE(pts[front[i - 1]].error, pts[front[i]].error);
  }
}

TEST(BenchPlot, ParetoFrontSkipsUnplottablePoints) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<TimeError> pts = {{10, 0.5}, {1, nan}, {0, 0.001}, {50, 0.05}, {60, 0.0}};
  // NaN, zero time and zero error cannot go on a log plot and must not knock real points off.
  EXPECT_EQ(pareto_front(pts), (std::vector<size_t>{0, 3}));
  EXPECT_TRUE(pareto_front(std::vector<TimeError>{}).empty());
  EXPECT_EQ(pareto_front(std::vector<TimeError>{{3, 0.2}}), (std::vector<size_t>{0}));
}

TEST(BenchPlot, LogAxisIsDecadeAligned) {
  LogAxis a = log_axis(23.0, 870.0, 0.0, 300.0);
  EXPECT_DOUBLE_EQ(a.lo, 10.0);
  EXPECT_DOUBLE_EQ(a.hi, 1000.0);
  EXPECT_EQ(decade_ticks(a), (std::vector<double>{10.0, 100.0, 1000.0}));
  EXPECT_NEAR(a.map(100.0), 150.0, 1e-9);
  EXPECT_NEAR(a.map(10.0), 0.0, 1e-9);
  // Exact powers of ten stay on their decade (log10(1000) may round below 3).
  a = log_axis(1e-3, 1e-1, 500.0, 100.0);
  EXPECT_DOUBLE_EQ(a.lo, 1e-3);
  EXPECT_DOUBLE_EQ(a.hi, 1e-1);
  EXPECT_NEAR(a.map(1e-2), 300.0, 1e-9);  // a y axis: lo at the bottom
  // One value: one decade.
  a = log_axis(40.0, 40.0, 0.0, 1.0);
  EXPECT_DOUBLE_EQ(a.lo, 10.0);
  EXPECT_DOUBLE_EQ(a.hi, 100.0);
  EXPECT_EQ(minor_ticks(a).size(), 8u);  // 20 .. 90
  EXPECT_EQ(decade_label(1000.0), "1000");
  EXPECT_EQ(decade_label(0.01), "0.01");
  EXPECT_EQ(decade_label(1e-4), "1e-4");
}

TEST(BenchPlot, SvgHasThePointsTicksAndFront) {
  Plot plot;
  plot.title = "scene 'a&b' <test>";
  Series ref{"reference", "#000", true, true, {}};
  ref.points = {{10, 0.1, "1 spp"}, {1000, 0.001, "64 spp"}};  // spans [10, 1000] x [1e-3, 1e-1] exactly
  Series ours{"N_s", "#d62728", false, false, {}};
  ours.points = {{100, 0.01, "16", true, true}, {50, 0.02, "8", true, false}};
  plot.series = {ref, ours};
  plot.front = {{50, 0.02}, {100, 0.01}};
  const std::string svg = svg_plot(plot);

  EXPECT_TRUE(well_formed(svg)) << svg;
  EXPECT_NE(svg.find("scene 'a&amp;b' &lt;test&gt;"), std::string::npos) << "the title is escaped";

  // Decade ticks: x at 10, 100, 1000 -> left, middle, right; y at 1e-3, 1e-2, 1e-1 -> bottom, middle, top.
  const std::vector<double> xt = attribute_values(svg, "xtick", "x1");
  ASSERT_EQ(xt.size(), 3u) << svg;
  EXPECT_NEAR(xt[0], plot.left, 0.051);
  EXPECT_NEAR(xt[1], 0.5 * (plot.left + plot.right), 0.051);
  EXPECT_NEAR(xt[2], plot.right, 0.051);
  const std::vector<double> yt = attribute_values(svg, "ytick", "y1");
  ASSERT_EQ(yt.size(), 3u);
  EXPECT_NEAR(yt[0], plot.bottom, 0.051);
  EXPECT_NEAR(yt[1], 0.5 * (plot.top + plot.bottom), 0.051);
  EXPECT_NEAR(yt[2], plot.top, 0.051);
  for (const char* label : {">10<", ">100<", ">1000<", ">1e-3<", ">0.01<", ">0.1<"})
    EXPECT_NE(svg.find(label), std::string::npos) << label;

  // Every point is drawn, ours where the axes put them (the default, 100 ms at 0.01: the centre).
  EXPECT_EQ(count(svg, "class=\"point\""), 4u);
  const std::vector<double> cx = attribute_values(svg, "point", "cx"), cy = attribute_values(svg, "point", "cy");
  ASSERT_EQ(cx.size(), 2u);  // the reference's markers are squares (x, y), ours circles
  EXPECT_NEAR(cx[0], 0.5 * (plot.left + plot.right), 0.051);
  EXPECT_NEAR(cy[0], 0.5 * (plot.top + plot.bottom), 0.051);
  const LogAxis xa = log_axis(10, 1000, plot.left, plot.right);
  EXPECT_NEAR(cx[1], xa.map(50), 0.051);
  EXPECT_EQ(count(svg, "class=\"ring\""), 2u);
  EXPECT_EQ(count(svg, "class=\"curve\""), 1u);
  EXPECT_NE(svg.find(">64 spp<"), std::string::npos);

  // The front steps right, then down: M x(50) y(0.02) H x(100) V y(0.01).
  const LogAxis ya = log_axis(1e-3, 1e-1, plot.bottom, plot.top);
  const std::string d = fmt::format("M {} {} H {} V {}", svg_number(xa.map(50)), svg_number(ya.map(0.02)),
                                    svg_number(xa.map(100)), svg_number(ya.map(0.01)));
  EXPECT_NE(svg.find("class=\"front\" d=\"" + d + "\""), std::string::npos) << d << "\n" << svg;
}

TEST(BenchPlot, WellFormedCheckCatchesBrokenSvg) {
  // The checker itself must fail on what it is there to catch.
  EXPECT_FALSE(well_formed("<svg><g></svg>"));
  EXPECT_FALSE(well_formed("<svg><text>a & b</text></svg>"));
  EXPECT_TRUE(well_formed("<svg><g><line/></g><text>a &amp; b</text></svg>"));
}

TEST(BenchPlot, LabelsOfNearbyPointsDoNotOverlap) {
  // Three points almost on top of each other (as N_D 16, R 64 and the default in a quick run): each
  // label gets its own spot, and none covers another or a marker.
  Plot plot;
  Series s{"x", "#000", false, false, {}};
  s.points = {{40, 0.0046, "ND 16"}, {41, 0.00458, "R 64"}, {42, 0.00462, "K 16"},
              {200, 0.05, "far"},    {10, 1.0, "edge"},     {1000, 0.001, "corner"}};
  plot.series = {s};
  const std::string svg = svg_plot(plot);
  const std::regex text(
      "<text class=\"label\" x=\"([-0-9.]+)\" y=\"([-0-9.]+)\" font-size=\"([0-9]+)\"[^>]*>([^<]*)</text>");
  std::vector<Box> boxes;
  std::vector<std::string> names;
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), text); it != std::sregex_iterator(); ++it) {
    const std::smatch& m = *it;
    const bool end = m.str(0).find("text-anchor=\"end\"") != std::string::npos;
    boxes.push_back(label_box(std::stod(m[1]), std::stod(m[2]), m[4], std::stod(m[3]), false, end));
    names.push_back(m[4]);
  }
  ASSERT_EQ(boxes.size(), 6u) << svg;
  for (size_t i = 0; i < boxes.size(); ++i)
    for (size_t j = i + 1; j < boxes.size(); ++j)
      EXPECT_EQ(boxes[i].overlap(boxes[j]), 0.0) << names[i] << " / " << names[j];
  // Three labels cannot all take the first spot: the displaced ones get leader lines to their markers.
  EXPECT_GE(count(svg, "class=\"leader\""), 2u);
  // Every label stays inside the plot area, even those of the points in the corners.
  const Box area{plot.left, plot.top, plot.right, plot.bottom};
  for (size_t i = 0; i < boxes.size(); ++i)
    EXPECT_NEAR(boxes[i].overlap(area), (boxes[i].x1 - boxes[i].x0) * (boxes[i].y1 - boxes[i].y0), 1e-6) << names[i];
  // A lone point keeps the conventional spot: right of and above its marker.
  const auto [xa, ya] = plot_axes(plot);
  const size_t far = std::find(names.begin(), names.end(), "far") - names.begin();
  EXPECT_GT(boxes[far].x0, xa.map(200));
  EXPECT_LT(boxes[far].y1, ya.map(0.05));
}

// bench --peer's CSV (tools/bench_peer.h): curves per renderer sorted by spp, times in ms; a CSV
// of another size, without its size line, with a bad number or a short row is named, with the line.
TEST(BenchPeer, ParsesCurvesAndNamesBadInput) {
  const std::string good =
      "# size 128x96, mode combined, truth t.exr\n"
      "renderer,spp,time_s_min,time_s_median,relmse_all,relmse_surfaces\n"
      "mitsuba,4,0.02,0.03,0.04,0.07\n"
      "mitsuba,1,0.01,0.015,0.17,0.28\n"
      "mitsuba+oidn,1,0.04,0.042,0.024,0.036\n";
  std::istringstream in(good);
  const std::vector<sgb::bench::PeerCurve> c = sgb::bench::parse_peer_curves(in, "p.csv", 128, 96);
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c[0].name, "mitsuba");
  ASSERT_EQ(c[0].points.size(), 2u);
  EXPECT_EQ(c[0].points[0].spp, 1u);
  EXPECT_DOUBLE_EQ(c[0].points[0].time_ms, 15.0);
  EXPECT_DOUBLE_EQ(c[0].points[1].rel_mse, 0.07);
  EXPECT_DOUBLE_EQ(c[0].points[1].rel_mse_all, 0.04);
  EXPECT_EQ(c[1].name, "mitsuba+oidn");

  const auto message = [](const std::string& text, uint32_t w, uint32_t h) -> std::string {
    std::istringstream bad(text);
    try {
      sgb::bench::parse_peer_curves(bad, "p.csv", w, h);
    } catch (const sgb::InputError& e) {
      return e.what();
    }
    return "(no error)";
  };
  EXPECT_NE(message(good, 256, 192).find("measured at 128x96"), std::string::npos);
  const std::string body = good.substr(good.find('\n') + 1);
  EXPECT_NE(message(body, 128, 96).find("no '# size"), std::string::npos);
  std::string nan = good;
  nan.replace(nan.find("0.015"), 5, "abc");
  EXPECT_NE(message(nan, 128, 96).find("line 4: time_s_median 'abc'"), std::string::npos) << message(nan, 128, 96);
  EXPECT_NE(message(good + "mitsuba,8,0.1\n", 128, 96).find("line 6: 3 cells"), std::string::npos);
  EXPECT_NE(message("# size 128x96, mode combined\nrenderer,spp\n", 128, 96).find("no column 'time_s_median'"),
            std::string::npos);
  EXPECT_NE(message("# size 128x96, mode direct\n", 128, 96).find("mode direct"), std::string::npos);
}
