// Symplectic predictor/corrector (PHYSICS.md §6, DualSPHysics form) for fluid particles, and
// density integration for every particle that carries a continuity rate (boundary, block).
// Fluid particles whose density leaves [rho_min, rho_max] or that leave the domain are excluded.
#include "module/registry.hpp"
#include "runtime/simulation.hpp"
#include "sph/fields.hpp"

#include <tbb/parallel_for.h>

namespace sabo {
namespace {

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
            .writes(field_res("kind"))
            .body = [this](NodeContext& c) { exclude(c); };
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
                    rho[i] = rn[i] + 0.5f * dtf * drho[i];
                    if (fluid) {
                        save_v[i] = vel[i];
                        vel[i] = vn[i] + (0.5f * dtf) * acc[i];
                        pos[i] = dom.wrap(pos[i] + (0.5 * dt) * vn[i].cast<double>());
                    }
                } else {
                    const float eps = -(drho[i] / rho[i]) * dtf;
                    rho[i] = rn[i] * (2.0f - eps) / (2.0f + eps);
                    if (fluid) {
                        vel[i] = vn[i] + dtf * acc[i];
                        pos[i] = dom.wrap(pos[i] + (0.5 * dt) * vel[i].cast<double>());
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
        auto kind = c.write<std::uint8_t>(kind_);
        const Domain& dom = sim_->domain();
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, pos.size(), 4096), [&](const auto& r) {
            for (std::size_t i = r.begin(); i < r.end(); ++i)
                if (kind[i] == static_cast<std::uint8_t>(Kind::fluid) &&
                    (!(rho[i] >= rho_min_ && rho[i] <= rho_max_) || !dom.inside(pos[i])))
                    kind[i] = static_cast<std::uint8_t>(Kind::excluded);
        });
    }

    Simulation* sim_ = nullptr;
    float rho_min_ = 0, rho_max_ = 0;
    FieldId vel_ = 0, rho_ = 0, accel_ = 0, drho_ = 0, vel_n_ = 0, rho_n_ = 0, pos_ = 0, kind_ = 0;
};

} // namespace

void register_module_symplectic(Registry& r) {
    r.add("symplectic", [] { return std::make_unique<SymplecticModule>(); });
}

} // namespace sabo
