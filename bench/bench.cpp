// sabo_bench: fixed-step throughput of a case at thread counts 1..cores (or a given list), with
// per-node times, so a many-core run shows which node stops scaling. Writes JSON and a table.
//
// Each thread count runs in a child process of the bench (its own memory figures): set-up,
// warm-up steps, then `repeat` timed segments of `steps` steps; the figures are the median
// segment's, and the parent prints a summary with the parallel efficiency. Memory is the
// steady-state peak (the peak resident set is reset after the warm-up, so set-up transients do
// not count), per particle, with and without the process's resident size before the case was
// read (shared libraries: about 12 MB). Candidates and neighbours per fluid particle come from a
// counting pass over the final cell list, not from the timed steps. --output-interval also times
// the whole run loop with snapshots written at that simulated interval against the same loop
// without output.
#include "app/process.hpp"
#include "core/log.hpp"
#include "neighbor/pair_loop.hpp"
#include "runtime/simulation.hpp"

#include <CLI/CLI.hpp>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/global_control.h>
#include <tbb/info.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <unistd.h>

using namespace sabo;

namespace {

/// Current and peak resident set (VmRSS, VmHWM) in bytes, from /proc/self/status.
std::pair<std::size_t, std::size_t> rss_now_and_peak() {
    std::ifstream f("/proc/self/status");
    std::string line;
    std::size_t rss = 0, hwm = 0;
    while (std::getline(f, line)) {
        if (line.rfind("VmRSS:", 0) == 0)
            rss = std::stoull(line.substr(6)) * 1024;
        if (line.rfind("VmHWM:", 0) == 0)
            hwm = std::stoull(line.substr(6)) * 1024;
    }
    return {rss, hwm};
}

/// Resets the peak resident set to the current one (Linux: "5" to clear_refs). False where
/// the kernel does not allow it; the peak then includes the set-up.
bool reset_peak_rss() {
    std::ofstream f("/proc/self/clear_refs");
    f << "5";
    f.flush();
    return static_cast<bool>(f);
}

struct NeighbourCounts {
    double candidates = 0, neighbours = 0; ///< per fluid particle
};

/// Counts, for every fluid particle, the candidates the force pass tests (particles of the
/// adjacent cells that survive the cell-box test) and its neighbours within the kernel support.
NeighbourCounts count_neighbours(const Simulation& sim) {
    const CellList& cl = sim.cells();
    const auto kind = sim.store().kinds();
    const float r2max = static_cast<float>(std::pow(2.0 * sim.param("h"), 2));
    const Vec3d size = cl.grid().cell_size();
    const auto order = cl.order();
    const float* const off[3] = {cl.offsets(0), cl.offsets(1), cl.offsets(2)};
    struct Sum {
        double cand = 0, nb = 0, n = 0;
    };
    tbb::enumerable_thread_specific<Sum> sums;
    tbb::parallel_for(std::size_t(0), cl.cells(), [&](std::size_t c) {
        if (cl.cell_begin(c) == cl.cell_end(c))
            return;
        AdjacentCell adj[27];
        const int na = cl.adjacent(c, adj);
        Sum& s = sums.local();
        for (std::uint32_t a = cl.cell_begin(c); a < cl.cell_end(c); ++a) {
            if (kind[order[a]] != static_cast<std::uint8_t>(Kind::fluid))
                continue;
            const float o[3] = {off[0][a], off[1][a], off[2][a]};
            s.n += 1;
            for (int k = 0; k < na; ++k) {
                if (pair_loop_detail::box_distance2(o, adj[k], size) >= r2max)
                    continue;
                s.cand += adj[k].e - adj[k].b;
                for (std::uint32_t b = adj[k].b; b < adj[k].e; ++b) {
                    float x, y, z, r2;
                    pair_loop_detail::offset_dx(o, off, b, adj[k].d, x, y, z, r2);
                    s.nb += (r2 < r2max && b != a);
                }
            }
        }
    });
    Sum t;
    for (const Sum& s : sums) {
        t.cand += s.cand;
        t.nb += s.nb;
        t.n += s.n;
    }
    return {t.n > 0 ? t.cand / t.n : 0, t.n > 0 ? t.nb / t.n : 0};
}

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0 : v[v.size() / 2];
}

} // namespace

int main(int argc, char** argv) {
    CLI::App app{"sabo_bench: particle-steps per second of a case, per thread count and per node"};
    std::string case_file, json_file, executor = "graph";
    std::vector<std::string> sets;
    std::vector<int> threads;
    long long steps = 20, warmup = 3;
    int repeat = 3;
    double output_interval = 0;
    app.add_option("case", case_file, "Case file")->required();
    app.add_option("--steps", steps, "Timed steps per segment");
    app.add_option("--repeat", repeat, "Timed segments per thread count (the median is reported)")
        ->check(CLI::PositiveNumber);
    app.add_option("--warmup", warmup, "Untimed steps before timing");
    app.add_option("--threads", threads, "Thread counts (default 1..cores)")->delimiter(',');
    app.add_option("--set", sets, "Override a case key");
    app.add_option("--executor", executor, "graph or staged")
        ->check(CLI::IsMember({"graph", "staged"}));
    app.add_option("--output-interval", output_interval,
                   "Also time the run loop (warmup + steps steps, `repeat` alternating pairs, the "
                   "fastest of each) with a snapshot every this many simulated seconds against "
                   "the same loop without output");
    app.add_option("--json", json_file, "Write results as JSON here");
    std::string result_toml; // child mode: one thread count, its result table written here
    app.add_option("--result-toml", result_toml)->group("");
    CLI11_PARSE(app, argc, argv);
    if (threads.empty())
        for (int t = 1; t <= tbb::info::default_concurrency(); ++t)
            threads.push_back(t);
    spdlog::set_level(spdlog::level::warn);

    if (result_toml.empty()) {
        // Parent: each thread count in its own process, so that its memory figures are its
        // own (a second simulation in one process inherits the first's heap layout: +7 MB).
        std::printf("case %s, %d x %lld steps after %lld warm-up (median segment), executor %s\n",
                    case_file.c_str(), repeat, steps, warmup, executor.c_str());
        std::fflush(stdout);
        toml::array results;
        double base = 0;
        const auto tmp =
            std::filesystem::temp_directory_path() / ("sabo_bench_" + std::to_string(::getpid()));
        std::filesystem::create_directories(tmp);
        for (int n : threads) {
            std::vector<std::string> args{self_exe(),   case_file,
                                          "--steps",    std::to_string(steps),
                                          "--repeat",   std::to_string(repeat),
                                          "--warmup",   std::to_string(warmup),
                                          "--threads",  std::to_string(n),
                                          "--executor", executor};
            for (const auto& s : sets)
                args.insert(args.end(), {"--set", s});
            if (output_interval > 0)
                args.insert(args.end(), {"--output-interval", std::to_string(output_interval)});
            const auto res = tmp / ("threads_" + std::to_string(n) + ".toml");
            const auto log = tmp / ("threads_" + std::to_string(n) + ".log");
            args.insert(args.end(), {"--result-toml", res.string()});
            const int rc = run_child(args, log);
            std::ifstream in(log);
            std::printf("%s", std::string(std::istreambuf_iterator<char>(in), {}).c_str());
            std::fflush(stdout);
            if (rc != 0) {
                std::fprintf(stderr, "sabo_bench: the run with %d threads failed (exit %d)\n", n,
                             rc);
                std::filesystem::remove_all(tmp);
                return 1;
            }
            toml::table r = toml::parse_file(res.string());
            const double pss = r["particle_steps_per_second"].value_or(0.0);
            if (n == threads.front())
                base = pss / n;
            r.insert_or_assign("parallel_efficiency", pss / (base * n));
            results.push_back(std::move(r));
        }
        std::filesystem::remove_all(tmp);
        std::printf("\nthreads  particle-steps/s  fluid p-steps/s  efficiency  steady peak RSS  "
                    "B/particle  above libraries\n");
        for (const auto& e : results) {
            const toml::table& r = *e.as_table();
            std::printf("%7lld  %16.4g  %15.4g  %10.2f  %12.1f MB  %10.0f  %15.0f\n",
                        static_cast<long long>(r["threads"].value_or(0)),
                        r["particle_steps_per_second"].value_or(0.0),
                        r["fluid_particle_steps_per_second"].value_or(0.0),
                        r["parallel_efficiency"].value_or(0.0),
                        r["steady_peak_rss_bytes"].value_or(0.0) / 1e6,
                        r["bytes_per_particle"].value_or(0.0),
                        r["bytes_per_particle_above_libraries"].value_or(0.0));
        }
        if (!json_file.empty()) {
            toml::table out{
                {"case", case_file}, {"executor", executor}, {"results", std::move(results)}};
            write_file_atomic(json_file, to_json(out));
            std::printf("\nwrote %s\n", json_file.c_str());
        }
        return 0;
    }
    if (threads.size() != 1) {
        std::fprintf(stderr, "sabo_bench: --result-toml takes one thread count\n");
        return 2;
    }
    const std::size_t rss_base = rss_now_and_peak().first; // libraries, before any case

    try {
        Registry reg;
        register_builtin_modules(reg);
        const int n = threads.front();
        {
            tbb::global_control gc(tbb::global_control::max_allowed_parallelism,
                                   static_cast<std::size_t>(n));
            tbb::task_arena arena(n);
            toml::table r;
            arena.execute([&] {
                RunOptions opt;
                opt.overrides = sets;
                opt.write_output = false;
                opt.executor = executor;
                opt.end_time = 1e9;
                Simulation sim(reg, Config::load(case_file), opt);
                sim.setup();
                sim.advance(warmup);
                const bool reset = reset_peak_rss();
                // Per-node times are over all segments; throughput is the median segment's.
                std::vector<double> seg;
                sim.profiler().reset();
                for (int k = 0; k < repeat; ++k)
                    seg.push_back(sim.advance(steps));
                const double secs = median(seg);
                double all_secs = 0;
                for (double s : seg)
                    all_secs += s;
                const double all_steps = double(steps) * repeat;
                const auto [rss, peak] = rss_now_and_peak();
                const double np = static_cast<double>(sim.store().size());
                const double nf = static_cast<double>(sim.store().count(Kind::fluid));
                const double pss = np * double(steps) / secs;
                const NeighbourCounts nc = count_neighbours(sim);
                r.insert("threads", n);
                r.insert("particles", static_cast<std::int64_t>(np));
                r.insert("fluid_particles", static_cast<std::int64_t>(nf));
                r.insert("steps", steps);
                r.insert("repeat", repeat);
                r.insert("seconds", secs);
                toml::array all;
                for (double s : seg)
                    all.push_back(s);
                r.insert("segment_seconds", std::move(all));
                r.insert("particle_steps_per_second", pss);
                r.insert("fluid_particle_steps_per_second", nf * double(steps) / secs);
                r.insert("steady_peak_rss_bytes", static_cast<std::int64_t>(peak));
                r.insert("peak_rss_includes_setup", !reset);
                r.insert("rss_before_case_bytes", static_cast<std::int64_t>(rss_base));
                r.insert("bytes_per_particle", double(peak) / np);
                r.insert("bytes_per_particle_above_libraries", double(peak - rss_base) / np);
                r.insert("candidates_per_fluid_particle", nc.candidates);
                r.insert("neighbours_per_fluid_particle", nc.neighbours);
                toml::table nodes;
                for (const auto& s : sim.profiler().stats()) {
                    if (!s.calls)
                        continue;
                    const double t = s.total_ns * 1e-9;
                    nodes.insert(s.name, toml::table{{"calls", s.calls},
                                                     {"total_s", t},
                                                     {"ms_per_step", 1e3 * t / all_steps},
                                                     {"share", t / all_secs},
                                                     {"particle_steps_per_second",
                                                      t > 0 ? np * all_steps / t : 0.0}});
                }
                std::printf("\nthreads %d: %.0f particles (%.0f fluid), median %.3f s for %lld "
                            "steps (segments:",
                            n, np, nf, secs, steps);
                for (double s : seg)
                    std::printf(" %.3f", s);
                std::printf(")\n  total %.4g particle-steps/s (fluid %.4g)\n", pss,
                            nf * double(steps) / secs);
                std::printf("  steady peak RSS %.1f MB: %.0f B/particle, %.0f B/particle above "
                            "the %.1f MB before the case%s\n",
                            peak / 1e6, double(peak) / np, double(peak - rss_base) / np,
                            rss_base / 1e6, reset ? "" : " (peak includes set-up)");
                std::printf("  per fluid particle: %.0f candidates, %.1f neighbours\n",
                            nc.candidates, nc.neighbours);
                std::printf(
                    "%s", sim.profiler().table(static_cast<std::int64_t>(all_secs * 1e9)).c_str());
                r.insert("nodes", std::move(nodes));

                if (output_interval > 0) {
                    // The whole run loop (samples, probes, progress) for warmup + steps steps,
                    // without output and with a snapshot every output_interval.
                    auto loop = [&](bool output) {
                        RunOptions o = opt;
                        o.end_time.reset();
                        o.max_steps = warmup + steps;
                        o.quiet = true;
                        o.write_output = output;
                        const auto dir = std::filesystem::temp_directory_path() /
                                         ("sabo_bench_out_" + std::to_string(::getpid()));
                        o.out_dir = dir;
                        o.overrides.push_back("case.output_interval=" +
                                              std::to_string(output_interval));
                        o.overrides.push_back("case.end_time=1e9");
                        Simulation s2(reg, Config::load(case_file), o);
                        s2.setup();
                        const auto t0 = std::chrono::steady_clock::now();
                        s2.run();
                        const double w =
                            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
                                .count();
                        std::size_t files = 0;
                        if (output)
                            for (const auto& e : std::filesystem::directory_iterator(dir))
                                files += e.path().extension() == ".h5";
                        std::filesystem::remove_all(dir);
                        return std::pair<double, std::size_t>{w, files};
                    };
                    // Alternating pairs, `repeat` of them; the fastest of each kind (the
                    // machine's noise only ever adds time).
                    double w0 = 1e300, w1 = 1e300;
                    std::size_t f1 = 0;
                    for (int k = 0; k < repeat; ++k) {
                        w0 = std::min(w0, loop(false).first);
                        const auto [w, f] = loop(true);
                        w1 = std::min(w1, w);
                        f1 = f;
                    }
                    const double drop = 1.0 - w0 / w1;
                    std::printf("  run loop, %lld steps: %.3f s without output, %.3f s with %zu "
                                "snapshots (every %g s): throughput %.1f %% lower\n",
                                warmup + steps, w0, w1, f1, output_interval, 100 * drop);
                    r.insert("output", toml::table{{"interval", output_interval},
                                                   {"snapshots", static_cast<std::int64_t>(f1)},
                                                   {"seconds_without", w0},
                                                   {"seconds_with", w1},
                                                   {"throughput_drop", drop}});
                }
            });
            std::ostringstream o;
            o << r << "\n";
            write_file_atomic(result_toml, o.str());
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "sabo_bench: error: %s\n", e.what());
        return 1;
    }
    return 0;
}
