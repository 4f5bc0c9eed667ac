// sabo sweep (see sweep.hpp): child `sabo run` processes, sweep.csv, a PNG plot through
// matplotlib, the threshold interval of a bisection.
#include "app/sweep.hpp"

#include "app/process.hpp"

#include "core/error.hpp"
#include "core/log.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <regex>
#include <sstream>

namespace sabo {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Criterion {
    std::string metric, op;
    double threshold = 0;
    bool holds(double v) const {
        if (std::isnan(v))
            return false; // an absent metric (e.g. no first_break_time) never meets it
        if (op == "<")
            return v < threshold;
        if (op == "<=")
            return v <= threshold;
        if (op == ">")
            return v > threshold;
        return v >= threshold;
    }
    std::string text() const {
        std::ostringstream o;
        o << metric << " " << op << " " << threshold;
        return o.str();
    }
};

Criterion parse_criterion(const std::string& s) {
    static const std::regex re(
        R"(^\s*([A-Za-z_][\w.]*)\s*(<=|>=|<|>)\s*([-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?)\s*$)");
    std::smatch m;
    if (!std::regex_match(s, m, re))
        throw Error("--criterion '" + s +
                    "': expected '<metric> <op> <number>' with op one of < <= > >= (e.g. "
                    "'intact_bond_fraction < 0.9', 'max_block_displacement > 0.5')");
    return {m[1], m[2], std::stod(m[3])};
}

/// A whole string as a number, or an error naming what it was for.
double number(const std::string& t, const std::string& what) {
    char* end = nullptr;
    const double v = std::strtod(t.c_str(), &end);
    if (t.empty() || end == t.c_str() || *end != '\0' || !std::isfinite(v))
        throw Error("sweep: " + what + ": '" + t + "' is not a number");
    return v;
}

std::string fmt(double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.10g", v);
    return b;
}

struct Row {
    int run = 0;
    double value = 0, metric = kNaN;
    bool meets = false;
    std::string dir;
};

const char* kPlot = R"(import csv, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
rows = list(csv.DictReader(open(sys.argv[1])))
rows.sort(key=lambda r: float(r["value"]))
x = [float(r["value"]) for r in rows]
y = [float(r["metric"]) for r in rows]
c = ["tab:red" if r["criterion"] == "1" else "tab:blue" for r in rows]
fig, ax = plt.subplots(figsize=(6, 4))
ax.plot(x, y, color="0.6", lw=1)
ax.scatter(x, y, c=c, zorder=3)
ax.axhline(float(sys.argv[5]), color="0.3", ls="--", lw=1)
ax.set_xlabel(sys.argv[3])
ax.set_ylabel(sys.argv[4])
ax.set_title("red: " + sys.argv[6] + " holds")
fig.tight_layout()
fig.savefig(sys.argv[2], dpi=120)
)";

} // namespace

double json_metric(const std::string& json, const std::string& path) {
    nlohmann::json doc;
    try {
        doc = nlohmann::json::parse(json);
    } catch (const nlohmann::json::exception& e) {
        throw Error(std::string("run.json: ") + e.what());
    }
    // metrics.<path>, its keys split at the dots; NaN where a key is absent or the value is not
    // a number (a metric a run does not have, e.g. no first_break_time).
    const nlohmann::json* v = &doc;
    std::stringstream ss("metrics." + path);
    for (std::string k; std::getline(ss, k, '.');) {
        if (!v->is_object() || !v->contains(k))
            return kNaN;
        v = &(*v)[k];
    }
    return v->is_number() ? v->get<double>() : kNaN;
}

int sweep(const SweepOptions& o) {
    if (o.values.empty() == o.bisect.empty())
        throw Error("sweep: give either --values a,b,c or --bisect LO:HI");
    const Criterion crit = parse_criterion(o.criterion);
    // Every value is checked before anything runs or is written.
    std::vector<double> values;
    double lo = 0, hi = 0;
    if (!o.values.empty()) {
        std::stringstream ss(o.values);
        for (std::string t; std::getline(ss, t, ',');)
            values.push_back(number(t, "--values"));
    } else {
        const auto colon = o.bisect.find(':');
        if (colon == std::string::npos)
            throw Error("sweep: --bisect expects LO:HI, got '" + o.bisect + "'");
        lo = number(o.bisect.substr(0, colon), "--bisect LO");
        hi = number(o.bisect.substr(colon + 1), "--bisect HI");
        if (!(hi > lo) || !(o.tol > 0))
            throw Error("sweep: --bisect needs LO < HI and --tol > 0");
    }
    const std::filesystem::path out =
        o.out_dir.empty()
            ? std::filesystem::path("out") /
                  (std::filesystem::path(o.case_file).parent_path().filename().string() + "_sweep")
            : std::filesystem::path(o.out_dir);
    std::filesystem::create_directories(out);
    const std::string exe = self_exe();
    std::vector<Row> rows;
    std::ofstream table(out / "sweep.csv");
    table << "run,value,metric,criterion,out\n";

    auto evaluate = [&](double v) -> const Row& {
        Row r;
        r.run = static_cast<int>(rows.size());
        r.value = v;
        char name[32];
        std::snprintf(name, sizeof name, "run_%03d", r.run);
        r.dir = (out / name).string();
        std::vector<std::string> args{exe};
        for (const auto& p : o.plugins) {
            args.push_back("--plugin");
            args.push_back(p);
        }
        args.insert(args.end(), {"run", o.case_file, "--out", r.dir, "--quiet", "--threads",
                                 std::to_string(o.threads), "--set", o.param + "=" + fmt(v)});
        for (const auto& s : o.overrides) {
            args.push_back("--set");
            args.push_back(s);
        }
        std::filesystem::create_directories(r.dir);
        const auto log = std::filesystem::path(r.dir) / "sweep_run.log";
        log::info("sweep: run {}: {} = {} ...", r.run, o.param, fmt(v));
        const int rc = run_child(args, log);
        if (rc != 0)
            throw Error("sweep: run " + std::to_string(r.run) + " (" + o.param + " = " + fmt(v) +
                        ") exited with " + std::to_string(rc) + "; see " + log.string());
        std::ifstream in(std::filesystem::path(r.dir) / "run.json");
        std::stringstream text;
        text << in.rdbuf();
        r.metric = json_metric(text.str(), crit.metric);
        r.meets = crit.holds(r.metric);
        log::info("sweep: run {}: {} = {}: {} = {}: {}", r.run, o.param, fmt(v), crit.metric,
                  fmt(r.metric), r.meets ? "criterion holds" : "criterion does not hold");
        table << r.run << "," << fmt(v) << "," << fmt(r.metric) << "," << (r.meets ? 1 : 0) << ","
              << r.dir << "\n";
        table.flush();
        rows.push_back(r);
        return rows.back();
    };

    std::string summary;
    if (!values.empty()) {
        for (double v : values)
            evaluate(v);
        for (const auto& r : rows)
            summary += o.param + " = " + fmt(r.value) + ": " + crit.metric + " = " + fmt(r.metric) +
                       (r.meets ? " (holds)\n" : " (does not hold)\n");
    } else {
        const bool at_lo = evaluate(lo).meets;
        const bool at_hi = evaluate(hi).meets;
        if (at_lo == at_hi)
            throw Error("sweep: the criterion '" + crit.text() + "' " +
                        (at_lo ? "holds" : "does not hold") + " at both " + o.param + " = " +
                        fmt(lo) + " and " + fmt(hi) + ": no threshold to bisect (see " +
                        (out / "sweep.csv").string() + ")");
        while (hi - lo > o.tol) {
            const double mid = 0.5 * (lo + hi);
            (evaluate(mid).meets == at_lo ? lo : hi) = mid;
        }
        summary = "threshold: " + o.param + " in [" + fmt(lo) + ", " + fmt(hi) + "] (width " +
                  fmt(hi - lo) + " <= " + fmt(o.tol) + "); '" + crit.text() + "' " +
                  (at_lo ? "holds" : "does not hold") + " at " + fmt(lo) + " and " +
                  (at_lo ? "does not hold" : "holds") + " at " + fmt(hi) + "\n";
    }
    table.close();
    std::printf("%s", summary.c_str());
    std::printf("sweep.csv: %s\n", (out / "sweep.csv").c_str());

    // The plot: matplotlib through Debian's python3 (no PNG, with a warning, if unavailable).
    const auto script = out / "plot_sweep.py";
    std::ofstream(script) << kPlot;
    const std::string py = python3();
    const auto png = out / "sweep.png";
    const int rc = run_child({py, script.string(), (out / "sweep.csv").string(), png.string(),
                              o.param, crit.metric, fmt(crit.threshold), crit.text()},
                             out / "plot_sweep.log");
    if (rc == 0)
        std::printf("plot: %s\n", png.c_str());
    else
        log::warn("no sweep.png (python3 with matplotlib failed; see {})",
                  (out / "plot_sweep.log").string());
    return 0;
}

} // namespace sabo
