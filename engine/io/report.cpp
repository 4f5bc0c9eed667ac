// The run report (see report.hpp).
#include "io/report.hpp"

#include "io/output.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <regex>
#include <sstream>
#include <vector>

namespace sabo {

std::string html_escape(std::string_view s) {
    std::string o;
    for (char c : s)
        switch (c) {
        case '&':
            o += "&amp;";
            break;
        case '<':
            o += "&lt;";
            break;
        case '>':
            o += "&gt;";
            break;
        case '"':
            o += "&quot;";
            break;
        default:
            o += c;
        }
    return o;
}

namespace {

std::string value_text(const toml::node& n) {
    if (auto s = n.as_string())
        return s->get();
    if (auto f = n.as_floating_point()) {
        char buf[32];
        std::snprintf(buf, sizeof buf, "%.6g", f->get());
        return buf;
    }
    std::ostringstream o;
    o << toml::toml_formatter{n};
    return o.str();
}

/// Rows "a.b.c | value" of a table, depth first; arrays of numbers in one row.
void rows(const toml::node& n, const std::string& path, std::ostringstream& o) {
    if (const auto* t = n.as_table()) {
        for (const auto& [k, v] : *t)
            rows(v, path.empty() ? std::string(k.str()) : path + "." + std::string(k.str()), o);
        return;
    }
    if (const auto* a = n.as_array(); a && !a->empty() && a->front().is_table()) {
        for (std::size_t i = 0; i < a->size(); ++i)
            rows(*a->get(i), path + "[" + std::to_string(i) + "]", o);
        return;
    }
    o << "<tr><td>" << html_escape(path) << "</td><td>" << html_escape(value_text(n))
      << "</td></tr>\n";
}

double number(const toml::table& t, std::string_view key) {
    return t[key].value_or(0.0);
}

/// The per-node profile as horizontal bars (share of the stepping time), largest first.
std::string profile_svg(const toml::table& profile) {
    struct Bar {
        std::string name;
        double ms, share;
        std::int64_t calls;
    };
    std::vector<Bar> bars;
    for (const auto& [k, v] : profile)
        if (const auto* e = v.as_table())
            bars.push_back({std::string(k.str()), number(*e, "total_ms"), number(*e, "share"),
                            (*e)["calls"].value_or<std::int64_t>(0)});
    std::sort(bars.begin(), bars.end(), [](const Bar& a, const Bar& b) { return a.ms > b.ms; });
    const double top = bars.empty() ? 1.0 : std::max(bars.front().share, 1e-12);
    const int row = 22, label = 230, width = 460;
    std::ostringstream o;
    o << "<svg class=\"profile\" xmlns=\"http://www.w3.org/2000/svg\" width=\""
      << label + width + 170 << "\" height=\"" << row * bars.size() + 10 << "\">\n";
    for (std::size_t i = 0; i < bars.size(); ++i) {
        const auto& b = bars[i];
        const double w = std::max(1.0, width * b.share / top);
        const auto y = static_cast<int>(i) * row + 4;
        char text[96];
        std::snprintf(text, sizeof text, "%.1f ms, %.1f %%, %lld calls", b.ms, 100 * b.share,
                      static_cast<long long>(b.calls));
        o << " <text x=\"" << label - 6 << "\" y=\"" << y + 14
          << "\" text-anchor=\"end\" font-size=\"13\">" << html_escape(b.name) << "</text>\n"
          << " <rect x=\"" << label << "\" y=\"" << y << "\" width=\"" << w << "\" height=\""
          << row - 6 << "\" fill=\"#3b75af\"/>\n"
          << " <text x=\"" << label + w + 6 << "\" y=\"" << y + 14 << "\" font-size=\"12\">" << text
          << "</text>\n";
    }
    o << "</svg>\n";
    return o.str();
}

/// The rendered views (views/views.json, written by open_in_paraview.py --views) and the movie,
/// or why there are none (views.log, or how to get them).
void views(const std::filesystem::path& dir, std::ostream& o) {
    std::ifstream in(dir / "views" / "views.json");
    std::stringstream text;
    text << in.rdbuf();
    // Entries {"name": ..., "snapshot_time": ..., "file": ...}: read with a pattern (the file is
    // sabo's own, one object per view).
    static const std::regex entry(
        R"re(\{[^}]*"name":\s*"(\w+)"[^}]*"snapshot_time":\s*([-0-9.eE+]+)[^}]*"file":\s*"([\w.]+)"[^}]*\})re");
    const std::string t = text.str();
    bool any = false;
    for (std::sregex_iterator it(t.begin(), t.end(), entry), end; it != end; ++it) {
        const std::string name = (*it)[1], time = (*it)[2], file = (*it)[3];
        if (!any)
            o << "<p>Fluid coloured by speed, blocks by block id, walls grey (ParaView, one "
                 "camera).</p>\n<div class=\"views\">\n";
        any = true;
        const char* what = name == "arrival" ? "the front reaches the structure"
                           : name == "peak"  ? "the peak fluid force"
                                             : "the end";
        char when[32];
        std::snprintf(when, sizeof when, "%.4g", std::strtod(time.c_str(), nullptr));
        o << "<figure><img src=\"views/" << html_escape(file) << "\" alt=\"" << html_escape(name)
          << "\"><figcaption>" << what << ": t = " << when << " s</figcaption></figure>\n";
    }
    if (any)
        o << "</div>\n";
    if (std::filesystem::exists(dir / "movie.gif"))
        o << "<p>Movie of every snapshot: <a href=\"movie.gif\">movie.gif</a>.</p>\n";
    if (any)
        return;
    std::ifstream log(dir / "views.log");
    std::string first;
    if (log && std::getline(log, first) && !first.empty())
        o << "<p>No views: " << html_escape(first)
          << " (<a href=\"views.log\">views.log</a>).</p>\n";
    else
        o << "<p>No views: <code>sabo run --plots</code> renders the particles where ParaView's "
             "pvpython and xvfb-run are installed (Debian: python3-paraview, xvfb).</p>\n";
}

} // namespace

std::string report_html(const toml::table& s, const std::filesystem::path& dir) {
    std::ostringstream o;
    const std::string name = s["case"].value_or(std::string("?"));
    const std::string status = s["status"].value_or(std::string("?"));
    o << "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>sabo: "
      << html_escape(name) << "</title>\n<style>\n"
      << "body { font-family: sans-serif; margin: 2em; max-width: 1100px; color: #222; }\n"
      << "table { border-collapse: collapse; margin-bottom: 1.5em; }\n"
      << "td, th { border: 1px solid #ccc; padding: 3px 8px; text-align: left; font-size: 14px; }\n"
      << "td:first-child { font-family: monospace; }\n"
      << ".status-completed { color: #1a7f37; } .status-failed { color: #c62828; }\n"
      << ".status-interrupted { color: #b26a00; }\n"
      << "img { max-width: 100%; border: 1px solid #ddd; margin: 0.5em 0; }\n"
      << ".views { display: flex; flex-wrap: wrap; gap: 0.5em; }\n"
      << ".views figure { margin: 0; flex: 1 1 30%; min-width: 280px; }\n"
      << "pre { background: #f6f8fa; padding: 1em; overflow-x: auto; }\n"
      << "</style>\n</head>\n<body>\n";
    o << "<h1>sabo run: " << html_escape(name) << "</h1>\n";
    o << "<p class=\"status-" << html_escape(status) << "\"><b>" << html_escape(status) << "</b>";
    if (auto r = s["reason"].value<std::string>())
        o << ": " << html_escape(*r);
    o << "</p>\n";

    o << "<h2 id=\"summary\">Summary</h2>\n<table>\n";
    char buf[64];
    auto line = [&](const std::string& k, const std::string& v) {
        o << "<tr><td>" << html_escape(k) << "</td><td>" << html_escape(v) << "</td></tr>\n";
    };
    line("case file", s["case_file"].value_or(std::string()));
    if (const auto* b = s["build"].as_table()) {
        std::string id;
        for (const auto* k : {"version", "source", "type", "compiler", "arch"})
            if (const auto* v = b->get(k)) {
                if (!id.empty())
                    id += ' ';
                id += value_text(*v);
            }
        line("build", id);
    }
    if (const auto* p = s["particles"].as_table()) {
        std::string v;
        for (const auto& [k, n] : *p) {
            if (!v.empty())
                v += ", ";
            v += value_text(n);
            v += ' ';
            v += k.str();
        }
        line("particles", v);
    }
    for (const auto* k : {"threads", "steps", "simulated_time", "wall_time", "stepping_time",
                          "particle_steps_per_second", "dt_initial", "excluded_particles"})
        if (const auto* n = s.get(k))
            line(k, value_text(*n));
    std::snprintf(buf, sizeof buf, "%.1f MB", s["peak_rss_bytes"].value_or(0.0) / 1e6);
    line("peak memory", buf);
    o << "</table>\n";

    o << "<h2 id=\"profile\">Profile</h2>\n<p>Time per node of the step graph, as a share of "
         "the stepping time (nodes that overlap add up to more than 100 %).</p>\n";
    if (const auto* p = s["profile"].as_table())
        o << profile_svg(*p);

    o << "<h2 id=\"plots\">Plots</h2>\n";
    std::vector<std::string> pngs;
    std::error_code ec;
    for (const auto& e : std::filesystem::directory_iterator(dir / "plots", ec))
        if (e.path().extension() == ".png")
            pngs.push_back(e.path().filename().string());
    std::sort(pngs.begin(), pngs.end());
    if (pngs.empty())
        o << "<p>No plots: <code>sabo run --plots</code> draws the series (matplotlib).</p>\n";
    for (const auto& p : pngs)
        o << "<figure><img src=\"plots/" << html_escape(p) << "\" alt=\"" << html_escape(p)
          << "\"><figcaption>" << html_escape(p) << "</figcaption></figure>\n";

    o << "<h2 id=\"views\">Views</h2>\n";
    views(dir, o);

    o << "<h2 id=\"metrics\">Metrics</h2>\n<table>\n";
    if (const auto* m = s.get("metrics"))
        rows(*m, "", o);
    o << "</table>\n";

    o << "<h2 id=\"parameters\">Parameters</h2>\n<p>The case as run (after <code>--set</code>)."
         "</p>\n<pre>";
    if (const auto* p = s["parameters"].as_table()) {
        std::ostringstream t;
        t << toml::toml_formatter{*p};
        o << html_escape(t.str());
    }
    o << "</pre>\n<p>Outputs: <a href=\"run.json\">run.json</a>, <a "
         "href=\"particles.xdmf\">particles.xdmf</a> (ParaView; <code>pvpython "
         "open_in_paraview.py</code>).</p>\n</body>\n</html>\n";
    return o.str();
}

void write_report(const toml::table& summary, const std::filesystem::path& dir) {
    write_file_atomic(dir / "report.html", report_html(summary, dir));
}

} // namespace sabo
