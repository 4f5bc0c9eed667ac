// Symplectic predictor/corrector (PHYSICS.md §6, DualSPHysics form) for fluid particles, and
// density integration for every particle that carries a continuity rate (boundary, block).
// Fluid particles whose density leaves [rho_min, rho_max] or that leave the domain are excluded;
// each one is logged (the first in full) and listed in excluded.h5.
#include "core/log.hpp"
#include "module/registry.hpp"
#include "runtime/simulation.hpp"
#include "sph/fields.hpp"
#include "symplectic/symplectic_step.hpp"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <cmath>

namespace sabo {
namespace {

using symplectic::Why;

const char* why_name(Why w) {
    switch (w) {
    case Why::density_low:
        return "density below sph.rho_min_ratio * rho0";
    case Why::density_high:
        return "density above sph.rho_max_ratio * rho0";
    case Why::left_domain:
        return "left the domain";
    default:
        return "non-finite density or position";
    }
}

/// One excluded particle, as it was when it was excluded.
struct Exclusion {
    double time = 0;
    std::int64_t step = 0;
    Vec3d x = Vec3d::Zero();
    Vec3f v = Vec3f::Zero();
    float rho = 0;
    ParticleId id = 0;
    std::uint8_t kind = 0;
    Why why = Why::non_finite;
    std::uint8_t unused[2] = {}; ///< what would be padding, zero: checkpoints write the bytes
};
static_assert(sizeof(Exclusion) == 2 * sizeof(double) + sizeof(Vec3d) + sizeof(Vec3f) +
                                       sizeof(float) + sizeof(ParticleId) + 4,
              "Exclusion has implicit padding: checkpoints would not be reproducible");

class SymplecticModule final : public Module {
public:
    std::string name() const override { return "symplectic"; }
    /// Reads the sph module's parameters (dp, h, ...) in configure().
    std::vector<std::string> dependencies() const override { return {"sph"}; }
    std::string description() const override {
        return "symplectic predictor/corrector for fluid particles and continuity densities; "
               "exclusion checks";
    }

    void configure(Simulation& sim, Section) override {
        sim_ = &sim;
        rho_min_ = static_cast<float>(sim.param("rho_min"));
        rho_max_ = static_cast<float>(sim.param("rho_max"));
    }

    void declare(Declarations& d) override {
        vel_ = sph_fields::velocity(d);
        rho_ = sph_fields::rho(d);
        accel_ = sph_fields::accel(d);
        drho_ = sph_fields::drho(d);
        vel_n_ = d.field("velocity_n", {.type = FieldType::vec3f});
        rho_n_ = d.field("rho_n", {.type = FieldType::f32});
        pos_ = d.store().position_field();
        kind_ = d.store().kind_field();
        for (Phase ph : {Phase::predictor, Phase::corrector}) {
            auto& n = d.node(ph == Phase::predictor ? "predictor" : "corrector", stage::kIntegrate,
                             phase_bit(ph));
            n.reads(field_res("accel")).reads(field_res("drho")).reads(global_res("dt"));
            n.writes(field_res("position")).writes(field_res("velocity")).writes(field_res("rho"));
            n.reads(field_res("kind"));
            if (ph == Phase::predictor)
                n.writes(field_res("velocity_n")).writes(field_res("rho_n"));
            else
                n.reads(field_res("velocity_n")).reads(field_res("rho_n"));
            n.body = [this](NodeContext& c) { integrate(c); };
        }
        // A separate node, so that integration (which only reads kind) can overlap the CFL
        // reduction.
        d.node("exclude", stage::kPost)
            .reads(field_res("position"))
            .reads(field_res("rho"))
            .reads(field_res("velocity"))
            .reads(field_res("id"))
            .writes(field_res("kind"))
            .writes(struct_res("symplectic.excluded"))
            .body = [this](NodeContext& c) { exclude(c); };
        id_ = d.store().id_field();
    }

private:
    void integrate(NodeContext& c) {
        const bool pred = c.phase() == Phase::predictor;
        const double dt = c.step().dt;
        const float dtf = static_cast<float>(dt);
        auto pos = c.write<Vec3d>(pos_);
        auto vel = c.write<Vec3f>(vel_);
        auto rho = c.write<float>(rho_);
        auto kind = c.read<std::uint8_t>(kind_);
        auto acc = c.read<Vec3f>(accel_);
        auto drho = c.read<float>(drho_);
        // The predictor saves v^n and rho^n; the corrector only reads them. Positions need no
        // copy: r^{n+1} = r^n + dt/2 (v^n + v^{n+1}) is r^{n+1/2} + dt/2 v^{n+1}, and
        // r^{n+1/2} = r^n + dt/2 v^n is what the predictor left (the same in exact arithmetic,
        // 24 B per particle less).
        std::span<Vec3f> save_v;
        std::span<float> save_r;
        if (pred) {
            save_v = c.write<Vec3f>(vel_n_);
            save_r = c.write<float>(rho_n_);
        }
        const auto vn = pred ? std::span<const Vec3f>(save_v) : c.read<Vec3f>(vel_n_);
        const auto rn = pred ? std::span<const float>(save_r) : c.read<float>(rho_n_);
        const Domain& dom = sim_->domain();
        constexpr auto kFluid = static_cast<std::uint8_t>(Kind::fluid);
        constexpr auto kExcl = static_cast<std::uint8_t>(Kind::excluded);
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, pos.size(), 2048), [&](const auto& r) {
            for (std::size_t i = r.begin(); i < r.end(); ++i) {
                if (kind[i] == kExcl)
                    continue;
                const bool fluid = kind[i] == kFluid;
                if (pred) {
                    save_r[i] = rho[i];
                    rho[i] = symplectic::predict_density(rn[i], drho[i], dtf);
                    if (fluid) {
                        save_v[i] = vel[i];
                        vel[i] = symplectic::predict_velocity(vn[i], acc[i], dtf);
                        pos[i] = symplectic::drift(dom, pos[i], vn[i], dt);
                    }
                } else {
                    rho[i] = symplectic::correct_density(rn[i], rho[i], drho[i], dtf);
                    if (fluid) {
                        vel[i] = symplectic::correct_velocity(vn[i], acc[i], dtf);
                        pos[i] = symplectic::drift(dom, pos[i], vel[i], dt);
                    }
                }
            }
        });
    }

    /// Fluid particles with density outside [rho_min, rho_max] or outside the domain are excluded
    /// from then on (counted in run.json), never silently kept.
    void exclude(NodeContext& c) {
        auto pos = c.read<Vec3d>(pos_);
        auto rho = c.read<float>(rho_);
        auto vel = c.read<Vec3f>(vel_);
        auto kind = c.write<std::uint8_t>(kind_);
        const auto id = c.read<ParticleId>(id_);
        const Domain& dom = sim_->domain();
        const StepInfo& step = c.step();
        // The excluded ones in index order (the join keeps the left range first), so the list
        // is the same for any thread count; empty (no allocation) in almost every half-step.
        using List = std::vector<Exclusion>;
        List found = tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, pos.size(), 4096), List{},
            [&](const tbb::blocked_range<std::size_t>& r, List l) {
                for (std::size_t i = r.begin(); i < r.end(); ++i) {
                    if (kind[i] != static_cast<std::uint8_t>(Kind::fluid))
                        continue;
                    const auto why = symplectic::exclusion(rho[i], pos[i], rho_min_, rho_max_, dom);
                    if (!why)
                        continue;
                    l.push_back(
                        {step.time, step.step, pos[i], vel[i], rho[i], id[i], kind[i], *why});
                    kind[i] = static_cast<std::uint8_t>(Kind::excluded);
                }
                return l;
            },
            [](List a, const List& b) {
                a.insert(a.end(), b.begin(), b.end());
                return a;
            });
        if (found.empty())
            return;
        std::vector<Exclusion>& excluded = c.write(excluded_);
        if (excluded.empty()) {
            const Exclusion& e = found.front();
            log::warn("step {}, t = {:.6g} s: fluid particle id {} at ({:.6g}, {:.6g}, {:.6g}) "
                      "excluded: {} (density {:.6g}, speed {:.4g} m/s); excluded.h5 lists every "
                      "excluded particle",
                      e.step, e.time, e.id, e.x[0], e.x[1], e.x[2], why_name(e.why), e.rho,
                      e.v.norm());
        }
        excluded.insert(excluded.end(), found.begin(), found.end());
    }

    /// excluded.h5: one row per excluded particle (id, kind, reason 1 density low, 2 density
    /// high, 3 left the domain, 4 non-finite; time and step; position, velocity, density).
    void write_excluded(const Simulation& sim) {
        const std::vector<Exclusion>& excluded = *excluded_;
        if (!sim.writes_output() || excluded.size() == written_)
            return;
        const std::size_t n = excluded.size();
        auto column = [&](auto value) {
            return [&, value](std::size_t r, std::size_t k) { return value(excluded[r], int(k)); };
        };
        const std::vector<SnapshotArray> arrays{
            make_array<std::uint64_t>("id", n, 1,
                                      column([](const Exclusion& e, int) { return e.id; })),
            make_array<std::uint8_t>("kind", n, 1,
                                     column([](const Exclusion& e, int) { return e.kind; })),
            make_array<std::uint8_t>("reason", n, 1, column([](const Exclusion& e, int) {
                                         return static_cast<std::uint8_t>(e.why);
                                     })),
            make_array<double>("time", n, 1,
                               column([](const Exclusion& e, int) { return e.time; })),
            make_array<std::uint64_t>("step", n, 1,
                                      column([](const Exclusion& e, int) { return e.step; })),
            make_array<double>("position", n, 3,
                               column([](const Exclusion& e, int k) { return e.x[k]; })),
            make_array<double>("velocity", n, 3,
                               column([](const Exclusion& e, int k) { return e.v[k]; })),
            make_array<float>("density", n, 1,
                              column([](const Exclusion& e, int) { return e.rho; }))};
        write_h5_arrays(sim.out_dir() / "excluded.h5", sim.time(), arrays);
        written_ = n;
    }

public:
    void sample(Simulation& sim) override { write_excluded(sim); }

    void report(const Simulation& sim, toml::table& m) override {
        write_excluded(sim);
        toml::table by;
        for (Why w : {Why::density_low, Why::density_high, Why::left_domain, Why::non_finite}) {
            std::int64_t k = 0;
            for (const auto& e : *excluded_)
                k += e.why == w;
            by.insert(why_name(w), k);
        }
        m.insert("excluded", toml::table{{"count", std::int64_t(excluded_->size())},
                                         {"by_reason", std::move(by)}});
    }

    void save_state(const Simulation&, StateWriter& w) const override {
        w.put("excluded", *excluded_);
        w.put("written", written_);
    }
    void load_state(Simulation&, const StateReader& r) override {
        r.get("excluded", *excluded_);
        r.get("written", written_);
    }

private:
    Simulation* sim_ = nullptr;
    float rho_min_ = 0, rho_max_ = 0;
    /// Every particle excluded so far (symplectic.exclude appends; excluded.h5, run.json).
    std::vector<Exclusion> excluded_own_;
    Shared<std::vector<Exclusion>> excluded_{struct_res("symplectic.excluded"), excluded_own_};
    std::size_t written_ = 0; ///< rows of the list in excluded.h5
    FieldId vel_ = 0, rho_ = 0, accel_ = 0, drho_ = 0, vel_n_ = 0, rho_n_ = 0, pos_ = 0, kind_ = 0,
            id_ = 0;
};

} // namespace

void register_module_symplectic(Registry& r) {
    r.add("symplectic", [] { return std::make_unique<SymplecticModule>(); });
}

} // namespace sabo
