// CFL reduction (PHYSICS.md §6): dt = C min(dt_f, dt_cv, the limits other modules register)
// over both half-steps; a dt below the floor stops the run naming the particle and the limiting
// term. run.json says how often each term bound.
#include "module/registry.hpp"
#include "runtime/simulation.hpp"
#include "sph/fields.hpp"

#include <tbb/parallel_reduce.h>

namespace sabo {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

struct Limit {
    double dt = std::numeric_limits<double>::infinity();
    std::size_t index = std::numeric_limits<std::size_t>::max();
    int term = 0; // 0 force, 1 viscous-acoustic
    /// Fixed tie-break (smaller index) keeps the reduction independent of the partition.
    static Limit min(const Limit& a, const Limit& b) {
        if (a.dt < b.dt || (a.dt == b.dt && a.index < b.index))
            return a;
        return b;
    }
};

class CflModule final : public Module {
public:
    std::string name() const override { return "cfl"; }
    /// Reads the sph module's parameters (dp, h, ...) in configure().
    std::vector<std::string> dependencies() const override { return {"sph"}; }
    std::string description() const override {
        return "variable time step: C_CFL min(sqrt(h/|a|), h/(c0 + max|mu|), registered limits)";
    }

    void configure(Simulation& sim, Section root) override {
        Section s = root.table("sph");
        cfl_ = s.number("cfl", Range::gt(0).le(1), 0.2);
        floor_ratio_ =
            s.number("dt_floor_ratio",
                     Range::ge(0).lt(1).because("share of the initial step; 0: no floor"), 1e-3);
        // A fixed step instead of the CFL one (verification, or a deliberately unstable run):
        // the CFL limits are still computed, reported and checked against the floor.
        dt_fixed_ = s.number("dt_fixed", Range::ge(0).because("s; 0: the CFL step"), 0.0);
        sim.set_param("cfl", cfl_); // other modules' initial_dt() scale their limits by it
        h_ = sim.param("h");
        c0_ = sim.param("c0");
        g_ = sim.param("gravity_norm");
        sim_ = &sim;
    }

    double initial_dt(const Simulation&) const override {
        if (dt_fixed_ > 0)
            return dt_fixed_;
        double dt = h_ / c0_;
        if (g_ > 0)
            dt = std::min(dt, std::sqrt(h_ / g_));
        return cfl_ * dt;
    }

    void declare(Declarations& d) override {
        accel_ = sph_fields::accel(d);
        cv_ = sph_fields::cv(d);
        kind_ = d.store().kind_field();
        // Ordered before integration: both only read accel and kind, so they overlap.
        auto& n = d.node("reduce", stage::kForces + 5)
                      .reads(field_res("accel"))
                      .reads(field_res("cv"))
                      .reads(field_res("kind"))
                      .reads(field_res("id"))
                      .reads(global_res("dt_initial"))
                      .writes(global_res("dt_next"))
                      .writes(struct_res("cfl.stats"));
        n.body = [this](NodeContext& c) { reduce(c); };
        id_ = d.store().id_field();
        terms_ = {{"force", {}}, {"viscous_acoustic", {}}};
        if (sim_) {
            for (const auto& term : sim_->dt_limits()) {
                n.reads(term.second.resource());
                terms_.push_back(term);
            }
            dt_next_ = sim_->global("dt_next");
            dt_initial_ = sim_->global("dt_initial");
        }
        stats_->bound.assign(terms_.size(), 0);
    }

    void save_state(const Simulation&, StateWriter& w) const override {
        w.put("min_dt", stats_->min_dt);
        w.put("bound", stats_->bound);
    }
    void load_state(Simulation&, const StateReader& r) override {
        r.get("min_dt", stats_->min_dt);
        std::vector<std::int64_t> bound;
        r.get("bound", bound);
        r.expect_size("bound", bound, stats_->bound.size());
        stats_->bound = std::move(bound);
    }

    void report(const Simulation&, toml::table& m) override {
        toml::table by;
        for (std::size_t t = 0; t < terms_.size(); ++t)
            by.insert(terms_[t].first, stats_->bound[t]);
        m.insert("time_step",
                 toml::table{{"cfl", cfl_},
                             {"min_dt", std::isfinite(stats_->min_dt) ? stats_->min_dt : 0.0},
                             {"limited_by", std::move(by)},
                             {"note", "half-steps in which each term gave the smallest dt"}});
    }

private:
    void reduce(NodeContext& c) {
        auto acc = c.read<Vec3f>(accel_);
        auto cv = c.read<float>(cv_);
        auto kind = c.read<std::uint8_t>(kind_);
        const Limit lim = tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, acc.size(), 4096), Limit{},
            [&](const tbb::blocked_range<std::size_t>& r, Limit l) {
                for (std::size_t i = r.begin(); i < r.end(); ++i) {
                    if (kind[i] != static_cast<std::uint8_t>(Kind::fluid))
                        continue;
                    const double a = acc[i].norm();
                    // A non-finite rate is the worst limit (dt 0): the floor check names it.
                    const double dt_f = std::isfinite(a) ? (a > 0 ? std::sqrt(h_ / a) : kInf) : 0.0;
                    const double dt_cv = std::isfinite(cv[i]) ? h_ / (c0_ + cv[i]) : 0.0;
                    l = Limit::min(l, {dt_f, i, 0});
                    l = Limit::min(l, {dt_cv, i, 1});
                }
                return l;
            },
            Limit::min);
        // The limiting particle is named by its id (never written during a step): position is
        // being written by the integration node that runs alongside this one.
        const auto ids = c.read<ParticleId>(id_);
        std::size_t term = static_cast<std::size_t>(lim.term);
        double raw = lim.dt;
        std::uint64_t id =
            lim.index < ids.size() ? ids[lim.index] : std::numeric_limits<std::uint64_t>::max();
        for (std::size_t t = 2; t < terms_.size(); ++t) {
            const DtLimit& l = c.read(terms_[t].second);
            if (l.dt < raw) {
                raw = l.dt;
                id = l.id;
                term = t;
            }
        }
        if (!std::isfinite(raw))
            return; // nothing limits (no fluid): dt_next keeps the current step
        Stats& stats = c.write(stats_);
        ++stats.bound[term];
        double& next = c.write(dt_next_);
        const double dt = cfl_ * raw;
        next = dt_fixed_ > 0 ? dt_fixed_ : std::min(next, dt);
        stats.min_dt = std::min(stats.min_dt, dt);
        const double floor = floor_ratio_ * c.read(dt_initial_);
        if (dt < floor) {
            static const char* kOwn[] = {"force term sqrt(h/|a|)",
                                         "viscous-acoustic term h/(c0 + max|mu|)"};
            throw ParticleError(
                "unstable run: time step " + std::to_string(dt) + " s fell below the floor " +
                    std::to_string(floor) + " s at t = " + std::to_string(c.step().time) +
                    " s, limited by the " +
                    (term < 2 ? std::string(kOwn[term]) : "'" + terms_[term].first + "' term") +
                    " of particle id " + std::to_string(id),
                id);
        }
    }

    Simulation* sim_ = nullptr;
    double cfl_ = 0.2, floor_ratio_ = 1e-3, h_ = 1, c0_ = 1, g_ = 0, dt_fixed_ = 0;
    /// What run.json reports (struct:cfl.stats, written by cfl.reduce): the smallest step and
    /// the half-steps in which each term bound.
    struct Stats {
        double min_dt = kInf;
        std::vector<std::int64_t> bound; ///< per term
    };
    Stats stats_own_;
    Shared<Stats> stats_{struct_res("cfl.stats"), stats_own_};
    std::vector<std::pair<std::string, Shared<const DtLimit>>> terms_; ///< own two first
    Shared<double> dt_next_, dt_initial_;
    FieldId accel_ = 0, cv_ = 0, kind_ = 0, id_ = 0;
};

} // namespace

void register_module_cfl(Registry& r) {
    r.add("cfl", [] { return std::make_unique<CflModule>(); });
}

} // namespace sabo
