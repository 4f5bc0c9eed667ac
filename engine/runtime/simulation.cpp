// The simulation driver (see simulation.hpp).
#include "runtime/simulation.hpp"

#include "core/log.hpp"
#include "runtime/signals.hpp"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <functional>
#include <numeric>
#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace sabo {

namespace {
const std::vector<std::string> kDefaultModules = {"sph",        "boundary", "hbp",
                                                  "symplectic", "cfl",      "probes"};

std::string hms(double s) {
    if (!std::isfinite(s) || s < 0)
        return "--:--:--";
    const long t = static_cast<long>(s + 0.5);
    char b[32];
    std::snprintf(b, sizeof b, "%02ld:%02ld:%02ld", t / 3600, (t / 60) % 60, t % 60);
    return b;
}

/// Gives the heap's free pages back to the system. Set-up frees much (particle fields grown by
/// doubling, then shrunk; module scratch); glibc keeps freed pages below the top of the heap
/// resident, 1.5 MB on the benchmark dam break, which would count against the run's memory
/// for its whole length.
void release_free_heap() {
#if defined(__GLIBC__)
    malloc_trim(0);
#endif
}
} // namespace

Simulation::Simulation(const Registry& registry, Config config, RunOptions options)
    : registry_(registry), config_(std::move(config)), options_(std::move(options)),
      profiler_(!options_.trace.empty()) {}

Simulation::~Simulation() = default;

double Simulation::param(const std::string& name) const {
    auto it = params_.find(name);
    if (it == params_.end())
        throw Error("parameter '" + name + "' was not set by any module");
    return it->second;
}

DtLimit& Simulation::add_dt_limit(const std::string& term) {
    if (!dt_limits_.emplace(term, DtLimit{}).second)
        throw Error("time-step limit '" + term + "' is registered twice");
    return dt_limits_.at(term);
}

void Simulation::read_engine_keys(Section root) {
    Section c = root.table("case");
    std::string stem = std::filesystem::path(config_.file()).parent_path().filename().string();
    if (stem.empty() || stem == ".")
        stem = std::filesystem::path(config_.file()).stem().string();
    case_name_ = c.string("name", stem);
    end_time_ = c.number("end_time");
    if (options_.end_time)
        end_time_ = *options_.end_time; // before the defaults that derive from it
    if (!(end_time_ > 0) || !std::isfinite(end_time_))
        c.fail("end_time", "must be finite and > 0");
    output_interval_ = c.number("output_interval", end_time_ / 20);
    if (!(output_interval_ > 0))
        c.fail("output_interval", "must be > 0");
    sample_interval_ = c.number("sample_interval", std::min(output_interval_, end_time_ / 100));
    if (!(sample_interval_ > 0))
        c.fail("sample_interval", "must be > 0");
    sort_interval_ = c.integer("sort_interval", 10);
    if (sort_interval_ < 1)
        c.fail("sort_interval", "must be >= 1");
    const auto names = c.strings("modules", kDefaultModules);

    Section d = root.table("domain");
    domain_.lo = d.vec3("min");
    domain_.hi = d.vec3("max");
    domain_.periodic = d.bool3("periodic", {false, false, false});
    for (int a = 0; a < 3; ++a)
        if (!(domain_.hi[a] > domain_.lo[a]))
            d.fail("max", "must be greater than domain.min on every axis");

    for (const auto& n : names) {
        try {
            modules_.push_back(registry_.create(n));
        } catch (const Error& e) {
            c.fail("modules", e.what());
        }
    }
    order_modules(c);
}

void Simulation::order_modules(Section c) {
    // Dependencies first, otherwise the case's order: repeatedly take the first module whose
    // dependencies are all placed.
    std::set<std::string> present;
    for (const auto& m : modules_) {
        if (!present.insert(m->name()).second)
            c.fail("modules", "lists '" + m->name() + "' twice");
    }
    for (const auto& m : modules_)
        for (const auto& d : m->dependencies())
            if (!present.count(d))
                c.fail("modules", "module '" + m->name() + "' needs module '" + d +
                                      "': add it to case.modules");
    std::vector<std::unique_ptr<Module>> ordered;
    std::set<std::string> placed;
    while (!modules_.empty()) {
        auto it = std::find_if(modules_.begin(), modules_.end(), [&](const auto& m) {
            for (const auto& d : m->dependencies())
                if (!placed.count(d))
                    return false;
            return true;
        });
        if (it == modules_.end())
            c.fail("modules",
                   "module dependencies form a cycle (through '" + modules_.front()->name() + "')");
        placed.insert((*it)->name());
        ordered.push_back(std::move(*it));
        modules_.erase(it);
    }
    modules_ = std::move(ordered);
}

void Simulation::setup() {
    for (const auto& o : options_.overrides)
        config_.set(o);
    Section root = config_.root();
    read_engine_keys(root);
    for (auto& m : modules_)
        m->configure(*this, root);
    if (!(radius_ > 0))
        throw Error(config_.file() + ": no enabled module sets an interaction radius");
    grid_ = CellGrid(domain_, radius_);

    decl_.set_module("cells");
    decl_.node("bin", stage::kNeighbors)
        .reads(field_res("position"))
        .reads(field_res("kind"))
        .writes(struct_res("cell_list"))
        .body = [this](NodeContext& c) {
        cells_.build(grid_, c.read<Vec3d>(store_.position_field()),
                     c.read<std::uint8_t>(store_.kind_field()));
    };
    for (auto& m : modules_) {
        decl_.set_module(m->name());
        m->declare(decl_);
    }
    store_.drop_unconsumed();
    for (auto& m : modules_)
        m->create_particles(*this);
    for (auto& m : modules_)
        m->resolve_overlaps(*this);
    config_.check_unused();
    if (store_.size() == 0)
        throw Error(config_.file() + ": the case creates no particles");
    for (Kind k : {Kind::fluid, Kind::boundary, Kind::block})
        initial_counts_[k] = store_.count(k);
    for (auto& m : modules_)
        m->initialize(*this);

    dt_initial_ = std::numeric_limits<double>::infinity();
    for (auto& m : modules_)
        dt_initial_ = std::min(dt_initial_, m->initial_dt(*this));
    if (!std::isfinite(dt_initial_) || !(dt_initial_ > 0))
        throw Error(config_.file() + ": no enabled module gives an initial time step");
    dt_ = dt_initial_;
    store_.shrink_to_fit(); // the particle count is known now: fields hold exactly it
    release_free_heap();
    global("dt_initial") = dt_initial_;
    global("dt_next") = dt_initial_;
    build_graphs();
}

std::size_t Simulation::remove_particles(const std::function<bool(Index)>& drop) {
    std::vector<Index> keep;
    keep.reserve(store_.size());
    for (Index i = 0; i < store_.size(); ++i)
        if (!drop(i))
            keep.push_back(i);
    const std::size_t removed = store_.size() - keep.size();
    if (removed)
        store_.permute(keep, keep.size());
    return removed;
}

void Simulation::build_graphs() {
    specs_ = decl_.nodes();
    std::set<std::string> external = decl_.external();
    external.insert(global_res("dt"));
    external.insert(global_res("time"));
    external.insert(global_res("dt_initial"));
    check_reads(specs_, external);
    for (Phase p : {Phase::predictor, Phase::corrector})
        programs_.push_back(
            std::make_unique<PhaseProgram>(derive_dag(specs_, p), specs_, store_, &profiler_));
    for (auto& p : programs_) {
        if (options_.executor == "staged")
            staged_.push_back(std::make_unique<StagedExecutor>(*p));
        else if (options_.executor == "graph")
            graphs_.push_back(std::make_unique<StepGraph>(*p));
        else
            throw Error("--executor '" + options_.executor + "': expected graph or staged");
    }
}

void Simulation::resort() {
    const std::int64_t t0 = now_ns();
    cells_.build(grid_, store_.positions(), store_.kinds());
    const std::size_t keep = cells_.binned();
    excluded_ += store_.size() - keep;
    store_.permute(cells_.order(), keep);
    profiler_.record_engine("engine.sort", t0, now_ns());
}

void Simulation::one_step() {
    const std::int64_t t0 = now_ns();
    if (step_ % sort_interval_ == 0)
        resort();
    dt_ = std::min(dt_, end_time_ - time_);
    global("dt") = dt_;
    global("time") = time_;
    global("dt_next") = std::numeric_limits<double>::infinity();
    StepInfo info{Phase::predictor, time_, dt_, step_};
    for (int k = 0; k < 2; ++k) {
        info.phase = k == 0 ? Phase::predictor : Phase::corrector;
        if (graphs_.empty())
            staged_[k]->run(info);
        else
            graphs_[k]->run(info);
    }
    time_ += dt_;
    ++step_;
    const double next = global("dt_next");
    if (std::isfinite(next))
        dt_ = next;
    step_ns_ += now_ns() - t0;
    particle_steps_ += static_cast<double>(store_.size());
}

double Simulation::advance(std::int64_t n) {
    const std::int64_t s0 = step_ns_;
    for (std::int64_t i = 0; i < n && time_ < end_time_; ++i)
        one_step();
    return (step_ns_ - s0) * 1e-9;
}

Snapshot Simulation::make_snapshot() {
    const std::int64_t t0 = now_ns();
    Snapshot s;
    s.time = time_;
    s.index = snapshot_index_++;
    // The rows to write: every particle but the excluded ones (which the next re-sort drops).
    // The copies below run in parallel: the step waits for them, the writer thread does the rest.
    const auto kinds = store_.kinds();
    const std::size_t excluded = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, store_.size(), 1 << 14), std::size_t(0),
        [&](const tbb::blocked_range<std::size_t>& r, std::size_t c) {
            for (std::size_t i = r.begin(); i < r.end(); ++i)
                c += kinds[i] == static_cast<std::uint8_t>(Kind::excluded);
            return c;
        },
        std::plus<>());
    std::vector<Index> rows(store_.size() - excluded);
    if (excluded == 0) {
        std::iota(rows.begin(), rows.end(), Index(0));
    } else {
        std::size_t k = 0;
        for (std::size_t i = 0; i < store_.size(); ++i)
            if (kinds[i] != static_cast<std::uint8_t>(Kind::excluded))
                rows[k++] = static_cast<Index>(i);
    }
    const std::size_t n = rows.size();
    auto parallel_rows = [n](auto&& f) {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1 << 14),
                          [&](const tbb::blocked_range<std::size_t>& r) {
                              for (std::size_t k = r.begin(); k < r.end(); ++k)
                                  f(k);
                          });
    };

    auto add = [&](const std::string& name, FieldType t, std::size_t comps) -> std::byte* {
        SnapshotArray a;
        a.name = name;
        a.type = t;
        a.rows = n;
        a.comps = comps;
        a.data.resize(n * comps * field_type_size(t));
        s.arrays.push_back(std::move(a));
        return s.arrays.back().data.data();
    };
    // Vectors are written as N x 3 float64 whatever their storage precision.
    auto copy_vec3 = [&](auto v, const std::string& name) {
        auto* d = reinterpret_cast<double*>(add(name, FieldType::f64, 3));
        parallel_rows([&](std::size_t k) {
            for (int c = 0; c < 3; ++c)
                d[3 * k + c] = static_cast<double>(v[rows[k]][c]);
        });
    };
    auto copy_field = [&](const Field& f, const std::string& name) {
        const std::byte* src = f.raw();
        switch (f.spec().type) {
        case FieldType::vec3f:
            copy_vec3(f.as<Vec3f>(), name);
            break;
        case FieldType::vec3d:
            copy_vec3(f.as<Vec3d>(), name);
            break;
        default: {
            const std::size_t es = f.element_size();
            std::byte* d = add(name, f.spec().type, 1);
            parallel_rows([&](std::size_t k) {
                std::memcpy(d + k * es, src + std::size_t(rows[k]) * es, es);
            });
        }
        }
    };
    {
        // Stored in 32 bits, written as uint64 (DESIGN.md's snapshot schema).
        const auto ids = store_.get<ParticleId>(store_.id_field());
        auto* d = reinterpret_cast<std::uint64_t*>(add("id", FieldType::u64, 1));
        parallel_rows([&](std::size_t k) { d[k] = ids[rows[k]]; });
    }
    copy_field(store_.field(store_.kind_field()), "kind");
    if (store_.has("block_id")) {
        copy_field(store_.field(store_.id("block_id")), "block_id");
    } else {
        auto* d = reinterpret_cast<std::int32_t*>(add("block_id", FieldType::i32, 1));
        std::fill(d, d + n, -1);
    }
    copy_field(store_.field(store_.position_field()), "position");
    for (FieldId f = 0; f < store_.field_count(); ++f) {
        const Field& fld = store_.field(f);
        if (!fld.spec().output || f == store_.id_field() || f == store_.kind_field() ||
            f == store_.position_field() || fld.name() == "block_id")
            continue;
        copy_field(fld, fld.spec().output_name.empty() ? fld.name() : fld.spec().output_name);
    }
    auto* conn = reinterpret_cast<std::int32_t*>(add("connectivity", FieldType::i32, 1));
    parallel_rows([&](std::size_t k) { conn[k] = static_cast<std::int32_t>(k); });
    profiler_.record_engine("engine.snapshot_copy", t0, now_ns());
    return s;
}

void Simulation::output() {
    if (writer_)
        writer_->submit(make_snapshot());
    last_output_time_ = time_;
    next_output_ += output_interval_;
    while (next_output_ <= time_ + 1e-12)
        next_output_ += output_interval_;
}

void Simulation::progress(bool force) {
    const std::int64_t now = now_ns();
    const double wall = (now - wall_start_) * 1e-9;
    const double rate = step_ns_ > 0 ? particle_steps_ / (step_ns_ * 1e-9) : 0;
    const double eta = time_ > 0 ? wall * (end_time_ - time_) / time_ : NAN;
    char line[200];
    std::snprintf(line, sizeof line,
                  "t = %.4f / %.4f s  step %lld  dt %.3e s  %.3g particles/s  ETA %s", time_,
                  end_time_, static_cast<long long>(step_), dt_, rate, hms(eta).c_str());
    if (tty_ && !options_.quiet) {
        if (force || now - last_progress_ > 250'000'000) {
            std::fprintf(stderr, "\r%s   ", line);
            if (force)
                std::fprintf(stderr, "\n");
            last_progress_ = now;
        }
    } else if (force || time_ >= last_progress_report_time_ + end_time_ / 10) {
        log::info("{}", line);
        last_progress_report_time_ = time_;
    }
}

toml::table Simulation::summary(const std::string& status, const std::string& reason) const {
    toml::table t;
    t.insert("status", status);
    if (!reason.empty())
        t.insert("reason", reason);
    t.insert("case", case_name_);
    t.insert("case_file", config_.file());
    t.insert("parameters", config_.table());
    t.insert("build", toml::table{{"version", SABO_VERSION},
                                  {"type", SABO_BUILD_TYPE},
                                  {"compiler", SABO_COMPILER}});
    t.insert("threads", tbb::this_task_arena::max_concurrency());
    t.insert("executor", options_.executor);
    toml::table parts, initial;
    const char* names[] = {"fluid", "boundary", "block"};
    std::size_t total = 0;
    for (Kind k : {Kind::fluid, Kind::boundary, Kind::block}) {
        const std::size_t c = store_.count(k);
        total += c;
        parts.insert(names[static_cast<int>(k)], static_cast<std::int64_t>(c));
        initial.insert(
            names[static_cast<int>(k)],
            static_cast<std::int64_t>(initial_counts_.count(k) ? initial_counts_.at(k) : 0));
    }
    parts.insert("total", static_cast<std::int64_t>(total));
    t.insert("particles", std::move(parts));
    t.insert("initial_particles", std::move(initial));
    t.insert("excluded_particles",
             static_cast<std::int64_t>(excluded_ + store_.count(Kind::excluded)));
    t.insert("steps", step_);
    t.insert("simulated_time", time_);
    t.insert("dt_initial", dt_initial_);
    t.insert("wall_time", (now_ns() - wall_start_) * 1e-9);
    t.insert("stepping_time", step_ns_ * 1e-9);
    t.insert("particle_steps_per_second", step_ns_ > 0 ? particle_steps_ / (step_ns_ * 1e-9) : 0.0);
    t.insert("peak_rss_bytes", static_cast<std::int64_t>(peak_rss_bytes()));
    t.insert("profile", profiler_.summary(step_ns_));
    toml::table metrics;
    for (const auto& m : modules_)
        m->report(*this, metrics);
    t.insert("metrics", std::move(metrics));
    return t;
}

void Simulation::write_run_json(const std::string& status, const std::string& reason) {
    if (!options_.write_output)
        return;
    write_file_atomic(out_dir_ / "run.json", to_json(summary(status, reason)));
}

bool Simulation::run() {
    install_stop_handlers();
    out_dir_ =
        options_.out_dir.empty() ? std::filesystem::path("out") / case_name_ : options_.out_dir;
    wall_start_ = now_ns();
    tty_ = isatty(2);
    if (options_.write_output) {
        std::filesystem::create_directories(out_dir_);
        writer_ = std::make_unique<SnapshotWriter>(out_dir_);
    }
    log::info("case '{}': {} particles ({} fluid, {} boundary, {} block), {} threads, executor {}, "
              "output in {}",
              case_name_, store_.size(), store_.count(Kind::fluid), store_.count(Kind::boundary),
              store_.count(Kind::block), tbb::this_task_arena::max_concurrency(), options_.executor,
              out_dir_.string());
    try {
        for (auto& m : modules_)
            m->sample(*this);
        next_sample_ = sample_interval_;
        output();
        // Round-off allowances relative to each interval (one relative to the end time would
        // swallow whole intervals when the end is far away, as in a benchmark's open end).
        const double eps = 1e-9 * end_time_;
        const double eps_sample = 1e-9 * sample_interval_, eps_output = 1e-9 * output_interval_;
        while (time_ < end_time_ - eps && (!options_.max_steps || step_ < *options_.max_steps) &&
               stop_signal() == 0) {
            one_step();
            if (time_ >= next_sample_ - eps_sample) {
                for (auto& m : modules_)
                    m->sample(*this);
                while (next_sample_ <= time_ + eps_sample)
                    next_sample_ += sample_interval_;
            }
            if (time_ >= next_output_ - eps_output)
                output();
            progress(false);
        }
        if (last_output_time_ < time_)
            output();
        progress(true);
        if (writer_)
            writer_->flush();
    } catch (const std::exception& e) {
        if (tty_ && !options_.quiet)
            std::fprintf(stderr, "\n");
        try {
            if (writer_)
                writer_->flush();
        } catch (...) {
        }
        write_run_json("failed", e.what());
        throw;
    }
    if (!options_.trace.empty())
        profiler_.write_trace(options_.trace);
    if (!options_.quiet)
        std::printf("%s", profiler_.table(step_ns_).c_str());
    if (const int sig = stop_signal()) {
        const std::string why = std::string(sig == SIGINT ? "SIGINT" : "SIGTERM") +
                                " at t = " + std::to_string(time_) + " s, step " +
                                std::to_string(step_);
        write_run_json("interrupted", why);
        log::warn("interrupted by {}; outputs so far are complete, see {}", why,
                  (out_dir_ / "run.json").string());
        return false;
    }
    write_run_json("completed", "");
    log::info("done: {} steps, {:.4f} s simulated, {:.1f} s wall, {:.3g} particle-steps/s; see {}",
              step_, time_, (now_ns() - wall_start_) * 1e-9,
              step_ns_ > 0 ? particle_steps_ / (step_ns_ * 1e-9) : 0.0,
              (out_dir_ / "run.json").string());
    return true;
}

} // namespace sabo
