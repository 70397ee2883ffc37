#include "tandem/study/svg_plot.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "tandem/core/error.hpp"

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

std::string escape(const std::string& text) {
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

}  // namespace

std::string grouped_bar_svg(const std::string& id, const std::string& title,
                            const std::string& y_label, const std::vector<std::string>& groups,
                            const std::vector<BarSeries>& series) {
  double top = 0.0;
  for (const BarSeries& s : series) {
    if (s.mean.size() != groups.size() || (!s.sd.empty() && s.sd.size() != groups.size())) {
      throw ConfigError(fmt::format("plot {}: series \"{}\" has {} values for {} groups", id,
                                    s.name, s.mean.size(), groups.size()));
    }
    for (std::size_t g = 0; g < groups.size(); ++g) {
      const double sd = s.sd.empty() || !std::isfinite(s.sd[g]) ? 0.0 : s.sd[g];
      if (std::isfinite(s.mean[g])) top = std::max(top, s.mean[g] + sd);
    }
  }
  top = nice_ceiling(top);
  constexpr int kWidth = 720, kHeight = 340, kLeft = 60, kRight = 190, kTop = 34, kBottom = 44;
  const double plot_w = kWidth - kLeft - kRight, plot_h = kHeight - kTop - kBottom;
  const char* colours[] = {"#9e9e9e", "#337ab7", "#f0ad4e", "#5cb85c", "#d9534f", "#8e44ad"};
  const auto y_of = [&](double v) { return kTop + plot_h * (1.0 - v / top); };
  std::string svg = fmt::format(
      R"svg(<svg xmlns="http://www.w3.org/2000/svg" id="{}" width="{}" height="{}" font-family="sans-serif" font-size="12">)svg"
      "\n<rect width=\"{}\" height=\"{}\" fill=\"white\"/>\n"
      R"svg(<text x="{}" y="20" text-anchor="middle" font-size="14">{}</text>)svg"
      "\n",
      escape(id), kWidth, kHeight, kWidth, kHeight, kLeft + plot_w / 2, escape(title));
  for (int tick = 0; tick <= 4; ++tick) {
    const double v = top * tick / 4.0;
    svg += fmt::format(
        R"svg(<line x1="{}" y1="{:.1f}" x2="{:.1f}" y2="{:.1f}" stroke="#e0e0e0"/><text x="{}" y="{:.1f}" text-anchor="end">{:g}</text>)svg"
        "\n",
        kLeft, y_of(v), kLeft + plot_w, y_of(v), kLeft - 6, y_of(v) + 4, v);
  }
  svg += fmt::format(
      R"svg(<text x="14" y="{:.1f}" transform="rotate(-90 14 {:.1f})" text-anchor="middle">{}</text>)svg"
      "\n",
      kTop + plot_h / 2, kTop + plot_h / 2, escape(y_label));
  const double group_w = plot_w / std::max<std::size_t>(1, groups.size());
  const double bar_w = 0.8 * group_w / std::max<std::size_t>(1, series.size());
  for (std::size_t g = 0; g < groups.size(); ++g) {
    const double x0 = kLeft + g * group_w + 0.1 * group_w;
    svg += fmt::format(R"svg(<text x="{:.1f}" y="{}" text-anchor="middle">{}</text>)svg"
                       "\n",
                       kLeft + (g + 0.5) * group_w, kHeight - kBottom + 18, escape(groups[g]));
    for (std::size_t s = 0; s < series.size(); ++s) {
      const double m = std::isfinite(series[s].mean[g]) ? series[s].mean[g] : 0.0;
      const double x = x0 + s * bar_w;
      svg += fmt::format(
          R"svg(<rect class="bar" x="{:.1f}" y="{:.1f}" width="{:.1f}" height="{:.1f}" fill="{}"><title>{}: {:g}</title></rect>)svg"
          "\n",
          x, y_of(m), bar_w * 0.92, kTop + plot_h - y_of(m), colours[s % 6], escape(series[s].name),
          m);
      if (!series[s].sd.empty() && std::isfinite(series[s].sd[g]) && series[s].sd[g] > 0.0) {
        const double cx = x + bar_w * 0.46;
        svg += fmt::format(
            R"svg(<line x1="{:.1f}" y1="{:.1f}" x2="{:.1f}" y2="{:.1f}" stroke="black"/>)svg"
            "\n",
            cx, y_of(m + series[s].sd[g]), cx, y_of(std::max(0.0, m - series[s].sd[g])));
      }
    }
  }
  svg += fmt::format(R"svg(<line x1="{}" y1="{:.1f}" x2="{:.1f}" y2="{:.1f}" stroke="black"/>)svg"
                     "\n",
                     kLeft, kTop + plot_h, kLeft + plot_w, kTop + plot_h);
  for (std::size_t s = 0; s < series.size(); ++s) {
    svg += fmt::format(
        R"svg(<rect x="{}" y="{}" width="12" height="12" fill="{}"/><text x="{}" y="{}">{}</text>)svg"
        "\n",
        kWidth - kRight + 14, kTop + 18 * s, colours[s % 6], kWidth - kRight + 32,
        kTop + 10 + 18 * s, escape(series[s].name));
  }
  return svg + "</svg>\n";
}

}  // namespace tandem
