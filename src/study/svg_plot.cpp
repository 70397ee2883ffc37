#include "tandem/study/svg_plot.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <functional>

#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"

namespace tandem {

namespace {

// an axis top at a round number: 1, 2 or 5 times a power of ten
double nice_ceiling(double v) {
  if (!(v > 0.0)) return 1.0;
  const double p = std::pow(10.0, std::floor(std::log10(v)));
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    if (m * p >= v) return m * p;
  }
  return 10.0 * p;
}

constexpr int kWidth = 720, kHeight = 340, kLeft = 60, kRight = 190, kTop = 34, kBottom = 44;
constexpr double kPlotW = kWidth - kLeft - kRight, kPlotH = kHeight - kTop - kBottom;
const char* const kColours[] = {"#9e9e9e", "#337ab7", "#f0ad4e", "#5cb85c", "#d9534f", "#8e44ad"};

const char* colour(std::size_t i) { return kColours[i % 6]; }

// the canvas every plot shares: title, y axis from 0 to `top` with grid lines, its label, the x
// baseline and a legend of `names`; y_of maps a value to its pixel row
struct Canvas {
  double top = 1.0;
  std::string svg;

  Canvas(const std::string& id, const std::string& title, const std::string& y_label,
         double max_value, const std::vector<std::string>& names)
      : top(nice_ceiling(max_value)) {
    svg = fmt::format(
        R"svg(<svg xmlns="http://www.w3.org/2000/svg" id="{}" width="{}" height="{}" font-family="sans-serif" font-size="12">)svg"
        "\n<rect width=\"{}\" height=\"{}\" fill=\"white\"/>\n"
        R"svg(<text x="{}" y="20" text-anchor="middle" font-size="14">{}</text>)svg"
        "\n",
        xml_escape(id), kWidth, kHeight, kWidth, kHeight, kLeft + kPlotW / 2, xml_escape(title));
    for (int tick = 0; tick <= 4; ++tick) {
      const double v = top * tick / 4.0;
      svg += fmt::format(
          R"svg(<line x1="{}" y1="{:.1f}" x2="{:.1f}" y2="{:.1f}" stroke="#e0e0e0"/><text x="{}" y="{:.1f}" text-anchor="end">{:g}</text>)svg"
          "\n",
          kLeft, y_of(v), kLeft + kPlotW, y_of(v), kLeft - 6, y_of(v) + 4, v);
    }
    svg += fmt::format(
        R"svg(<text x="14" y="{:.1f}" transform="rotate(-90 14 {:.1f})" text-anchor="middle">{}</text>)svg"
        "\n",
        kTop + kPlotH / 2, kTop + kPlotH / 2, xml_escape(y_label));
    svg += fmt::format(R"svg(<line x1="{}" y1="{:.1f}" x2="{:.1f}" y2="{:.1f}" stroke="black"/>)svg"
                       "\n",
                       kLeft, kTop + kPlotH, kLeft + kPlotW, kTop + kPlotH);
    for (std::size_t s = 0; s < names.size(); ++s) {
      svg += fmt::format(
          R"svg(<rect x="{}" y="{}" width="12" height="12" fill="{}"/><text x="{}" y="{}">{}</text>)svg"
          "\n",
          kWidth - kRight + 14, kTop + 18 * s, colour(s), kWidth - kRight + 32, kTop + 10 + 18 * s,
          xml_escape(names[s]));
    }
  }

  [[nodiscard]] double y_of(double v) const {
    return kTop + kPlotH * (1.0 - std::clamp(v, 0.0, top) / top);
  }
  // a label below the axis; "\n" starts another line
  void x_label(double x, const std::string& text) {
    std::string lines;
    std::size_t start = 0;
    for (int line = 0;; ++line) {
      const std::size_t end = text.find('\n', start);
      lines += fmt::format(R"svg(<tspan x="{:.1f}" dy="{}">{}</tspan>)svg", x, line == 0 ? 0 : 14,
                           xml_escape(text.substr(start, end - start)));
      if (end == std::string::npos) break;
      start = end + 1;
    }
    svg += fmt::format(R"svg(<text x="{:.1f}" y="{}" text-anchor="middle">{}</text>)svg"
                       "\n",
                       x, kHeight - kBottom + 18, lines);
  }
  // x ticks from x_min to x_max (a single value gets a unit span) and the axis label; returns
  // the map from a value to its pixel column
  std::function<double(double)> x_axis(double x_min, double x_max, const std::string& label) {
    const double span = x_max > x_min ? x_max - x_min : 1.0;
    const auto x_of = [x_min, span](double x) { return kLeft + kPlotW * (x - x_min) / span; };
    for (int tick = 0; tick <= 4; ++tick) {
      const double v = x_min + span * tick / 4.0;
      x_label(x_of(v), fmt::format("{:.3g}", v));
    }
    svg += fmt::format(R"svg(<text x="{:.1f}" y="{}" text-anchor="middle">{}</text>)svg"
                       "\n",
                       kLeft + kPlotW / 2, kHeight - 6, xml_escape(label));
    return x_of;
  }
  std::string finish() { return svg + "</svg>\n"; }
};

// the x range of every point of every series; throws ConfigError naming a series with unequal
// lengths, fewer than `min_points` points or a non-finite point
template <typename Series>
void check_points(const std::string& id, const std::vector<Series>& series, std::size_t min_points,
                  double& x_min, double& x_max, double& y_max, std::vector<std::string>& names) {
  x_min = INFINITY;
  x_max = -INFINITY;
  y_max = 0.0;
  for (const Series& s : series) {
    if (s.x.size() != s.y.size() || s.x.size() < min_points) {
      throw ConfigError(fmt::format("plot {}: series \"{}\" needs as many x as y, at least {}", id,
                                    s.name, min_points));
    }
    names.push_back(s.name);
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i]))
        throw ConfigError(fmt::format("plot {}: series \"{}\" has a non-finite point", id, s.name));
      y_max = std::max(y_max, s.y[i]);
      x_min = std::min(x_min, s.x[i]);
      x_max = std::max(x_max, s.x[i]);
    }
  }
}

}  // namespace

std::string xml_escape(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '&':
        out += "&amp;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

BarSeries bar_series(std::string name, const std::vector<std::vector<double>>& values_per_group) {
  BarSeries s{std::move(name), {}, {}};
  for (const std::vector<double>& v : values_per_group) {
    s.mean.push_back(v.empty() ? 0.0 : mean(v));
    s.sd.push_back(v.size() > 1 ? standard_deviation(v, 1) : 0.0);
  }
  return s;
}

BoxGroup box_group(std::string name, std::vector<double> samples) {
  if (samples.empty()) throw ConfigError(fmt::format("box \"{}\": no samples", name));
  std::sort(samples.begin(), samples.end());
  BoxGroup b{std::move(name),         0, percentile(samples, 25), percentile(samples, 50),
             percentile(samples, 75), 0};
  const double reach = 1.5 * (b.q3 - b.q1);
  b.whisker_low = *std::lower_bound(samples.begin(), samples.end(), b.q1 - reach);
  b.whisker_high = *std::prev(std::upper_bound(samples.begin(), samples.end(), b.q3 + reach));
  return b;
}

std::string grouped_bar_svg(const std::string& id, const std::string& title,
                            const std::string& y_label, const std::vector<std::string>& groups,
                            const std::vector<BarSeries>& series) {
  double top = 0.0;
  std::vector<std::string> names;
  for (const BarSeries& s : series) {
    if (s.mean.size() != groups.size() || (!s.sd.empty() && s.sd.size() != groups.size())) {
      throw ConfigError(fmt::format("plot {}: series \"{}\" has {} values for {} groups", id,
                                    s.name, s.mean.size(), groups.size()));
    }
    names.push_back(s.name);
    for (std::size_t g = 0; g < groups.size(); ++g) {
      const double sd = s.sd.empty() || !std::isfinite(s.sd[g]) ? 0.0 : s.sd[g];
      if (std::isfinite(s.mean[g])) top = std::max(top, s.mean[g] + sd);
    }
  }
  Canvas c(id, title, y_label, top, names);
  const double group_w = kPlotW / std::max<std::size_t>(1, groups.size());
  const double bar_w = 0.8 * group_w / std::max<std::size_t>(1, series.size());
  for (std::size_t g = 0; g < groups.size(); ++g) {
    const double x0 = kLeft + g * group_w + 0.1 * group_w;
    c.x_label(kLeft + (g + 0.5) * group_w, groups[g]);
    for (std::size_t s = 0; s < series.size(); ++s) {
      const double m = std::isfinite(series[s].mean[g]) ? series[s].mean[g] : 0.0;
      const double x = x0 + s * bar_w;
      c.svg += fmt::format(
          R"svg(<rect class="bar" x="{:.1f}" y="{:.1f}" width="{:.1f}" height="{:.1f}" fill="{}"><title>{}: {:g}</title></rect>)svg"
          "\n",
          x, c.y_of(m), bar_w * 0.92, kTop + kPlotH - c.y_of(m), colour(s),
          xml_escape(series[s].name), m);
      if (!series[s].sd.empty() && std::isfinite(series[s].sd[g]) && series[s].sd[g] > 0.0) {
        const double cx = x + bar_w * 0.46;
        c.svg += fmt::format(
            R"svg(<line x1="{:.1f}" y1="{:.1f}" x2="{:.1f}" y2="{:.1f}" stroke="black"/>)svg"
            "\n",
            cx, c.y_of(m + series[s].sd[g]), cx, c.y_of(std::max(0.0, m - series[s].sd[g])));
      }
    }
  }
  return c.finish();
}

std::string box_plot_svg(const std::string& id, const std::string& title,
                         const std::string& y_label, const std::vector<BoxGroup>& groups) {
  double top = 0.0;
  for (const BoxGroup& g : groups) {
    if (!std::isfinite(g.whisker_high) || g.whisker_low > g.q1 || g.q1 > g.median ||
        g.median > g.q3 || g.q3 > g.whisker_high) {
      throw ConfigError(
          fmt::format("plot {}: box \"{}\" needs whisker_low <= q1 <= median <= q3 <= whisker_high",
                      id, g.name));
    }
    top = std::max(top, g.whisker_high);
  }
  Canvas c(id, title, y_label, top, {});
  const double w = kPlotW / std::max<std::size_t>(1, groups.size());
  for (std::size_t i = 0; i < groups.size(); ++i) {
    const BoxGroup& g = groups[i];
    const double cx = kLeft + (i + 0.5) * w;
    const double half = 0.25 * w;
    c.x_label(cx, g.name);
    c.svg += fmt::format(
        R"svg(<g class="box"><title>{}: median {:g}, IQR {:g}-{:g}, whiskers {:g}-{:g}</title>)svg"
        R"svg(<line x1="{:.1f}" y1="{:.1f}" x2="{:.1f}" y2="{:.1f}" stroke="black"/>)svg"
        R"svg(<rect x="{:.1f}" y="{:.1f}" width="{:.1f}" height="{:.1f}" fill="{}" stroke="black"/>)svg"
        R"svg(<line x1="{:.1f}" y1="{:.1f}" x2="{:.1f}" y2="{:.1f}" stroke="black" stroke-width="2"/></g>)svg"
        "\n",
        xml_escape(g.name), g.median, g.q1, g.q3, g.whisker_low, g.whisker_high, cx,
        c.y_of(g.whisker_high), cx, c.y_of(g.whisker_low), cx - half, c.y_of(g.q3), 2 * half,
        c.y_of(g.q1) - c.y_of(g.q3), colour(i + 1), cx - half, c.y_of(g.median), cx + half,
        c.y_of(g.median));
  }
  return c.finish();
}

std::string line_plot_svg(const std::string& id, const std::string& title,
                          const std::string& x_label, const std::string& y_label,
                          const std::vector<LineSeries>& series) {
  double x_min = 0.0, x_max = 0.0, top = 0.0;
  std::vector<std::string> names;
  check_points(id, series, 2, x_min, x_max, top, names);
  Canvas c(id, title, y_label, top, names);
  if (series.empty()) return c.finish();
  const auto x_of = c.x_axis(x_min, x_max, x_label);
  for (std::size_t s = 0; s < series.size(); ++s) {
    std::string points;
    for (std::size_t i = 0; i < series[s].x.size(); ++i)
      points += fmt::format("{:.1f},{:.1f} ", x_of(series[s].x[i]), c.y_of(series[s].y[i]));
    c.svg += fmt::format(
        R"svg(<polyline class="line" fill="none" stroke="{}" stroke-width="2" points="{}"><title>{}</title></polyline>)svg"
        "\n",
        colour(s), points, xml_escape(series[s].name));
  }
  return c.finish();
}

std::string scatter_plot_svg(const std::string& id, const std::string& title,
                             const std::string& x_label, const std::string& y_label,
                             const std::vector<ScatterSeries>& series,
                             const std::vector<PlotRegion>& regions) {
  double x_min = 0.0, x_max = 0.0, top = 0.0;
  std::vector<std::string> names;
  check_points(id, series, 0, x_min, x_max, top, names);
  for (const PlotRegion& r : regions) {
    if (!(r.x_low <= r.x_high && r.y_low <= r.y_high)) {
      throw ConfigError(fmt::format("plot {}: region \"{}\" is reversed", id, r.name));
    }
    x_min = std::min(x_min, r.x_low);
    x_max = std::max(x_max, r.x_high);
    top = std::max(top, r.y_high);
  }
  Canvas c(id, title, y_label, top, names);
  if (!std::isfinite(x_min)) return c.finish();  // nothing to show
  const double pad = 0.05 * (x_max > x_min ? x_max - x_min : 1.0);
  const auto x_of = c.x_axis(x_min - pad, x_max + pad, x_label);
  for (const PlotRegion& r : regions) {
    c.svg += fmt::format(
        R"svg(<rect class="region" x="{:.1f}" y="{:.1f}" width="{:.1f}" height="{:.1f}" fill="none" stroke="#555" stroke-dasharray="5,4"/><text x="{:.1f}" y="{:.1f}" fill="#555">{}</text>)svg"
        "\n",
        x_of(r.x_low), c.y_of(r.y_high), x_of(r.x_high) - x_of(r.x_low),
        c.y_of(r.y_low) - c.y_of(r.y_high), x_of(r.x_low) + 3, c.y_of(r.y_high) - 4,
        xml_escape(r.name));
  }
  for (std::size_t s = 0; s < series.size(); ++s) {
    for (std::size_t i = 0; i < series[s].x.size(); ++i) {
      c.svg += fmt::format(
          R"svg(<circle class="point" cx="{:.1f}" cy="{:.1f}" r="4" fill="{}" fill-opacity="0.8"><title>{}</title></circle>)svg"
          "\n",
          x_of(series[s].x[i]), c.y_of(series[s].y[i]), colour(s), xml_escape(series[s].name));
    }
  }
  return c.finish();
}

}  // namespace tandem
