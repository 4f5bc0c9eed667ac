// The run report: OUT/report.html, one static page (no script, no network) with the run's
// summary, the per-stage profile as a bar chart (inline SVG), the plots of the series
// (OUT/plots/*.png, drawn by `sabo run --plots`), the metrics and the parameters used. Made
// from the same table as run.json, whenever run.json is written, and again after the plots.
#pragma once
#include <toml++/toml.h>

#include <filesystem>
#include <string>
#include <string_view>

namespace sabo {

/// s with & < > " as HTML entities (text and attribute values of a page).
std::string html_escape(std::string_view s);
/// The page for `summary` (Simulation::summary()) of the run in `dir`.
std::string report_html(const toml::table& summary, const std::filesystem::path& dir);
/// Writes dir/report.html (atomically, like every output).
void write_report(const toml::table& summary, const std::filesystem::path& dir);

} // namespace sabo
