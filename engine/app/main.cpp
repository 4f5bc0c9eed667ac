// The sabo command line: run, info, graph, modules. Thread control (global_control + task_arena),
// plugin loading and one-line error reporting live here.
#include "app/process.hpp"
#include "app/sweep.hpp"
#include "core/log.hpp"
#include "io/output.hpp"
#include "io/report.hpp"
#include "runtime/signals.hpp"
#include "runtime/simulation.hpp"

#include <CLI/CLI.hpp>
#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <tbb/global_control.h>
#include <tbb/info.h>
#include <tbb/task_arena.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <optional>

using namespace sabo;

namespace {

/// "%*" in the log pattern: "warning: " or "error: " before such a line's text, nothing
/// before an information line, so what needs attention stands out of a long log.
class LevelTag final : public spdlog::custom_flag_formatter {
public:
    void format(const spdlog::details::log_msg& m, const std::tm&,
                spdlog::memory_buf_t& dest) override {
        const std::string_view tag = m.level == spdlog::level::warn  ? "warning: "
                                     : m.level >= spdlog::level::err ? "error: "
                                                                     : "";
        dest.append(tag.data(), tag.data() + tag.size());
    }
    std::unique_ptr<custom_flag_formatter> clone() const override {
        return std::make_unique<LevelTag>();
    }
};

template <class F> void in_arena(int threads, F&& f) {
    const int n = threads > 0 ? threads : tbb::info::default_concurrency();
    tbb::global_control gc(tbb::global_control::max_allowed_parallelism,
                           static_cast<std::size_t>(n));
    tbb::task_arena arena(n);
    std::exception_ptr err;
    arena.execute([&] {
        try {
            f();
        } catch (...) {
            err = std::current_exception();
        }
    });
    if (err)
        std::rethrow_exception(err);
}

/// "2 h 13 min", "4 min 10 s", "12.5 s".
std::string duration(double s) {
    char buf[64];
    if (s >= 3600)
        std::snprintf(buf, sizeof buf, "%.0f h %.0f min", std::floor(s / 3600),
                      std::floor(std::fmod(s, 3600) / 60));
    else if (s >= 60)
        std::snprintf(buf, sizeof buf, "%.0f min %.0f s", std::floor(s / 60), std::fmod(s, 60));
    else
        std::snprintf(buf, sizeof buf, "%.3g s", s);
    return buf;
}

/// `sabo info`'s estimate of the run: up to n steps (at most 10 s of them) without output,
/// then the steps to the end time at their mean dt and the wall time at their cost per step
/// (the first step, which sizes the buffers, left out when there are more).
void print_calibration(Simulation& sim, int n) {
    const double t0 = sim.time();
    const auto start = std::chrono::steady_clock::now();
    std::vector<double> secs;
    while (int(secs.size()) < n && sim.time() < sim.end_time() &&
           std::chrono::steady_clock::now() - start < std::chrono::seconds(10))
        secs.push_back(sim.advance(1));
    if (secs.empty())
        return;
    const double dt = (sim.time() - t0) / double(secs.size());
    const std::size_t skip = secs.size() > 1 ? 1 : 0;
    double total = 0;
    for (std::size_t i = skip; i < secs.size(); ++i)
        total += secs[i];
    const double per = total / double(secs.size() - skip);
    const double steps = sim.end_time() / dt;
    std::printf("calibration: %zu steps on %d threads, %.3g s a step (%.3g particle-steps/s), "
                "mean dt %.4g s\n",
                secs.size(), tbb::this_task_arena::max_concurrency(), per,
                per > 0 ? double(sim.store().size()) / per : 0.0, dt);
    std::printf("estimate: about %.0f steps and %s of wall time to t = %g s, %.0f MB peak "
                "memory (from the first steps: dt shrinks where the flow speeds up, so more "
                "steps are likely)\n",
                steps, duration(steps * per).c_str(), sim.end_time(), peak_rss_bytes() / 1e6);
}

void print_dag(const Dag& d) {
    std::printf("%s: %zu nodes, %zu edges\n", phase_name(d.phase), d.nodes.size(), d.edges.size());
    for (std::size_t i = 0; i < d.nodes.size(); ++i) {
        std::printf("  %-24s after:", d.nodes[i].name.c_str());
        if (d.preds[i].empty())
            std::printf(" (start)");
        for (const auto& e : d.edges)
            if (e.to == static_cast<int>(i)) {
                std::printf(" %s [", d.nodes[e.from].name.c_str());
                for (std::size_t k = 0; k < e.reasons.size(); ++k)
                    std::printf("%s%s", k ? ", " : "", e.reasons[k].c_str());
                std::printf("]");
            }
        std::printf("\n");
    }
}

void list_modules(const Registry& reg) {
    for (const auto& name : reg.names()) {
        auto m = reg.create(name);
        ParticleStore store;
        Declarations decl(store);
        decl.set_module(name);
        m->declare(decl);
        std::printf("%s (%s): %s\n", name.c_str(), reg.origin(name).c_str(),
                    m->description().c_str());
        for (FieldId f = 0; f < store.field_count(); ++f) {
            const Field& fld = store.field(f);
            if (fld.owner() != name)
                continue;
            std::printf("  field %-16s %-6s%s%s\n", fld.name().c_str(),
                        field_type_name(fld.spec().type), fld.spec().state ? " state" : "",
                        fld.spec().output ? " output" : "");
        }
        for (const auto& n : decl.nodes()) {
            std::printf("  node  %-22s stage %2d %s:", n.name.c_str(), n.stage,
                        n.phases == kBothPhases ? "both"
                        : n.phases == 1         ? "predictor"
                                                : "corrector");
            for (const auto& a : n.access)
                std::printf(" %s %s;", access_name(a.mode), a.resource.c_str());
            std::printf("\n");
        }
    }
}

} // namespace

int main(int argc, char** argv) {
    CLI::App app{
        "sabo: debris flows against sabo dams and piers (WCSPH + HBP + DEM blocks + bonds)"};
    app.require_subcommand(1);
    std::vector<std::string> plugins;
    app.add_option("--plugin", plugins, "Load an out-of-tree module library (repeatable)")
        ->check(CLI::ExistingFile);

    RunOptions opt;
    std::string case_file, out_dir, dot_file;
    std::optional<double> end_time;
    long long max_steps = -1;

    auto* run = app.add_subcommand("run", "Run a case");
    run->add_option("case", case_file, "Case file (TOML)")->required();
    run->add_option("--threads", opt.threads, "Worker threads (0 = all cores, 1 = serial)")
        ->check(CLI::NonNegativeNumber);
    run->add_option("--out", out_dir, "Output folder (default out/<case>)");
    run->add_option("--set", opt.overrides, "Override a case key: key.path=value (repeatable)");
    run->add_option("--end-time", end_time,
                    "Simulated end time in s (overrides case.end_time; 0: set-up and the t = 0 "
                    "outputs only)");
    run->add_option("--steps", max_steps, "Stop after this many steps (of this run)");
    run->add_option("--resume", opt.resume,
                    "Continue from a checkpoint (out/<case>/checkpoint.h5); outputs go on in its "
                    "folder unless --out is given")
        ->check(CLI::ExistingFile);
    run->add_option("--trace", opt.trace, "Write a Chrome trace of node runs to this file");
    run->add_option("--executor", opt.executor, "graph (default) or staged")
        ->check(CLI::IsMember({"graph", "staged"}));
    run->add_flag("--quiet", opt.quiet,
                  "Periodic log lines instead of a progress line; no profile table");
    bool plots = false;
    run->add_flag("--plots", plots,
                  "At the end, draw the series as PNG in OUT/plots (scripts/plot.py, matplotlib) "
                  "and render views of the particles in OUT/views (ParaView's pvpython)");
    bool movie = false;
    run->add_flag("--movie", movie,
                  "At the end, render every snapshot into OUT/movie.gif (ParaView's pvpython)");

    auto* info =
        app.add_subcommand("info", "Particle counts, memory, modules and time-step estimate");
    info->add_option("case", case_file)->required();
    info->add_option("--set", opt.overrides, "Override a case key");
    int calibrate = 10;
    info->add_option("--calibrate", calibrate,
                     "Steps to run (without output, at most 10 s) to estimate the run's steps and "
                     "wall time; 0: none")
        ->check(CLI::NonNegativeNumber);
    info->add_option("--threads", opt.threads, "Worker threads of the calibration (0 = all cores)")
        ->check(CLI::NonNegativeNumber);
    auto* graph = app.add_subcommand("graph", "Print the derived step DAG");
    graph->add_option("case", case_file)->required();
    graph->add_option("--set", opt.overrides, "Override a case key");
    graph->add_option("--dot", dot_file, "Also write Graphviz DOT to this file");
    auto* mods = app.add_subcommand("modules", "List registered modules, their fields and nodes");
    SweepOptions sw;
    auto* swp = app.add_subcommand(
        "sweep", "Run a case for several values of a key, or bisect it against a criterion");
    swp->add_option("case", sw.case_file, "Case file (TOML)")->required();
    swp->add_option("--param", sw.param, "Case key to vary, e.g. bonds.alpha")->required();
    swp->add_option("--values", sw.values, "Comma-separated values: a,b,c");
    swp->add_option("--bisect", sw.bisect, "Bisect between LO:HI");
    swp->add_option("--tol", sw.tol, "Bisection stops when HI - LO <= tol");
    swp->add_option("--criterion", sw.criterion,
                    "Failure criterion on a run.json metric, e.g. 'intact_bond_fraction < 0.9'")
        ->required();
    swp->add_option("--out", sw.out_dir, "Output folder (default out/<case folder>_sweep)");
    swp->add_option("--threads", sw.threads,
                    "Worker threads of each run (0 = the cores divided by --jobs)")
        ->check(CLI::NonNegativeNumber);
    swp->add_option("--jobs", sw.jobs,
                    "Runs at once on this machine (a bisection then evaluates that many points a "
                    "round)")
        ->check(CLI::PositiveNumber);
    swp->add_option("--resume", sw.resume,
                    "Go on with an interrupted sweep in this folder: finished runs are reused");
    swp->add_option("--launcher", sw.launcher,
                    "local (child processes, the default) or slurm (each round one sbatch "
                    "--array job; sabo must be at the same path on the compute nodes)")
        ->check(CLI::IsMember({"local", "slurm"}));
    swp->add_option("--sbatch", sw.sbatch,
                    "Extra sbatch options for every job, e.g. '--partition=long --time=04:00:00'");
    swp->add_option("--retries", sw.retries, "Submit a failed Slurm task again this often [0]")
        ->check(CLI::NonNegativeNumber);
    swp->add_flag("--plots", sw.plots,
                  "Each run with --plots (its plots and views); sweep.html shows each run's view "
                  "at its end side by side");
    swp->add_flag("--dry-run", sw.dry_run,
                  "Print the first round (its job script with --launcher slurm) and stop");
    swp->add_option("--set", sw.overrides, "Override a case key in every run (repeatable)");

    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        return app.exit(e);
    }
    // Log lines go to stderr, so stdout carries only what a command prints (tables, graphs).
    spdlog::set_default_logger(spdlog::stderr_color_mt("sabo"));
    {
        auto f = std::make_unique<spdlog::pattern_formatter>();
        f->add_flag<LevelTag>('*').set_pattern("[%H:%M:%S] %*%v");
        spdlog::set_formatter(std::move(f));
    }

    try {
        Registry reg;
        register_builtin_modules(reg);
        for (const auto& p : plugins)
            reg.load_plugin(p);

        if (*mods) {
            list_modules(reg);
            return 0;
        }
        if (*swp) {
            sw.plugins = plugins;
            return sweep(sw);
        }
        opt.end_time = end_time;
        if (max_steps >= 0)
            opt.max_steps = max_steps;
        opt.out_dir = out_dir;
        if (*info || *graph)
            opt.write_output = false;

        bool interrupted = false;
        in_arena(opt.threads, [&] {
            Simulation sim(reg, Config::load(case_file), opt);
            sim.setup();
            if (*run) {
                interrupted = !sim.run();
                if (plots) {
                    make_run_plots(sim.out_dir());
                    make_run_views(sim.out_dir());
                }
                if (movie)
                    make_run_movie(sim.out_dir());
                if (plots || movie) // report.html again, with the plots, views and movie (or
                                    // why they are missing)
                    write_report(sim.last_summary(), sim.out_dir());
            } else if (*info) {
                const auto& st = sim.store();
                std::printf("case %s (%s)\n", sim.case_name().c_str(), case_file.c_str());
                std::printf("particles: %zu fluid, %zu boundary, %zu block, %zu total\n",
                            st.count(Kind::fluid), st.count(Kind::boundary), st.count(Kind::block),
                            st.size());
                const double per = double(st.bytes()) / double(st.size());
                std::printf("memory: %.1f MB in fields (%.0f B/particle) + cell list and buffers\n",
                            st.bytes() / 1e6, per);
                std::printf("modules:");
                for (const auto& m : sim.modules())
                    std::printf(" %s", m->name().c_str());
                const auto& g = sim.grid().dims();
                std::printf("\ncells: %d x %d x %d of %.4g m\n", g[0], g[1], g[2],
                            sim.grid().cell_size()[0]);
                if (const VerletList* vl = sim.neighbor_list())
                    std::printf("neighbours: lists with a skin of %.4g m (case.neighbor_list), "
                                "rebuilt as particles move; about 4 B per listed neighbour\n",
                                vl->skin());
                const double dt = *sim.global("dt_initial");
                std::printf("initial dt: %.4g s, about %.0f steps to t = %g s\n", dt,
                            sim.end_time() / dt, sim.end_time());
                if (calibrate > 0)
                    print_calibration(sim, calibrate);
            } else {
                print_dag(sim.dag(Phase::predictor));
                print_dag(sim.dag(Phase::corrector));
                if (!dot_file.empty()) {
                    std::ofstream o(dot_file);
                    o << to_dot(sim.dag(Phase::predictor)) << to_dot(sim.dag(Phase::corrector));
                }
            }
        });
        if (interrupted)
            return 128 + stop_signal(); // the shell's convention: 130 for SIGINT, 143 SIGTERM
    } catch (const std::exception& e) {
        // The last line, as scripts read it: "sabo: error: <what>" (no time stamp).
        spdlog::set_pattern("sabo: %^%l%$: %v");
        log::error("{}", e.what());
        return 1;
    }
    return 0;
}
