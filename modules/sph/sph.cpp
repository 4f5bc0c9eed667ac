// The sph module: fluid fills, hydrostatic initial density, the EOS and force nodes.
#include "sph/sph.hpp"
#include "sph/fields.hpp"

#include "boundary/wall_geometry.hpp"
#include "core/log.hpp"
#include "neighbor/pair_pass.hpp"
#include "runtime/simulation.hpp"

#include <tbb/parallel_for.h>

namespace sabo {

namespace {

struct Fill {
    Vec3d lo, hi;
    std::string where; ///< "fluid.box[0]"
    std::string line;  ///< "case.toml:12"
};

class SphModule final : public Module {
public:
    std::string name() const override { return "sph"; }
    std::string description() const override {
        return "WCSPH: Wendland C2, continuity + delta-SPH, Tait EOS, momentum with artificial "
               "viscosity, gravity";
    }

    void configure(Simulation& sim, Section root) override {
        Section s = root.table("sph");
        p_.dp = s.number("dp", Range::gt(0).because("particle spacing, m"));
        // h = coefh sqrt(3) dp: below 0.5 a particle has almost no neighbours; above 4 the
        // neighbour count (~ 150 coefh^3) makes a step cost thousands of pairs per particle.
        const double coefh = s.number("coefh", Range::ge(0.5).le(4), 1.0);
        p_.h = coefh * std::sqrt(3.0) * p_.dp;
        p_.gamma =
            s.number("gamma", Range::ge(1).le(10).because("Tait exponent, 7 for water"), 7.0);
        p_.alpha_h = s.number("alpha_h", Range::ge(0).le(10), 0.1);
        p_.beta_h = s.number("beta_h", Range::ge(0).le(10), 0.1);
        p_.delta = s.number("delta", Range::ge(0).le(1).because("0 switches diffusion off"), 0.1);
        const auto diff = s.choice("diffusion", {"fourtakas", "molteni", "none"}, "fourtakas");
        p_.diffusion = diff == "none"      ? SphParams::Diffusion::none
                       : diff == "molteni" ? SphParams::Diffusion::molteni
                                           : SphParams::Diffusion::fourtakas;
        if (p_.delta == 0)
            p_.diffusion = SphParams::Diffusion::none;
        p_.gravity = s.vec3("gravity", Vec3d(0, 0, -9.81));
        p_.g_hydro = p_.gravity;
        for (int a = 0; a < 3; ++a)
            if (sim.domain().periodic[a])
                p_.g_hydro[a] = 0;
        rho_min_ = s.number("rho_min_ratio", Range::gt(0).lt(1), 0.7);
        rho_max_ = s.number("rho_max_ratio", Range::gt(1), 1.3);

        Section f = root.table("fluid");
        p_.rho0 = f.number("rho0", Range::gt(0).because("kg/m^3"), 1000.0);
        for (auto& b : f.tables("box")) {
            Fill fl{b.vec3("min"), b.vec3("max"), b.path(), b.where()};
            for (int a = 0; a < 3; ++a)
                if (!(fl.hi[a] > fl.lo[a]))
                    b.fail("max", "must be greater than min on every axis");
            const Domain& d = sim.domain();
            for (int a = 0; a < 3; ++a)
                if (fl.lo[a] < d.lo[a] - 1e-12 || fl.hi[a] > d.hi[a] + 1e-12)
                    throw Error(b.where() + ": fill '" + b.path() +
                                "' lies outside the domain on axis " + std::string(1, "xyz"[a]));
            fills_.push_back(fl);
        }

        // c0 rule [choice]: coefsound * max(sqrt(|g_h| H_max), v_est), unless given.
        double hmax = 0;
        const double g = p_.gravity.norm();
        const double gh = p_.g_hydro.norm();
        const Vec3d up = gh > 0 ? Vec3d(-p_.g_hydro / gh) : Vec3d(0, 0, 1);
        for (const auto& fl : fills_)
            hmax = std::max(hmax, std::abs(up.dot(fl.hi - fl.lo)));
        const double v_est = s.number("v_est", Range::ge(0).because("m/s"), 0.0);
        const double coefsound = s.number("coefsound", Range::gt(0), 10.0);
        p_.c0 = s.has("c0") ? s.number("c0", Range::gt(0).because("m/s"))
                            : coefsound * std::max(std::sqrt(gh * hmax), v_est);
        if (!(p_.c0 > 0))
            s.fail("c0", "could not be derived (no gravity across a non-periodic axis, no fill, no "
                         "v_est): set sph.c0 or sph.v_est");
        p_.B = p_.c0 * p_.c0 * p_.rho0 / p_.gamma;
        p_.mass = p_.rho0 * p_.dp * p_.dp * p_.dp;
        kernel_ = WendlandC2(p_.h);
        consts_ = SphConst(p_, kernel_);

        sim.set_param("dp", p_.dp);
        sim.set_param("h", p_.h);
        sim.set_param("c0", p_.c0);
        sim.set_param("rho0", p_.rho0);
        sim.set_param("eos_B", p_.B);
        sim.set_param("eos_gamma", p_.gamma);
        sim.set_param("mass", p_.mass);
        sim.set_param("gravity_norm", g);
        sim.set_param("alpha_h", p_.alpha_h);
        sim.set_param("beta_h", p_.beta_h);
        for (int a = 0; a < 3; ++a)
            sim.set_param(std::string("gravity_") + "xyz"[a], p_.gravity[a]);
        sim.set_param("rho_min", rho_min_ * p_.rho0);
        sim.set_param("rho_max", rho_max_ * p_.rho0);
        sim.require_radius(kernel_.support());
        sim_ = &sim;
        walls_ = &sim.shared<WallGeometry>("walls");
    }

    void declare(Declarations& d) override {
        velocity_ = sph_fields::velocity(d);
        rho_ = sph_fields::rho(d);
        pressure_ = sph_fields::pressure(d);
        accel_ = sph_fields::accel(d);
        drho_ = sph_fields::drho(d);
        cv_ = sph_fields::cv(d);
        kind_ = d.store().kind_field();

        // The EOS runs on rho^{n+1/2} before the corrector's forces, and on rho^{n+1} at the end
        // of the step (after the boundary clamp), so snapshots and probes see a pressure that
        // matches the density, and the next predictor needs no EOS of its own.
        d.node("eos", stage::kEos, phase_bit(Phase::corrector))
            .reads(field_res("rho"))
            .writes(field_res("pressure"))
            .body = [this](NodeContext& c) { eos(c); };
        d.node("eos_end", stage::kPost + 5, phase_bit(Phase::corrector))
            .reads(field_res("rho"))
            .writes(field_res("pressure"))
            .body = [this](NodeContext& c) { eos(c); };
        d.node("forces", stage::kForces)
            .reads(struct_res("cell_list"))
            .reads(field_res("position"))
            .reads(field_res("kind"))
            .reads(field_res("velocity"))
            .reads(field_res("rho"))
            .reads(field_res("pressure"))
            .accumulates(field_res("accel"))
            .writes(field_res("drho"))
            .writes(field_res("cv"))
            .pair_pass(support2(), [this](NodeContext& c) { return forces(c); });
    }

    /// Before any particle: how much of each fill lies where the boundary module removes
    /// fluid (in wall material or closer than dp/2 to it). All of it is an error; part of it
    /// (a fill drawn through an obstacle or into the ground, as a box of debris on a slope
    /// is) is a log line with the share.
    void check_geometry(Simulation& sim) override {
        const auto& walls = sim.shared<WallGeometry>("walls");
        double total = 0;
        for (const auto& fl : fills_) {
            const auto n = lattice(fl);
            total += double(n[0]) * double(n[1]) * double(n[2]);
        }
        sim.store().check_room(total, "the fluid fills");
        for (const auto& fl : fills_) {
            const auto o = walls.overlap(fl.lo, p_.dp, lattice(fl), 0.5 * p_.dp);
            if (o.fraction == 0)
                continue;
            if (o.fraction == 1)
                throw Error(fl.line + ": fill '" + fl.where + "' lies entirely in wall material (" +
                            join(o.walls) + "): it would make no fluid");
            log::info("sph: fill '{}' ({}): {:.1f} % of it lies in wall material or within dp/2 "
                      "of it ({}); those particles are removed at set-up",
                      fl.where, fl.line, 100 * o.fraction, join(o.walls));
        }
    }

    /// Particles per axis of a fill: floor, so that particle volumes stay inside the box
    /// (never overlapping a wall at max).
    std::array<long, 3> lattice(const Fill& fl) const {
        std::array<long, 3> n;
        for (int a = 0; a < 3; ++a)
            n[a] =
                std::max(1L, static_cast<long>(std::floor((fl.hi[a] - fl.lo[a]) / p_.dp + 1e-9)));
        return n;
    }

    void create_particles(Simulation& sim) override {
        auto& st = sim.store();
        for (const auto& fl : fills_) {
            const auto n = lattice(fl);
            for (long k = 0; k < n[2]; ++k)
                for (long j = 0; j < n[1]; ++j)
                    for (long i = 0; i < n[0]; ++i)
                        st.add(Kind::fluid, fl.lo + p_.dp * Vec3d(i + 0.5, j + 0.5, k + 0.5));
        }
        if (fills_.empty())
            log::warn("case has no [[fluid.box]]: no fluid particles");
    }

    /// Hydrostatic density for the fill's own free surface (PHYSICS.md §1); boundary particles
    /// under a fill's footprint get the same profile (never below rho0), others rho0.
    void initialize(Simulation& sim) override {
        auto& st = sim.store();
        auto rho = st.get<float>(rho_);
        const auto pos = st.positions();
        const auto kind = st.kinds();
        const double g = p_.g_hydro.norm();
        const Vec3d up = g > 0 ? Vec3d(-p_.g_hydro / g) : Vec3d(0, 0, 1);
        auto hydro = [&](double depth) {
            return static_cast<float>(
                p_.rho0 *
                std::pow(1.0 + p_.rho0 * g * std::max(depth, 0.0) / p_.B, 1.0 / p_.gamma));
        };
        auto surface = [&](const Fill& fl) { return std::max(up.dot(fl.hi), up.dot(fl.lo)); };
        for (std::size_t i = 0; i < st.size(); ++i)
            rho[i] = static_cast<float>(p_.rho0);
        // Each fluid particle takes the profile of the first fill that contains it (particles may
        // have been removed where fills overlap walls, so index ranges are not kept).
        for (std::size_t i = 0; i < st.size(); ++i) {
            if (kind[i] != static_cast<std::uint8_t>(Kind::fluid))
                continue;
            for (const auto& fl : fills_)
                if ((pos[i].array() >= fl.lo.array()).all() &&
                    (pos[i].array() <= fl.hi.array()).all()) {
                    rho[i] = hydro(surface(fl) - up.dot(pos[i]));
                    break;
                }
        }
        const double margin = kernel_.support();
        for (std::size_t i = 0; i < st.size(); ++i) {
            if (kind[i] != static_cast<std::uint8_t>(Kind::boundary))
                continue;
            for (const auto& fl : fills_) {
                // Footprint test on the axes across gravity.
                bool under = true;
                for (int a = 0; a < 3; ++a)
                    if (std::abs(up[a]) < 0.5 &&
                        (pos[i][a] < fl.lo[a] - margin || pos[i][a] > fl.hi[a] + margin))
                        under = false;
                if (under)
                    rho[i] = std::max(rho[i], hydro(surface(fl) - up.dot(pos[i])));
            }
        }
        auto pr = st.get<float>(pressure_);
        for (std::size_t i = 0; i < st.size(); ++i)
            pr[i] = tait_pressure(p_, rho[i]);
        initial_fluid_ = st.count(Kind::fluid);
        log::info("sph: dp {} m, h {:.4g} m, c0 {:.4g} m/s, rho0 {}, {} fluid particles", p_.dp,
                  p_.h, p_.c0, p_.rho0, initial_fluid_);
    }

    void sample(Simulation& sim) override {
        const auto& st = sim.store();
        const auto v = st.get<Vec3f>(velocity_);
        const auto kind = st.kinds();
        for (std::size_t i = 0; i < st.size(); ++i)
            if (kind[i] == static_cast<std::uint8_t>(Kind::fluid))
                max_speed_ = std::max(max_speed_, static_cast<double>(v[i].norm()));
    }

    void save_state(const Simulation&, StateWriter& w) const override {
        w.put("max_speed", max_speed_);
    }
    void load_state(Simulation&, const StateReader& r) override { r.get("max_speed", max_speed_); }

    void report(const Simulation& sim, toml::table& m) override {
        m.insert("max_fluid_speed", max_speed_);
        const std::size_t now = sim.store().count(Kind::fluid);
        m.insert("fluid_mass", toml::table{{"particle_mass", p_.mass},
                                           {"initial", p_.mass * double(initial_fluid_)},
                                           {"final", p_.mass * double(now)},
                                           {"excluded", p_.mass * double(initial_fluid_ - now)}});
        m.insert("sph", toml::table{{"dp", p_.dp}, {"h", p_.h}, {"c0", p_.c0}, {"B", p_.B}});
    }

private:
    void eos(NodeContext& c) {
        auto rho = c.read<float>(rho_);
        auto p = c.write<float>(pressure_);
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rho.size(), 4096),
                          [&](const tbb::blocked_range<std::size_t>& r) {
                              for (std::size_t i = r.begin(); i < r.end(); ++i)
                                  p[i] = eos_pressure(p_.B, p_.rho0, p_.gamma, rho[i]);
                          });
    }

    /// The fluid force pass on gather_batched: fluid i sees all neighbours (delta-SPH from the
    /// fluid ones), boundary-like i only fluid neighbours (continuity).
    struct ForceKernel {
        const SphConst& c;
        std::span<const std::uint8_t> kind;
        const float* vel;
        const float* rho;
        const float* pres;
        std::span<Vec3f> accel;
        std::span<float> drho, cv;
        Vec3f g;
        float support2;
        bool walls_set; ///< mDBC: wall particles take no density rate (WallGeometry::density_set)
        using Acc = SphLanes;
        bool active(Index i) const {
            return kind[i] != static_cast<std::uint8_t>(Kind::excluded) &&
                   !(walls_set && kind[i] == static_cast<std::uint8_t>(Kind::boundary));
        }
        bool fluid_only(Index i) const { return kind[i] != static_cast<std::uint8_t>(Kind::fluid); }
        /// Another module may ask the cell list for a radius beyond the kernel's 2h.
        float radius2() const { return support2; }
        void begin(Index, Acc& a) const { a.clear(); }
        void batch(Index i, Acc& a, const NeighborBatch::Part& part, int which) const {
            const SphSelf si{vel[3 * i], vel[3 * i + 1], vel[3 * i + 2], rho[i], pres[i]};
            const SphNeighbours nb{vel, rho, pres};
            if (kind[i] != static_cast<std::uint8_t>(Kind::fluid))
                sph_batch<false, false>(c, si, part, nb, a); // only fluid neighbours come here
            else if (which == 0 && c.delta_coef != 0)
                sph_batch<true, true>(c, si, part, nb, a);
            else
                sph_batch<true, false>(c, si, part, nb, a);
        }
        void end(Index i, const Acc& a) const {
            const SphPairTerms t = a.reduce();
            const bool fi = kind[i] == static_cast<std::uint8_t>(Kind::fluid);
            accel[i] += fi ? Vec3f(t.accel + g) : Vec3f::Zero();
            drho[i] = t.drho;
            cv[i] = t.cv;
        }
    };

    float support2() const { return static_cast<float>(kernel_.support() * kernel_.support()); }

    /// sph.forces: its pass (the engine runs it alone or sharing hbp.strain_rate's search).
    std::unique_ptr<PairPass> forces(NodeContext& c) {
        const auto vel = c.read<Vec3f>(velocity_);
        return make_pass(ForceKernel{
            consts_, c.read<std::uint8_t>(kind_), reinterpret_cast<const float*>(vel.data()),
            c.read<float>(rho_).data(), c.read<float>(pressure_).data(), c.accum<Vec3f>(accel_),
            c.write<float>(drho_), c.write<float>(cv_), p_.gravity.cast<float>(), support2(),
            walls_->density_set});
    }

    SphParams p_;
    WendlandC2 kernel_;
    SphConst consts_;
    double rho_min_ = 0.7, rho_max_ = 1.3;
    std::vector<Fill> fills_;
    Simulation* sim_ = nullptr;
    const WallGeometry* walls_ = nullptr; ///< the boundary module's (its density_set)
    FieldId velocity_ = 0, rho_ = 0, pressure_ = 0, accel_ = 0, drho_ = 0, cv_ = 0, kind_ = 0;
    std::size_t initial_fluid_ = 0;
    double max_speed_ = 0;
};

} // namespace

void register_module_sph(Registry& r) {
    r.add("sph", [] { return std::make_unique<SphModule>(); });
}

} // namespace sabo
