// The simulation driver (see simulation.hpp).
#include "runtime/simulation.hpp"

#include "core/log.hpp"
#include "graph/fuse.hpp"
#include "io/checkpoint.hpp"
#include "io/report.hpp"
#include "runtime/signals.hpp"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <functional>
#include <numeric>
#include <sstream>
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

Shared<DtLimit> Simulation::add_dt_limit(const std::string& term) {
    if (!dt_limits_.emplace(term, DtLimit{}).second)
        throw Error("time-step limit '" + term + "' is registered twice");
    return {global_res("dt_limit." + term), dt_limits_.at(term)};
}

std::vector<std::pair<std::string, Shared<const DtLimit>>> Simulation::dt_limits() const {
    std::vector<std::pair<std::string, Shared<const DtLimit>>> all;
    for (const auto& [term, lim] : dt_limits_)
        all.push_back({term, {global_res("dt_limit." + term), lim}});
    return all;
}

void Simulation::read_engine_keys(Section root) {
    Section c = root.table("case");
    std::string stem = std::filesystem::path(config_.file()).parent_path().filename().string();
    if (stem.empty() || stem == ".")
        stem = std::filesystem::path(config_.file()).stem().string();
    case_name_ = c.string("name", stem);
    end_time_ = c.number("end_time", Range::gt(0).because("s"));
    // --end-time before the defaults that derive from it; 0 (set-up and the t = 0 outputs
    // only) keeps the case's for them.
    if (options_.end_time) {
        if (!(*options_.end_time >= 0) || !std::isfinite(*options_.end_time))
            throw Error("--end-time: must be finite and >= 0");
        if (*options_.end_time > 0)
            end_time_ = *options_.end_time;
    }
    output_interval_ = c.number("output_interval", Range::gt(0).because("s"), end_time_ / 20);
    sample_interval_ = c.number("sample_interval", Range::gt(0).because("s"),
                                std::min(output_interval_, end_time_ / 100));
    if (options_.end_time && *options_.end_time == 0)
        end_time_ = 0;
    // Checkpoints: every checkpoint_interval of simulated time (0: none) and every
    // checkpoint_wall_interval of wall time (default 30 min; 0: none), and always when the
    // run stops (end, --steps, SIGINT/SIGTERM).
    checkpoint_interval_ =
        c.number("checkpoint_interval", Range::ge(0).because("simulated seconds; 0 for none"), 0.0);
    checkpoint_wall_interval_ = c.number("checkpoint_wall_interval",
                                         Range::ge(0).because("wall seconds; 0 for none"), 1800.0);
    sort_interval_ = c.integer("sort_interval", Range::ge(1).because("steps"), 10);
    max_particles_ =
        c.number("max_particles", Range::ge(0).because("0: as many as fit in memory"), 0.0);
    max_excluded_fraction_ = c.number("max_excluded_fraction", Range::ge(0).le(1), 0.1);
    // Snapshots during the run are copied and written beside the step (true), or written from
    // the particles while the step waits (false: no copy, the memory of a case that must fit).
    output_overlap_ = c.boolean("output_overlap", true);
    // Pair nodes that can share a candidate search run as one node (graph/fuse.hpp); false
    // runs each alone, with the same results to the bit.
    fuse_pairs_ = c.boolean("fuse_pairs", true);
    // The batched pair drivers' neighbours: the candidates of 27 cells at every pass ("cells"),
    // or lists with a skin kept over several steps ("verlet", neighbor/verlet_list.hpp): other
    // summation orders, so other bits, the same for any thread count.
    neighbor_list_ = c.choice("neighbor_list", {"cells", "verlet"}, std::string("cells"));
    if (neighbor_list_ == "verlet")
        neighbor_skin_ = c.number(
            "neighbor_skin",
            Range::gt(0).le(1).because("the lists' extra reach, a share of the interaction radius"),
            0.1);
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
    if (neighbor_list_ == "verlet") {
        verlet_ = std::make_unique<VerletList>();
        verlet_->configure(radius_, neighbor_skin_ * radius_);
        // Cells of radius + skin, so that 27 of them hold every particle a list must hold.
        grid_ = CellGrid(domain_, radius_, radius_ * (1 + neighbor_skin_));
        cells_.attach(verlet_.get());
    } else {
        grid_ = CellGrid(domain_, radius_);
    }

    decl_.set_module("cells");
    decl_.node("bin", stage::kNeighbors)
        .reads(field_res("position"))
        .reads(field_res("kind"))
        .writes(struct_res("cell_list"))
        .body = [this, cells = Shared<CellList>(struct_res("cell_list"), cells_)](NodeContext& c) {
        const auto pos = c.read<Vec3d>(store_.position_field());
        const auto kind = c.read<std::uint8_t>(store_.kind_field());
        CellList& cl = c.write(cells);
        // The list is part of the cell list's resource. While it is valid the cells keep the
        // binning of its build and only their offsets follow the particles; it is rebuilt,
        // on cells binned again, when a particle has moved more than half the skin since its
        // build, changed kind or binning, or the store was re-sorted.
        if (verlet_ && verlet_->refresh_cells(cl, pos, kind, store_.generation()))
            return;
        cl.build(grid_, pos, kind);
        if (verlet_)
            verlet_->update(cl, pos, kind, store_.generation());
    };
    for (auto& m : modules_) {
        decl_.set_module(m->name());
        m->declare(decl_);
    }
    store_.drop_unconsumed();
    {
        // Fields, cell list and buffers take about 1.5 x the fields' bytes per particle.
        const double per = 1.5 * double(store_.bytes_per_particle());
        const double mem = double(sysconf(_SC_PHYS_PAGES)) * double(sysconf(_SC_PAGESIZE));
        const double fit = mem > 0 ? 0.8 * mem / per : 1e18;
        char why[160];
        if (max_particles_ > 0)
            std::snprintf(why, sizeof why, "case.max_particles");
        else
            std::snprintf(why, sizeof why,
                          "about %.0f B each: 80 %% of this machine's %.1f GB; case.max_particles "
                          "sets another limit",
                          per, mem / 1e9);
        store_.set_limit(static_cast<std::size_t>(max_particles_ > 0 ? max_particles_ : fit), why);
    }
    // Before any particle, with the particle limit known (a check refuses a lattice past it
    // before it samples one) and the cell grid refused if absurd.
    for (auto& m : modules_)
        m->check_geometry(*this);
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
    store_.release_spare();
    release_free_heap();
    globals_["dt_initial"] = dt_initial_;
    globals_["dt_next"] = dt_initial_;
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
    specs_.assign(decl_.nodes().begin(), decl_.nodes().end());
    for (const auto& name : prepare_pair_nodes(specs_, cell_list(), fuse_pairs_))
        log::info("engine: {} share one neighbour search (case.fuse_pairs)", name);
    std::set<std::string> external = decl_.external();
    external.insert(global_res("dt"));
    external.insert(global_res("time"));
    external.insert(global_res("dt_initial"));
    external.insert(field_res("id")); // engine-owned, set when a particle is made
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

const CellList& Simulation::rebin_cells() {
    checked::outside_step("Simulation::rebin_cells");
    CellList& cl = verlet_ ? hook_cells_ : cells_;
    cl.build(grid_, store_.positions(), store_.kinds());
    return cl;
}

void Simulation::resort() {
    const std::int64_t t0 = now_ns();
    cells_.build(grid_, store_.positions(), store_.kinds());
    const std::size_t keep = cells_.binned();
    excluded_ += store_.size() - keep;
    store_.permute(cells_.order(), keep);
    if (verlet_)
        verlet_->invalidate(); // its rows name the old indices
    profiler_.record_engine("engine.sort", t0, now_ns());
}

std::string Simulation::describe_particle(std::size_t i) const {
    if (i >= store_.size())
        return "particle (none)";
    const auto k = static_cast<Kind>(store_.kinds()[i]);
    const Vec3d x = store_.positions()[i];
    char b[200];
    std::snprintf(b, sizeof b, "particle id %llu (%s) at (%.6g, %.6g, %.6g)",
                  static_cast<unsigned long long>(store_.get<ParticleId>(store_.id_field())[i]),
                  kind_name(k), x[0], x[1], x[2]);
    return b;
}

namespace {
/// The first element of [b, e) of a field (comps values of T per particle) that is not finite
/// and belongs to a particle of a kind in `mask`, or `none`. The range is first tested without
/// a branch (the exponent bits of every value, kinds and all: a loop the compiler vectorizes),
/// and scanned in order only where it holds such a value, so a healthy step costs one pass of
/// loads over the fields.
template <class T, int comps>
std::size_t first_nonfinite(const std::byte* raw, const std::uint8_t* kind, KindMask mask,
                            std::size_t b, std::size_t e, std::size_t none) {
    using U = std::conditional_t<sizeof(T) == 4, std::uint32_t, std::uint64_t>;
    constexpr U exp = sizeof(T) == 4 ? U(0x7f800000u) : U(0x7ff0000000000000ull);
    const U* v = reinterpret_cast<const U*>(raw);
    U any = 0;
    for (std::size_t i = b * comps; i < e * comps; ++i)
        any |= U((v[i] & exp) == exp);
    if (!any)
        return none;
    for (std::size_t i = b; i < e; ++i) {
        if (!(mask & kind_bit(static_cast<Kind>(kind[i]))))
            continue;
        for (int k = 0; k < comps; ++k)
            if ((v[i * comps + k] & exp) == exp)
                return i;
    }
    return none;
}
} // namespace

void Simulation::check_health() {
    const auto kind = store_.kinds();
    const std::size_t n = store_.size();
    constexpr std::size_t kNone = std::numeric_limits<std::size_t>::max();
    for (FieldId f = 0; f < store_.field_count(); ++f) {
        const Field& fld = store_.field(f);
        const FieldType t = fld.spec().type;
        using Test = std::size_t (*)(const std::byte*, const std::uint8_t*, KindMask, std::size_t,
                                     std::size_t, std::size_t);
        Test test = nullptr;
        switch (t) {
        case FieldType::f32: test = first_nonfinite<float, 1>; break;
        case FieldType::f64: test = first_nonfinite<double, 1>; break;
        case FieldType::vec3f: test = first_nonfinite<float, 3>; break;
        case FieldType::vec3d: test = first_nonfinite<double, 3>; break;
        default: break;
        }
        if (!fld.stored() || !test)
            continue;
        const KindMask mask = fld.spec().kinds;
        const std::byte* raw = fld.raw();
        // The first such particle (a min over indices: the same for any thread count).
        const std::size_t bad = tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, n, 8192), kNone,
            [&](const tbb::blocked_range<std::size_t>& r, std::size_t first) {
                if (first != kNone)
                    return first;
                return test(raw, kind.data(), mask, r.begin(), r.end(), kNone);
            },
            [](std::size_t a, std::size_t b) { return std::min(a, b); });
        if (bad == kNone)
            continue;
        // Steps are numbered from 0 in messages (step_ is the count of steps done).
        throw Error("unstable run: non-finite '" + fld.name() + "' (set by " + fld.owner() +
                    ") in step " + std::to_string(step_ - 1) +
                    ", t = " + std::to_string(time_ - dt_) + " to " + std::to_string(time_) +
                    " s: " + describe_particle(bad) + "; dt was " + std::to_string(dt_) +
                    " s (a smaller sph.cfl may help); the last snapshot shows the state");
    }
}

void Simulation::check_excluded() const {
    const std::size_t fluid0 =
        initial_counts_.count(Kind::fluid) ? initial_counts_.at(Kind::fluid) : 0;
    const auto kind = store_.kinds();
    const std::size_t lost =
        excluded_ + tbb::parallel_reduce(
                        tbb::blocked_range<std::size_t>(0, kind.size(), 16384), std::size_t(0),
                        [&](const tbb::blocked_range<std::size_t>& r, std::size_t k) {
                            for (std::size_t i = r.begin(); i < r.end(); ++i)
                                k += kind[i] == static_cast<std::uint8_t>(Kind::excluded);
                            return k;
                        },
                        std::plus<>());
    if (fluid0 > 0 && double(lost) > max_excluded_fraction_ * double(fluid0))
        throw Error("the run lost " + std::to_string(lost) + " of its " + std::to_string(fluid0) +
                    " fluid particles (" + std::to_string(100.0 * double(lost) / double(fluid0)) +
                    " %), more than case.max_excluded_fraction = " +
                    std::to_string(max_excluded_fraction_) + " allows, after step " +
                    std::to_string(step_ - 1) + ", t = " + std::to_string(time_) +
                    " s (excluded.h5 lists them and why)");
}

void Simulation::one_step() {
    const std::int64_t t0 = now_ns();
    // Every sort_interval steps the store is re-sorted. With a neighbour list the re-sort
    // waits (at most one more interval) for a step whose start rebuilds the list anyway:
    // re-sorting renumbers the particles, so a list still valid would be rebuilt for it alone.
    bool overdue = false;
    if (step_ % sort_interval_ == 0) {
        overdue = sort_pending_;
        sort_pending_ = true;
    }
    if (sort_pending_ && (overdue || !verlet_ ||
                          verlet_->due(cells_.grid().domain(), store_.positions(),
                                       store_.kinds(), store_.generation()))) {
        resort();
        sort_pending_ = false;
    }
    dt_ = std::min(dt_, end_time_ - time_);
    globals_["dt"] = dt_;
    globals_["time"] = time_;
    globals_["dt_next"] = std::numeric_limits<double>::infinity();
    StepInfo info{Phase::predictor, time_, dt_, step_};
    try {
        const checked::StepScope running; // the checked build refuses direct access meanwhile
        for (int k = 0; k < 2; ++k) {
            info.phase = k == 0 ? Phase::predictor : Phase::corrector;
            if (graphs_.empty())
                staged_[k]->run(info);
            else
                graphs_[k]->run(info);
        }
    } catch (const ParticleError& e) {
        // The step has stopped, so the particle's position can be read now.
        const auto ids = store_.get<ParticleId>(store_.id_field());
        const std::size_t n = ids.size();
        const std::size_t at = tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, n, 16384), n,
            [&](const tbb::blocked_range<std::size_t>& r, std::size_t f) {
                for (std::size_t i = r.begin(); i < r.end() && f == n; ++i)
                    if (ids[i] == e.id())
                        f = i;
                return f;
            },
            [](std::size_t a, std::size_t b) { return std::min(a, b); });
        throw Error(std::string(e.what()) + " in step " + std::to_string(step_) + ": " +
                    describe_particle(at));
    }
    time_ += dt_;
    ++step_;
    check_health();
    check_excluded();
    const double next = globals_["dt_next"];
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

namespace {
/// Writes one row of a field (element of type st at e) as the snapshot's file type ft: vectors
/// as three float64, 32-bit ids as uint64, the rest as stored.
using RowConvert = void (*)(const std::byte* e, std::byte* out);
RowConvert row_convert(FieldType st, FieldType ft) {
    if (st == FieldType::vec3f && ft == FieldType::f64)
        return [](const std::byte* e, std::byte* out) {
            float v[3];
            std::memcpy(v, e, sizeof v);
            const double d[3] = {v[0], v[1], v[2]};
            std::memcpy(out, d, sizeof d);
        };
    if (st == FieldType::u32 && ft == FieldType::u64)
        return [](const std::byte* e, std::byte* out) {
            std::uint32_t v;
            std::memcpy(&v, e, sizeof v);
            const std::uint64_t w = v;
            std::memcpy(out, &w, sizeof w);
        };
    if (st == ft || (st == FieldType::vec3d && ft == FieldType::f64))
        return nullptr; // a plain copy
    throw Error(std::string("snapshot: no conversion from ") + field_type_name(st) + " to " +
                field_type_name(ft));
}
} // namespace

Snapshot Simulation::make_snapshot(bool copy) {
    const std::int64_t t0 = now_ns();
    Snapshot s;
    s.time = time_;
    s.index = snapshot_index_++;
    // The rows to write: every particle but the excluded ones (which the next re-sort drops);
    // an empty list means all of them, in order.
    const auto kinds = store_.kinds();
    const std::size_t excluded = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, store_.size(), 1 << 14), std::size_t(0),
        [&](const tbb::blocked_range<std::size_t>& r, std::size_t c) {
            for (std::size_t i = r.begin(); i < r.end(); ++i)
                c += kinds[i] == static_cast<std::uint8_t>(Kind::excluded);
            return c;
        },
        std::plus<>());
    auto rows = std::make_shared<std::vector<Index>>();
    if (excluded > 0) {
        rows->reserve(store_.size() - excluded);
        for (std::size_t i = 0; i < store_.size(); ++i)
            if (kinds[i] != static_cast<std::uint8_t>(Kind::excluded))
                rows->push_back(static_cast<Index>(i));
    }
    const std::size_t n = store_.size() - excluded;
    auto array = [&](const std::string& name, FieldType t, std::size_t comps, RowFill fill) {
        SnapshotArray a;
        a.name = name;
        a.type = t;
        a.rows = n;
        a.comps = comps;
        a.fill = std::move(fill);
        s.arrays.push_back(std::move(a));
    };
    // A field's array: with copy, its rows are gathered now, in their storage precision, in
    // parallel (the step waits for this), and converted to the file's type when written;
    // without, the writer reads them from the store.
    auto add_field = [&](const Field& f, const std::string& name, FieldType ft) {
        const FieldType st = f.spec().type;
        const std::size_t es = f.element_size();
        const std::size_t comps = st == FieldType::vec3f || st == FieldType::vec3d ? 3 : 1;
        const std::size_t out_es = comps * field_type_size(ft);
        const RowConvert conv = row_convert(st, ft);
        std::shared_ptr<const std::vector<std::byte>> owned;
        const std::byte* base = f.raw();
        auto from = rows;
        if (copy) {
            auto buf = std::make_shared<std::vector<std::byte>>(n * es);
            std::byte* d = buf->data();
            const std::vector<Index>& rw = *rows;
            tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1 << 14),
                              [&](const tbb::blocked_range<std::size_t>& r) {
                                  for (std::size_t k = r.begin(); k < r.end(); ++k)
                                      std::memcpy(d + k * es,
                                                  base + std::size_t(rw.empty() ? k : rw[k]) * es,
                                                  es);
                              });
            base = buf->data();
            owned = std::move(buf);
            from = std::make_shared<std::vector<Index>>(); // the copy is in row order
        }
        array(name, ft, comps,
              [base, es, out_es, conv, from, owned](std::size_t r0, std::size_t m, std::byte* out) {
                  const std::vector<Index>& rw = *from;
                  for (std::size_t k = 0; k < m; ++k) {
                      const std::byte* e = base + std::size_t(rw.empty() ? r0 + k : rw[r0 + k]) * es;
                      if (conv)
                          conv(e, out + k * out_es);
                      else
                          std::memcpy(out + k * out_es, e, out_es);
                  }
              });
    };
    auto file_type = [](FieldType t) {
        return t == FieldType::vec3f || t == FieldType::vec3d ? FieldType::f64 : t;
    };
    // Ids are stored in 32 bits and written as uint64 (DESIGN.md's snapshot schema).
    add_field(store_.field(store_.id_field()), "id", FieldType::u64);
    add_field(store_.field(store_.kind_field()), "kind", FieldType::u8);
    if (store_.has("block_id")) {
        add_field(store_.field(store_.id("block_id")), "block_id", FieldType::i32);
    } else {
        array("block_id", FieldType::i32, 1, [](std::size_t, std::size_t m, std::byte* out) {
            const std::int32_t none = -1;
            for (std::size_t k = 0; k < m; ++k)
                std::memcpy(out + k * sizeof none, &none, sizeof none);
        });
    }
    add_field(store_.field(store_.position_field()), "position", FieldType::f64);
    for (FieldId f = 0; f < store_.field_count(); ++f) {
        const Field& fld = store_.field(f);
        if (!fld.spec().output || f == store_.id_field() || f == store_.kind_field() ||
            f == store_.position_field() || fld.name() == "block_id")
            continue;
        add_field(fld, fld.spec().output_name.empty() ? fld.name() : fld.spec().output_name,
                  file_type(fld.spec().type));
    }
    array("connectivity", FieldType::i32, 1, [](std::size_t r0, std::size_t m, std::byte* out) {
        for (std::size_t k = 0; k < m; ++k) {
            const auto c = static_cast<std::int32_t>(r0 + k);
            std::memcpy(out + k * sizeof c, &c, sizeof c);
        }
    });
    if (copy)
        profiler_.record_engine("engine.snapshot_copy", t0, now_ns());
    return s;
}

void Simulation::output(bool overlap) {
    if (writer_) {
        if (overlap && output_overlap_) {
            // One snapshot in flight at a time: the previous one is written (it had the steps
            // since to be) before this one is copied, so the copy is the only one in memory.
            const std::int64_t t0 = now_ns();
            writer_->flush();
            profiler_.record_engine("engine.snapshot_wait", t0, now_ns());
            writer_->submit(make_snapshot(true));
        } else {
            const std::int64_t t0 = now_ns();
            writer_->write_now(make_snapshot(false));
            profiler_.record_engine("engine.snapshot_write", t0, now_ns());
        }
    }
    last_output_time_ = time_;
    // Past the times already due; an extra snapshot (the one at a stop) shifts nothing, so a
    // stopped and resumed run writes the uninterrupted run's snapshots too.
    while (next_output_ <= time_ + 1e-9 * output_interval_)
        next_output_ += output_interval_;
}

void Simulation::progress(bool force) {
    const std::int64_t now = now_ns();
    const double wall = (now - wall_start_) * 1e-9;
    const double rate = step_ns_ > 0 ? particle_steps_ / (step_ns_ * 1e-9) : 0;
    const double done = time_ - run_start_time_; // of this run (a resumed one starts later)
    const double eta = done > 0 ? wall * (end_time_ - time_) / done : NAN;
    char line[200];
    std::snprintf(line, sizeof line,
                  "t = %.4f / %.4f s  step %lld  dt %.3e s  %.3g particles/s  ETA %s", time_,
                  end_time_, static_cast<long long>(step_), dt_, rate, hms(eta).c_str());
    if (tty_ && !options_.quiet) {
        // On a terminal one status line redrawn in place (\r), not a message: the only output
        // besides spdlog's, which every message goes through.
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
                                  {"source", SABO_SOURCE_ID},
                                  {"type", SABO_BUILD_TYPE},
                                  {"compiler", SABO_COMPILER},
                                  {"arch", SABO_ARCH_BUILT}});
    t.insert("threads", tbb::this_task_arena::max_concurrency());
    t.insert("executor", options_.executor);
    toml::table parts, initial;
    std::size_t total = 0;
    for (Kind k : {Kind::fluid, Kind::boundary, Kind::block}) {
        const std::size_t c = store_.count(k);
        total += c;
        parts.insert(kind_name(k), static_cast<std::int64_t>(c));
        initial.insert(kind_name(k), static_cast<std::int64_t>(
                                         initial_counts_.count(k) ? initial_counts_.at(k) : 0));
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
    if (verlet_)
        t.insert("neighbor_list",
                 toml::table{{"mode", "verlet"},
                             {"skin", verlet_->skin()},
                             {"rebuilds", static_cast<std::int64_t>(verlet_->rebuilds())},
                             {"cell_refreshes", static_cast<std::int64_t>(verlet_->refreshes())},
                             {"entries", static_cast<std::int64_t>(verlet_->entry_count())},
                             {"bytes", static_cast<std::int64_t>(verlet_->bytes())}});
    toml::table metrics;
    for (const auto& m : modules_)
        m->report(*this, metrics);
    t.insert("metrics", std::move(metrics));
    return t;
}

void Simulation::write_run_json(const std::string& status, const std::string& reason) {
    if (!options_.write_output)
        return;
    last_summary_ = summary(status, reason);
    write_file_atomic(out_dir_ / "run.json", to_json(last_summary_));
    write_report(last_summary_, out_dir_);
}

namespace {
constexpr const char* kCheckpointFormat = "sabo checkpoint 1";

std::string build_id() {
    return std::string(SABO_VERSION) + " (" + SABO_SOURCE_ID + ") " + SABO_BUILD_TYPE + " " +
           SABO_COMPILER + " " + SABO_ARCH_BUILT;
}

/// "path = value" lines of a TOML table, depth first in key order.
void flatten(const toml::node& n, const std::string& path, std::string& out) {
    if (const auto* t = n.as_table()) {
        for (const auto& [k, v] : *t)
            flatten(v, path.empty() ? std::string(k.str()) : path + "." + std::string(k.str()),
                    out);
    } else if (const auto* a = n.as_array()) {
        for (std::size_t i = 0; i < a->size(); ++i)
            flatten(*a->get(i), path + "[" + std::to_string(i) + "]", out);
    } else {
        std::ostringstream o;
        o << toml::toml_formatter{n};
        out += path + " = " + o.str() + "\n";
    }
}

std::string joined(const std::vector<std::string>& v) {
    std::string s;
    for (const auto& x : v)
        s += x + "\n";
    return s;
}

std::vector<std::string> lines(const std::string& s) {
    std::vector<std::string> out;
    std::istringstream in(s);
    for (std::string l; std::getline(in, l);)
        out.push_back(l);
    return out;
}

/// A name -> value map as two items: key.names (one per line) and key.values.
template <class V>
void put_map(StateWriter& w, const std::string& key, const std::map<std::string, V>& m) {
    std::vector<std::string> names;
    std::vector<V> values;
    for (const auto& [k, v] : m) {
        names.push_back(k);
        values.push_back(v);
    }
    w.put(key + ".names", joined(names));
    w.put(key + ".values", values);
}
/// Reads it back into m; without add, every name must be in m already (a dt limit this case
/// registered).
template <class V>
void get_map(const StateReader& r, const std::string& key, std::map<std::string, V>& m, bool add) {
    std::string s;
    std::vector<V> values;
    r.get(key + ".names", s);
    r.get(key + ".values", values);
    const auto names = lines(s);
    if (names.size() != values.size())
        r.fail(key + ".values", "does not match " + key + ".names");
    for (std::size_t i = 0; i < names.size(); ++i) {
        if (!add && !m.count(names[i]))
            r.fail(key + ".names", "names '" + names[i] + "', which this case has not");
        m[names[i]] = values[i];
    }
}
} // namespace

template <class IO, class Self> void Simulation::carried(IO io, Self& s) {
    io("time", s.time_);
    io("dt", s.dt_);
    io("step", s.step_);
    io("next_output", s.next_output_);
    io("next_sample", s.next_sample_);
    io("next_checkpoint", s.next_checkpoint_);
    io("last_output_time", s.last_output_time_);
    io("snapshot_index", s.snapshot_index_);
    io("excluded", s.excluded_);
}

std::string Simulation::resumable_parameters() const {
    toml::table t = config_.table();
    if (auto* c = t["case"].as_table())
        for (const char* k : {"end_time", "checkpoint_interval", "checkpoint_wall_interval",
                              "neighbor_list", "neighbor_skin"})
            c->erase(k);
    std::string out;
    flatten(t, "", out);
    return out;
}

void Simulation::write_checkpoint() {
    if (!options_.write_output)
        return;
    const std::int64_t t0 = now_ns();
    if (writer_)
        writer_->flush();
    CheckpointData data;
    data.time = time_;
    for (FieldId f = 0; f < store_.field_count(); ++f) {
        const Field& fld = store_.field(f);
        if (!fld.stored())
            continue;
        data.fields.push_back({fld.name(), fld.spec().type, fld.size(), fld.raw()});
    }
    StateWriter& e = data.state["engine"];
    e.put("format", std::string(kCheckpointFormat));
    e.put("build", build_id());
    e.put("parameters", resumable_parameters());
    carried(StateSave{e}, *this);
    e.put("sort_pending", std::uint8_t(sort_pending_));
    e.put("next_id", store_.next_id());
    put_map(e, "globals", globals_);
    put_map(e, "dt_limits", dt_limits_);
    std::vector<std::uint64_t> counts;
    for (Kind k : {Kind::fluid, Kind::boundary, Kind::block})
        counts.push_back(initial_counts_.count(k) ? initial_counts_.at(k) : 0);
    e.put("initial_counts", counts);
    e.put("snapshots", writer_ ? writer_->index() : std::string());
    if (verlet_)
        verlet_->save(data.state["engine.neighbor_list"], cells_);
    for (const auto& m : modules_) {
        StateWriter w;
        m->save_state(*this, w);
        if (!w.items().empty())
            data.state["module." + m->name()] = std::move(w);
    }
    sabo::write_checkpoint(out_dir_ / "checkpoint.h5", data);
    last_checkpoint_ns_ = now_ns();
    profiler_.record_engine("engine.checkpoint", t0, last_checkpoint_ns_);
}

void Simulation::restore_checkpoint() {
    const std::string file = options_.resume.string();
    LoadedCheckpoint ck = read_checkpoint(options_.resume);
    auto owner = [&](const std::string& name) {
        auto it = ck.state.find(name);
        return StateReader(file, name,
                           it == ck.state.end() ? std::map<std::string, StateItem>{}
                                                : std::move(it->second));
    };
    const StateReader e = owner("engine");
    std::string s;
    e.get("format", s);
    if (s != kCheckpointFormat)
        throw Error(file + ": checkpoint format '" + s + "', this build reads '" +
                    kCheckpointFormat + "'");
    e.get("build", s);
    if (s != build_id())
        throw Error(file + ": written by sabo " + s + "; this is " + build_id() +
                    " (a checkpoint is read by the build that wrote it)");
    e.get("parameters", s);
    if (s != resumable_parameters()) {
        const auto a = lines(s), b = lines(resumable_parameters());
        std::string diff;
        for (const auto& l : a)
            if (std::find(b.begin(), b.end(), l) == b.end())
                diff += "\n  checkpoint: " + l;
        for (const auto& l : b)
            if (std::find(a.begin(), a.end(), l) == a.end())
                diff += "\n  this run:   " + l;
        throw Error(file +
                    ": the case differs from the one the checkpoint was written with "
                    "(only case.end_time, the checkpoint intervals and the neighbour list may "
                    "change):" +
                    diff);
    }
    // Fields: exactly this run's stored fields, of the same types and one length.
    std::map<std::string, const FieldImage*> images;
    for (const auto& f : ck.fields)
        images[f.name] = &f;
    std::size_t rows = ck.fields.empty() ? 0 : ck.fields.front().rows;
    for (FieldId f = 0; f < store_.field_count(); ++f) {
        const Field& fld = store_.field(f);
        if (!fld.stored())
            continue;
        auto it = images.find(fld.name());
        if (it == images.end())
            throw Error(file + ": has no field '" + fld.name() + "'");
        if (it->second->type != fld.spec().type)
            throw Error(file + ": field '" + fld.name() + "' is " +
                        field_type_name(it->second->type) + ", this run's is " +
                        field_type_name(fld.spec().type));
        if (it->second->rows != rows)
            throw Error(file + ": its fields have different lengths");
        images.erase(it);
    }
    if (!images.empty())
        throw Error(file + ": holds field '" + images.begin()->first +
                    "', which no module of this case declares");
    std::uint64_t next_id = 0;
    e.get("next_id", next_id);
    store_.reset(rows, next_id);
    for (const auto& img : ck.fields) {
        Field& fld = store_.field(store_.id(img.name));
        std::memcpy(fld.raw(), img.bytes.data(), img.bytes.size());
    }
    carried(StateLoad{e}, *this);
    std::uint8_t pending = 0;
    if (e.has("sort_pending")) // (an earlier build's checkpoint: none pending)
        e.get("sort_pending", pending);
    sort_pending_ = pending != 0;
    get_map(e, "globals", globals_, true);
    get_map(e, "dt_limits", dt_limits_, false);
    std::vector<std::uint64_t> counts;
    e.get("initial_counts", counts);
    e.expect_size("initial_counts", counts, 3);
    for (int k = 0; k < 3; ++k)
        initial_counts_[static_cast<Kind>(k)] = counts[k];
    for (auto& m : modules_) {
        const StateReader r = owner("module." + m->name());
        m->load_state(*this, r);
        ck.state.erase("module." + m->name());
    }
    ck.state.erase("engine");
    if (verlet_) {
        // The list of the last build, rebuilt from the positions and kinds it was built from:
        // the same rows, so the run goes on with the same bits.
        if (verlet_->load(owner("engine.neighbor_list"))) {
            const std::vector<Vec3d> x(verlet_->build_positions().begin(),
                                       verlet_->build_positions().end());
            const std::vector<std::uint8_t> k = verlet_->build_kinds();
            if (x.size() != store_.size())
                throw Error(file + ": its neighbour list has " + std::to_string(x.size()) +
                            " rows for " + std::to_string(store_.size()) + " particles");
            cells_.build(grid_, x, k);
            verlet_->build(cells_, x, k, store_.generation());
            verlet_->restored(cells_);
            verlet_->bind(store_.positions());
        }
    }
    ck.state.erase("engine.neighbor_list"); // a run that switched to the cells has no use for it
    if (!ck.state.empty())
        throw Error(file + ": holds the state of '" + ck.state.begin()->first +
                    "', which this case does not run");
    e.get("snapshots", s);
    if (writer_)
        writer_->restore_index(s);
    resumed_at_ = time_;
    log::info("resumed from {} at t = {:.6g} s, step {}", file, time_, step_);
}

bool Simulation::run() {
    install_stop_handlers();
    // A resumed run writes where its checkpoint is, unless --out says otherwise.
    out_dir_ = !options_.out_dir.empty()  ? options_.out_dir
               : !options_.resume.empty() ? options_.resume.parent_path()
                                          : std::filesystem::path("out") / case_name_;
    if (out_dir_.empty())
        out_dir_ = ".";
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
        if (!options_.resume.empty()) {
            restore_checkpoint();
        } else {
            for (auto& m : modules_)
                m->sample(*this);
            next_sample_ = sample_interval_;
            // The first snapshot is written before the first step: at the end of the set-up,
            // where a copy of the particles would raise the peak memory most.
            output(false);
            next_checkpoint_ = checkpoint_interval_ > 0 ? checkpoint_interval_ : next_checkpoint_;
        }
        last_checkpoint_ns_ = now_ns();
        run_start_time_ = time_;
        // Round-off allowances relative to each interval (one relative to the end time would
        // swallow whole intervals when the end is far away, as in a benchmark's open end).
        const double eps = 1e-9 * end_time_;
        const double eps_sample = 1e-9 * sample_interval_, eps_output = 1e-9 * output_interval_;
        const std::int64_t first_step = step_;
        while (time_ < end_time_ - eps &&
               (!options_.max_steps || step_ - first_step < *options_.max_steps) &&
               stop_signal() == 0) {
            one_step();
            if (time_ >= next_sample_ - eps_sample) {
                for (auto& m : modules_)
                    m->sample(*this);
                while (next_sample_ <= time_ + eps_sample)
                    next_sample_ += sample_interval_;
            }
            if (time_ >= next_output_ - eps_output)
                output(true);
            const bool sim_due = time_ >= next_checkpoint_ - 1e-9 * checkpoint_interval_;
            const bool wall_due =
                checkpoint_wall_interval_ > 0 &&
                (now_ns() - last_checkpoint_ns_) * 1e-9 >= checkpoint_wall_interval_;
            if (sim_due || wall_due) {
                write_checkpoint();
                while (next_checkpoint_ <= time_ + 1e-9 * checkpoint_interval_)
                    next_checkpoint_ += checkpoint_interval_;
            }
            progress(false);
        }
        if (last_output_time_ < time_)
            output(false); // the run stops here: nothing to overlap with
        progress(true);
        // Whatever stopped the loop (the end, --steps, a signal), the run can go on from here.
        write_checkpoint();
    } catch (const std::exception& e) {
        if (tty_ && !options_.quiet)
            std::fprintf(stderr, "\n");
        try {
            if (writer_)
                writer_->flush();
        } catch (...) {
        }
        // A last snapshot of the state that failed, for inspection (it fails too, quietly,
        // when writing is what failed).
        try {
            if (writer_) {
                writer_->write_now(make_snapshot(false));
                log::warn("the state at the failure is in snapshot {} (t = {:.6g} s)",
                          snapshot_index_ - 1, time_);
            }
        } catch (...) {
        }
        try {
            write_run_json("failed", e.what());
        } catch (const std::exception& e2) {
            log::error("run.json not written: {}", e2.what());
        }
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
