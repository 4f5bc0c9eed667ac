// sabo sweep (see sweep.hpp): child `sabo run` processes, sweep.csv, a PNG plot through
// matplotlib, the threshold interval of a bisection.
#include "app/sweep.hpp"

#include "app/process.hpp"
#include "app/slurm.hpp"

#include "io/output.hpp"
#include "io/report.hpp"

#include "core/error.hpp"
#include "core/log.hpp"

#include <nlohmann/json.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <map>
#include <thread>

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
    std::string status; ///< run.json's: completed, or failed / interrupted
    std::string dir;
};

/// A sweep stopped by SIGINT / SIGTERM (exit status 130, the shell's for SIGINT).
struct Interrupted : Error {
    using Error::Error;
};

/// --dry-run: the first batch was printed instead of run.
struct DryRun : Error {
    using Error::Error;
};

/// Set by SIGINT / SIGTERM while a sweep runs.
volatile std::sig_atomic_t g_stop = 0;
extern "C" void on_sweep_signal(int) {
    g_stop = 1;
}

/// What makes two sweeps the same (sweep.json in the sweep's folder): --resume refuses a folder
/// made by another.
nlohmann::json identity(const SweepOptions& o) {
    nlohmann::json j{{"case", std::filesystem::absolute(o.case_file).lexically_normal().string()},
                     {"param", o.param},
                     {"criterion", o.criterion},
                     {"set", o.overrides},
                     {"plugins", o.plugins}};
    if (!o.values.empty()) {
        j["values"] = o.values;
    } else {
        j["bisect"] = o.bisect;
        j["tol"] = o.tol;
        j["jobs"] = o.jobs; // the points a round evaluates depend on it
    }
    return j;
}

std::string read_text(const std::filesystem::path& p) {
    std::ifstream in(p);
    std::stringstream text;
    text << in.rdbuf();
    return text.str();
}

/// The runs of a sweep: each value in its own `sabo run` process, up to `jobs` at once, each
/// finished run kept (sweep.csv is rewritten after every batch, in run order).
class Runs {
public:
    Runs(const SweepOptions& o, const Criterion& crit, std::filesystem::path out)
        : o_(o), crit_(crit), out_(std::move(out)), exe_(self_exe()) {
        const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
        threads_ = o.threads > 0 ? o.threads
                   : o.jobs > 1  ? std::max(1, static_cast<int>(cores) / o.jobs)
                                 : 0;
    }
    int threads() const { return threads_; }
    const std::vector<Row>& rows() const { return rows_; }

    /// Runs (or, resuming, reuses) one run per value; returns their rows in the values' order.
    std::vector<Row> batch(const std::vector<double>& values) {
        std::vector<Row> b;
        for (double v : values) {
            Row r;
            r.run = static_cast<int>(rows_.size() + b.size());
            r.value = v;
            char name[32];
            std::snprintf(name, sizeof name, "run_%03d", r.run);
            r.dir = (out_ / name).string();
            b.push_back(r);
        }
        std::vector<std::size_t> todo;
        for (std::size_t i = 0; i < b.size(); ++i)
            if (!reuse(b[i]))
                todo.push_back(i);
        if (o_.dry_run) {
            print_dry_run(b, todo);
            throw DryRun("dry run");
        }
        Failure failed;
        if (o_.launcher == "slurm")
            run_slurm(b, todo, failed);
        else
            run_local(b, todo, failed);
        // Finished runs are kept (a resumed sweep reuses them) whatever stopped the batch.
        for (const Row& r : b)
            if (!r.status.empty())
                rows_.push_back(r);
        write_table();
        if (g_stop)
            throw Interrupted("sweep: interrupted; the finished runs are in " + out_.string() +
                              "; go on with the same command and --resume " + out_.string());
        if (failed.row >= 0) {
            const Row& r = b[std::size_t(failed.row)];
            throw Error("sweep: run " + std::to_string(r.run) + " (" + o_.param + " = " +
                        fmt(r.value) + ") " + failed.why + "; see " +
                        (std::filesystem::path(r.dir) / "sweep_run.log").string());
        }
        return b;
    }

private:
    /// The first run of a batch that failed (row -1: none) and how.
    struct Failure {
        int row = -1;
        std::string why;
    };

    /// The runs as child processes of this one, up to --jobs at once.
    void run_local(std::vector<Row>& b, const std::vector<std::size_t>& todo, Failure& failed) {
        std::map<int, std::size_t> running; // pid -> row
        std::size_t next = 0;
        bool forwarded = false;
        while (next < todo.size() || !running.empty()) {
            while (!g_stop && failed.row < 0 && running.size() < std::size_t(o_.jobs) &&
                   next < todo.size()) {
                Row& r = b[todo[next]];
                prepare(r);
                log::info("sweep: run {}: {} = {} ...", r.run, o_.param, fmt(r.value));
                running[start_child(run_args(r), std::filesystem::path(r.dir) / "sweep_run.log")] =
                    todo[next];
                ++next;
            }
            if (running.empty())
                break;
            int status = 0;
            const pid_t pid = waitpid(-1, &status, 0);
            if (pid < 0) {
                if (errno != EINTR)
                    throw Error("sweep: waitpid failed");
                if (g_stop && !forwarded) {
                    // One SIGINT to each run: it stops after its step, writing its outputs
                    // and a run.json that says "interrupted" (a second would end it at once).
                    for (const auto& [p, i] : running)
                        kill(p, SIGINT);
                    forwarded = true;
                }
                continue;
            }
            const auto it = running.find(pid);
            if (it == running.end())
                continue;
            Row& r = b[it->second];
            running.erase(it);
            const int rc = exit_code(status);
            if (rc == 0) {
                finish(r);
            } else {
                r.status = status_of(r.dir);
                if (failed.row < 0 && !g_stop)
                    failed = {static_cast<int>(&r - b.data()), "exited with " + std::to_string(rc)};
            }
        }
    }

    /// The runs as the tasks of one `sbatch --array` job (and, with --retries, the failed ones
    /// again in another).
    void run_slurm(std::vector<Row>& b, std::vector<std::size_t> todo, Failure& failed) {
        const auto dir = out_ / "slurm";
        std::filesystem::create_directories(dir);
        for (int attempt = 0; !todo.empty(); ++attempt) {
            std::vector<slurm::Task> tasks;
            for (std::size_t i : todo) {
                prepare(b[i]);
                tasks.push_back({b[i].dir, run_args(b[i])});
            }
            char name[64];
            std::snprintf(name, sizeof name, "round_%03d_%d", b[todo.front()].run, attempt);
            const auto path = dir / (std::string(name) + ".sh");
            std::ofstream(path) << slurm::script(tasks, slurm_cpus(), "sabo-sweep",
                                                 (dir / (std::string(name) + "_%a.out")).string());
            const auto states =
                slurm::run(path.string(), o_.sbatch, tasks.size(), dir.string(), g_stop);
            std::vector<std::size_t> again;
            for (std::size_t k = 0; k < todo.size(); ++k) {
                Row& r = b[todo[k]];
                if (status_of(r.dir) == "completed") {
                    finish(r);
                    continue;
                }
                r.status = status_of(r.dir);
                const std::string why =
                    "failed under Slurm (JobState " + states[k].state +
                    (states[k].exit_code.empty() ? std::string()
                                                 : ", ExitCode " + states[k].exit_code) +
                    ")";
                log::warn("sweep: run {}: {} = {} {}", r.run, o_.param, fmt(r.value), why);
                if (g_stop)
                    continue;
                if (attempt < o_.retries)
                    again.push_back(todo[k]);
                else if (failed.row < 0)
                    failed = {static_cast<int>(todo[k]), why};
            }
            if (g_stop || failed.row >= 0)
                return;
            if (!again.empty())
                log::info("sweep: retrying {} run{} under Slurm", again.size(),
                          again.size() == 1 ? "" : "s");
            todo = std::move(again);
        }
    }

    /// A command line as bash would read it back.
    static std::string shell_line(const std::vector<std::string>& args) {
        std::string line;
        for (const auto& a : args) {
            if (!line.empty())
                line += ' ';
            line += slurm::quote(a);
        }
        return line;
    }

    /// With --dry-run: what the first batch would run (the job script with --launcher slurm).
    void print_dry_run(const std::vector<Row>& b, const std::vector<std::size_t>& todo) const {
        if (o_.launcher == "slurm") {
            std::vector<slurm::Task> tasks;
            for (std::size_t i : todo)
                tasks.push_back({b[i].dir, run_args(b[i])});
            const auto dir = out_ / "slurm";
            const std::string cmd =
                shell_line(slurm::sbatch_command(o_.sbatch, (dir / "round_000_0.sh").string()));
            std::printf("# %s\n%s", cmd.c_str(),
                        slurm::script(tasks, slurm_cpus(), "sabo-sweep",
                                      (dir / "round_000_0_%a.out").string())
                            .c_str());
            return;
        }
        for (std::size_t i : todo)
            std::printf("%s\n", shell_line(run_args(b[i])).c_str());
    }

    /// Under Slurm each task asks for its run's threads (--threads, default 1: the cores of
    /// this login node say nothing of the compute nodes').
    int slurm_cpus() const { return o_.threads > 0 ? o_.threads : 1; }

    /// run.json's status in dir: completed, failed or interrupted; "failed" where run.json is
    /// missing or unreadable (a run that did not get as far as writing it).
    static std::string status_of(const std::string& dir) {
        try {
            const auto j =
                nlohmann::json::parse(read_text(std::filesystem::path(dir) / "run.json"));
            return j.value("status", std::string("failed"));
        } catch (const nlohmann::json::exception&) {
            return "failed";
        }
    }

    /// The `sabo run` command of a run.
    std::vector<std::string> run_args(const Row& r) const {
        std::vector<std::string> args{exe_};
        for (const auto& p : o_.plugins) {
            args.push_back("--plugin");
            args.push_back(std::filesystem::absolute(p).string());
        }
        args.insert(args.end(), {"run", std::filesystem::absolute(o_.case_file).string(), "--out",
                                 std::filesystem::absolute(r.dir).string(), "--quiet", "--threads",
                                 std::to_string(o_.launcher == "slurm" ? slurm_cpus() : threads_),
                                 "--set", o_.param + "=" + fmt(r.value)});
        for (const auto& s : o_.overrides) {
            args.push_back("--set");
            args.push_back(s);
        }
        if (o_.plots)
            args.push_back("--plots");
        return args;
    }

    /// The run's folder, without a run.json of an earlier attempt, with sweep_run.json (the
    /// value, for --resume).
    void prepare(const Row& r) const {
        const std::filesystem::path dir(r.dir);
        std::filesystem::create_directories(dir);
        std::filesystem::remove(dir / "run.json");
        std::ofstream(dir / "sweep_run.json")
            << nlohmann::json{{"param", o_.param}, {"value", fmt(r.value)}}.dump() << "\n";
    }

    /// With --resume: a run of this number that finished (run.json "completed") is taken as it
    /// is; one of another value means another sweep's plan.
    bool reuse(Row& r) {
        const std::filesystem::path dir(r.dir);
        if (o_.resume.empty() || !std::filesystem::exists(dir / "sweep_run.json"))
            return false;
        std::string value;
        try {
            value = nlohmann::json::parse(read_text(dir / "sweep_run.json")).value("value", "");
        } catch (const nlohmann::json::exception&) {
            return false;
        }
        if (value != fmt(r.value))
            throw Error("sweep: " + r.dir + " was run with " + o_.param + " = " + value +
                        ", but this sweep's run " + std::to_string(r.run) + " is " + o_.param +
                        " = " + fmt(r.value) + ": not the sweep that made " + out_.string());
        if (status_of(r.dir) != "completed")
            return false;
        finish(r, false);
        log::info("sweep: run {}: {} = {}: {} = {} (reused)", r.run, o_.param, fmt(r.value),
                  crit_.metric, fmt(r.metric));
        return true;
    }

    void finish(Row& r, bool tell = true) const {
        r.metric = json_metric(read_text(std::filesystem::path(r.dir) / "run.json"), crit_.metric);
        r.meets = crit_.holds(r.metric);
        r.status = "completed";
        if (tell)
            log::info("sweep: run {}: {} = {}: {} = {}: {}", r.run, o_.param, fmt(r.value),
                      crit_.metric, fmt(r.metric),
                      r.meets ? "criterion holds" : "criterion does not hold");
    }

    void write_table() const {
        std::ofstream table(out_ / "sweep.csv");
        table << "run,value,metric,criterion,status,out\n";
        // rows_ is in run order: each batch numbers its runs after the rows before it.
        for (const Row& r : rows_)
            table << r.run << "," << fmt(r.value) << "," << fmt(r.metric) << ","
                  << (r.meets ? 1 : 0) << "," << r.status << "," << r.dir << "\n";
    }

    const SweepOptions& o_;
    const Criterion& crit_;
    std::filesystem::path out_;
    std::string exe_;
    int threads_ = 0;
    std::vector<Row> rows_;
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

/// sweep.html: the sweep's summary and plot, and a row per run with its metric, the criterion and
/// links to the run's report.html and folder (relative, so the folder can be moved or served).
void write_html(const std::filesystem::path& out, const SweepOptions& o, const Criterion& crit,
                const std::vector<Row>& rows, const std::string& summary, bool png) {
    std::ostringstream h;
    h << "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>sabo "
         "sweep: "
      << html_escape(o.param) << "</title>\n<style>\n"
      << "body { font-family: sans-serif; margin: 2em; max-width: 1100px; color: #222; }\n"
      << "table { border-collapse: collapse; margin: 1em 0; }\n"
      << "td, th { border: 1px solid #ccc; padding: 3px 8px; text-align: left; font-size: 14px; }\n"
      << ".holds { color: #c62828; } .fails { color: #1a7f37; }\n"
      << "img { max-width: 100%; border: 1px solid #ddd; }\n"
      << ".views { display: flex; flex-wrap: wrap; gap: 0.5em; }\n"
      << ".views figure { margin: 0; flex: 1 1 30%; min-width: 280px; }\n"
      << "</style>\n</head>\n<body>\n<h1>sabo sweep: " << html_escape(o.param) << "</h1>\n"
      << "<p>Case <code>" << html_escape(o.case_file) << "</code>; criterion <code>"
      << html_escape(crit.text()) << "</code>.</p>\n<pre>" << html_escape(summary) << "</pre>\n";
    if (png)
        h << "<img src=\"sweep.png\" alt=\"the metric against " << html_escape(o.param) << "\">\n";
    h << "<table>\n<tr><th>run</th><th>" << html_escape(o.param) << "</th><th>"
      << html_escape(crit.metric) << "</th><th>criterion</th><th>status</th><th>report</th></tr>\n";
    std::vector<const Row*> order;
    for (const Row& r : rows)
        order.push_back(&r);
    std::sort(order.begin(), order.end(),
              [](const Row* a, const Row* b) { return a->value < b->value; });
    for (const Row* r : order) {
        const std::string name = std::filesystem::path(r->dir).filename().string();
        h << "<tr><td>" << r->run << "</td><td>" << fmt(r->value) << "</td><td>" << fmt(r->metric)
          << "</td><td class=\"" << (r->meets ? "holds\">holds" : "fails\">does not hold")
          << "</td><td>" << html_escape(r->status) << "</td><td><a href=\"" << html_escape(name)
          << "/report.html\">" << html_escape(name) << "</a></td></tr>\n";
    }
    h << "</table>\n";
    // Each run's view at its end (sabo sweep --plots), side by side in the order of the value.
    std::string views;
    for (const Row* r : order) {
        const std::string name = std::filesystem::path(r->dir).filename().string();
        if (!std::filesystem::exists(std::filesystem::path(r->dir) / "views" / "end.png"))
            continue;
        views += "<figure><a href=\"" + html_escape(name) + "/report.html\"><img src=\"" +
                 html_escape(name) + "/views/end.png\" alt=\"" + html_escape(name) +
                 "\"></a><figcaption>" + html_escape(o.param) + " = " + fmt(r->value) + ": " +
                 (r->meets ? "holds" : "does not hold") + "</figcaption></figure>\n";
    }
    if (!views.empty())
        h << "<h2>The runs at their end</h2>\n<div class=\"views\">\n" << views << "</div>\n";
    h << "</body>\n</html>\n";
    write_file_atomic(out / "sweep.html", h.str());
}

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

namespace {

int sweep_runs(const SweepOptions& o) {
    if (o.values.empty() == o.bisect.empty())
        throw Error("sweep: give either --values a,b,c or --bisect LO:HI");
    if (o.jobs < 1)
        throw Error("sweep: --jobs must be at least 1");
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
    if (!o.resume.empty() && !o.out_dir.empty() &&
        std::filesystem::path(o.out_dir).lexically_normal() !=
            std::filesystem::path(o.resume).lexically_normal())
        throw Error("sweep: --resume " + o.resume + " goes on in that folder; --out " + o.out_dir +
                    " names another");
    const std::filesystem::path out =
        !o.resume.empty() ? std::filesystem::path(o.resume)
        : !o.out_dir.empty()
            ? std::filesystem::path(o.out_dir)
            : std::filesystem::path("out") /
                  (std::filesystem::path(o.case_file).parent_path().filename().string() + "_sweep");
    const nlohmann::json id = identity(o);
    if (!o.resume.empty()) {
        const auto file = out / "sweep.json";
        if (!std::filesystem::exists(file))
            throw Error("sweep: --resume " + o.resume +
                        ": no sweep.json there (not a sweep's "
                        "folder, or one made before sweeps could resume)");
        nlohmann::json was;
        try {
            was = nlohmann::json::parse(read_text(file));
        } catch (const nlohmann::json::exception& e) {
            throw Error("sweep: " + file.string() + ": " + e.what());
        }
        std::string differ;
        for (const auto& [k, v] : id.items())
            if (!was.contains(k) || was[k] != v)
                differ += (differ.empty() ? "" : ", ") + k;
        for (const auto& [k, v] : was.items())
            if (!id.contains(k))
                differ += (differ.empty() ? "" : ", ") + k;
        if (!differ.empty())
            throw Error("sweep: --resume " + o.resume +
                        " was made by another sweep (it differs in " + differ + "; see " +
                        file.string() + ")");
    }
    if (o.launcher != "local" && o.launcher != "slurm")
        throw Error("sweep: --launcher '" + o.launcher + "': expected local or slurm");
    if (o.launcher == "local" && (!o.sbatch.empty() || o.retries > 0))
        throw Error("sweep: --sbatch and --retries are for --launcher slurm");
    if (!o.dry_run) {
        std::filesystem::create_directories(out);
        std::ofstream(out / "sweep.json") << id.dump(2) << "\n";
    }

    struct sigaction sa {};
    sa.sa_handler = on_sweep_signal; // no SA_RESTART: a signal ends the wait for the runs
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, nullptr);
    sigaction(SIGTERM, &sa, nullptr);

    Runs runs(o, crit, out);
    if (o.jobs > 1)
        log::info("sweep: up to {} runs at once, {} threads each", o.jobs,
                  runs.threads() > 0 ? std::to_string(runs.threads()) : "all");
    std::string summary;
    if (!values.empty()) {
        for (const auto& r : runs.batch(values))
            summary += o.param + " = " + fmt(r.value) + ": " + crit.metric + " = " + fmt(r.metric) +
                       (r.meets ? " (holds)\n" : " (does not hold)\n");
    } else {
        // Both ends together; then each round evaluates `jobs` points spaced evenly inside the
        // interval and keeps the stretch where the criterion first changes from its value at
        // LO: the interval shrinks (jobs + 1)-fold a round (bisection for --jobs 1).
        const auto ends = o.jobs > 1 ? runs.batch({lo, hi})
                                     : std::vector<Row>{runs.batch({lo})[0], runs.batch({hi})[0]};
        const bool at_lo = ends[0].meets, at_hi = ends[1].meets;
        if (at_lo == at_hi)
            throw Error("sweep: the criterion '" + crit.text() + "' " +
                        (at_lo ? "holds" : "does not hold") + " at both " + o.param + " = " +
                        fmt(lo) + " and " + fmt(hi) + ": no threshold to bisect (see " +
                        (out / "sweep.csv").string() + ")");
        while (hi - lo > o.tol) {
            std::vector<double> points;
            for (int k = 1; k <= o.jobs; ++k)
                points.push_back(o.jobs == 1 ? 0.5 * (lo + hi) : lo + (hi - lo) * k / (o.jobs + 1));
            const auto round = runs.batch(points);
            double new_lo = lo, new_hi = hi;
            for (const auto& r : round) {
                if (r.meets != at_lo) {
                    new_hi = r.value;
                    break;
                }
                new_lo = r.value;
            }
            lo = new_lo;
            hi = new_hi;
        }
        summary = "threshold: " + o.param + " in [" + fmt(lo) + ", " + fmt(hi) + "] (width " +
                  fmt(hi - lo) + " <= " + fmt(o.tol) + "); '" + crit.text() + "' " +
                  (at_lo ? "holds" : "does not hold") + " at " + fmt(lo) + " and " +
                  (at_lo ? "does not hold" : "holds") + " at " + fmt(hi) + " (" +
                  std::to_string(runs.rows().size()) + " runs)\n";
    }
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
    write_html(out, o, crit, runs.rows(), summary, rc == 0);
    std::printf("summary: %s\n", (out / "sweep.html").c_str());
    return 0;
}

} // namespace

int sweep(const SweepOptions& o) {
    try {
        return sweep_runs(o);
    } catch (const DryRun&) {
        return 0;
    } catch (const Interrupted& e) {
        log::error("{}", e.what());
        return 130;
    }
}

} // namespace sabo
