#include "tandem/study/report_page.hpp"

#include <fmt/format.h>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/statistics.hpp"
#include "tandem/study/svg_plot.hpp"

namespace tandem {

std::string mean_sd(std::span<const double> values, int decimals) {
  if (values.empty()) return "-";
  const double sd = values.size() > 1 ? standard_deviation(values, 1) : 0.0;
  return fmt::format("{:.{}f} ({:.{}f})", mean(values), decimals, sd, decimals);
}

std::string report_markdown(const ReportPage& page) {
  std::string md = fmt::format("# {}\n\n{}\n\n", page.title, page.intro);
  for (const ReportTable& t : page.tables) {
    md += fmt::format("## {}\n\n|", t.title);
    for (const std::string& h : t.header) md += " " + h + " |";
    md += "\n|";
    for (std::size_t i = 0; i < t.header.size(); ++i) md += "---|";
    md += "\n";
    for (const auto& row : t.rows) {
      md += "|";
      for (const std::string& cell : row) md += " " + cell + " |";
      md += "\n";
    }
    md += "\n";
  }
  return md;
}

std::string report_html(const ReportPage& page) {
  std::string body;
  std::string links;
  for (const std::string& f : page.csv_files) {
    links += fmt::format("{}<a href=\"{}\">{}</a>", links.empty() ? "" : ", ", xml_escape(f),
                         xml_escape(f));
  }
  body +=
      fmt::format("<p>{}</p>\n<p>Data: {}; tables: <a href=\"summary.md\">summary.md</a>.</p>\n",
                  xml_escape(page.intro), links);
  for (const ReportVideo& v : page.videos) {
    body += fmt::format(
        "<figure><video id=\"{}\" src=\"{}\" poster=\"{}\" controls loop muted autoplay "
        "playsinline preload=\"auto\" style=\"max-width:100%\"></video><figcaption>{}</figcaption>"
        "</figure>\n",
        xml_escape(v.id), xml_escape(v.file), xml_escape(v.poster), xml_escape(v.caption));
  }
  for (const ReportTable& t : page.tables) {
    body += fmt::format("<h2>{}</h2>\n<table><tr>", xml_escape(t.title));
    for (const std::string& h : t.header) body += "<th>" + xml_escape(h) + "</th>";
    body += "</tr>\n";
    for (const auto& row : t.rows) {
      body += "<tr>";
      for (const std::string& cell : row) body += "<td>" + xml_escape(cell) + "</td>";
      body += "</tr>\n";
    }
    body += "</table>\n";
  }
  for (const ReportFigure& f : page.figures) {
    body += fmt::format(
        "<figure><img id=\"{}\" src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>\n",
        xml_escape(f.id), xml_escape(f.file), xml_escape(f.caption), xml_escape(f.caption));
  }
  return fmt::format(R"(<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>tandem: {}</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}} table{{border-collapse:collapse}} td,th{{border:1px solid #ccc;padding:2px 8px}}</style>
</head><body>
<h1>{}</h1>
{}</body></html>
)",
                     xml_escape(page.title), xml_escape(page.title), body);
}

void write_report_page(const std::filesystem::path& dir, const ReportPage& page) {
  write_file_atomic(dir / "summary.md", report_markdown(page));
  write_file_atomic(dir / "index.html", report_html(page));
}

}  // namespace tandem
