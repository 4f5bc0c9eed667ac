// The hbp module (PHYSICS.md §2 basal treatment, §3): Herschel-Bulkley-Papanastasiou viscous
// forces with a Mohr-Coulomb yield stress. With viscous = "explicit" (the default), two nodes:
//   hbp.strain_rate  velocity gradient (ghost velocities at walls), |gd|, eta per particle, and
//                    the viscous time-step limit 0.125 h^2 / max(eta / rho);
//   hbp.forces       the viscous acceleration (Morris form, or the stress divergence), accumulated
//                    into accel like the other force nodes.
// With viscous = "implicit" (Morris form): hbp.strain_rate also fills the viscous system's rows
// (viscous_solver.hpp) and sets no time-step limit; hbp.viscous_solve, after the explicit
// forces are summed, solves (I - c A(eta)) v = v^base + c accel (c = dt/2 in the predictor, dt
// in the corrector) and adds the viscous acceleration (v - v*)/c to accel, so the integrator
// takes the implicit velocity. Enabled by a [fluid.rheology] table; without one the module adds
// nothing to the step. The pair terms of both passes are the SIMD kernels of hbp_batch.hpp on
// the batched pair driver (gather_batched).
#include "hbp/hbp_batch.hpp"
#include "hbp/hbp_kernels.hpp"
#include "hbp/rheology.hpp"
#include "hbp/viscous_solver.hpp"
#include "sph/fields.hpp"

#include "core/log.hpp"
#include "io/output.hpp"
#include "module/registry.hpp"
#include "neighbor/kernel.hpp"
#include "neighbor/pair_pass.hpp"
#include "runtime/simulation.hpp"

#include <tbb/parallel_reduce.h>

#include <numbers>
#include <sstream>

namespace sabo {
namespace {

using hbp::Basal;
using hbp::ForceKernel;
using hbp::Form;
using hbp::kFluid;
using hbp::StrainKernel;

const char* basal_name(Basal b) {
    return b == Basal::noslip ? "noslip" : b == Basal::freeslip ? "freeslip" : "coulomb";
}

class HbpModule final : public Module {
public:
    std::string name() const override { return "hbp"; }
    /// Reads the sph module's parameters (dp, h, ...) in configure().
    std::vector<std::string> dependencies() const override { return {"sph"}; }
    std::string description() const override {
        return "Herschel-Bulkley-Papanastasiou viscosity with Mohr-Coulomb yield stress; "
               "Morris or stress-divergence viscous force; basal noslip/freeslip/coulomb";
    }

    void configure(Simulation& sim, Section root) override {
        Section fluid = root.table("fluid");
        active_ = fluid.has("rheology");
        if (!active_)
            return;
        Section s = fluid.table("rheology");
        const auto model =
            s.choice("model", {"newtonian", "bingham", "herschel_bulkley", "hbp"}, "hbp");
        using M = Rheology::Model;
        r_.model = model == "newtonian"          ? M::newtonian
                   : model == "bingham"          ? M::bingham
                   : model == "herschel_bulkley" ? M::herschel_bulkley
                                                 : M::hbp;
        r_.K = s.number("K", Range::ge(0).because("consistency, Pa s^n"));
        if (r_.model == M::herschel_bulkley || r_.model == M::hbp)
            r_.n = s.number("n", Range::gt(0).le(5).because("flow index"), 1.0);
        if (r_.model == M::hbp)
            r_.m = s.number("m", Range::gt(0).because("Papanastasiou exponent, s"));
        if (r_.model != M::newtonian) {
            if (s.has("tau_y") && (s.has("coh") || s.has("phi_deg")))
                s.fail("tau_y", "give either tau_y or coh and phi_deg, not both");
            if (s.has("tau_y")) {
                r_.coh = s.number("tau_y", Range::ge(0).because("yield stress, Pa"));
            } else {
                r_.coh = s.number("coh", Range::ge(0).because("cohesion, Pa"), 0.0);
                const double phi = s.number(
                    "phi_deg", Range::ge(0).lt(90).because("friction angle, degrees"), 0.0);
                r_.tan_phi = std::tan(phi * std::numbers::pi / 180.0);
                r_.lambda_p = s.number("lambda_p", Range::ge(0).le(1), 1.0);
            }
        }
        if (s.has("eta_max")) {
            r_.eta_max = s.number("eta_max", Range::gt(0).because("viscosity cap, Pa s"));
        }
        const bool ideal_yield = (r_.model == M::bingham || r_.model == M::herschel_bulkley) &&
                                 (r_.coh > 0 || r_.tan_phi > 0);
        if ((ideal_yield || (r_.model == M::herschel_bulkley && r_.n < 1)) &&
            !std::isfinite(r_.eta_max))
            s.fail("eta_max", "is required by the ideal '" + model +
                                  "' law, whose viscosity is unbounded at rest (or use "
                                  "model = \"hbp\")");
        form_ = s.choice("form", {"morris", "stress"}, "morris") == "stress" ? Form::stress
                                                                             : Form::morris;
        implicit_ = s.choice("viscous", {"explicit", "implicit"}, "explicit") == "implicit";
        if (implicit_) {
            if (form_ == Form::stress)
                s.fail("viscous", "\"implicit\" solves the Morris form; with form = \"stress\" "
                                  "use viscous = \"explicit\"");
            tolerance_ = s.number(
                "tolerance",
                Range::gt(0).lt(1).because("relative residual ||b - M v|| / ||b|| of the solve"),
                tolerance_);
            max_iterations_ = static_cast<int>(s.integer(
                "max_iterations", Range::ge(1).le(1e6).because("conjugate-gradient iterations"),
                max_iterations_));
        }
        Section b = root.table("boundary");
        const auto basal = b.choice("basal", {"noslip", "freeslip", "coulomb"}, "noslip");
        basal_ = basal == "noslip"     ? Basal::noslip
                 : basal == "freeslip" ? Basal::freeslip
                                       : Basal::coulomb;
        if (basal_ == Basal::coulomb) {
            mu_base_ = b.number("mu_base", Range::ge(0).because("basal friction coefficient"));
            if (implicit_)
                b.fail("basal", "\"coulomb\" caps the wall traction, which the implicit "
                                "viscous solve does not do; use fluid.rheology.viscous = "
                                "\"explicit\" or basal = \"noslip\" / \"freeslip\"");
        }
        h_ = sim.param("h");
        dp_ = sim.param("dp");
        mass_ = sim.param("mass");
        kernel_ = WendlandC2(h_);
        consts_ = HbpConst(mass_, h_, kernel_);
        // The implicit solve takes the viscous term out of the time-step limit.
        if (!implicit_)
            limit_ = sim.add_dt_limit("viscous");
        // For the blocks' fluid force (the reaction of the viscous term on block and wall
        // particles): the Morris term's regularisation, whether walls are no-slip, and whether
        // the fluid's velocity in it is the implicit solve's (field viscous_velocity).
        sim.set_param("hbp.eta2", 0.01 * h_ * h_);
        sim.set_param("hbp.noslip_walls", basal_ == Basal::noslip ? 1.0 : 0.0);
        sim.set_param("hbp.implicit", implicit_ ? 1.0 : 0.0);
        sim_ = &sim;
    }

    void declare(Declarations& d) override {
        if (!active_)
            return;
        viscosity_ = d.field(
            "viscosity", {.type = FieldType::f32, .kinds = kind_bit(Kind::fluid), .output = true});
        shear_rate_ = d.field(
            "shear_rate", {.type = FieldType::f32, .kinds = kind_bit(Kind::fluid), .output = true});
        velocity_ = sph_fields::velocity(d);
        rho_ = sph_fields::rho(d);
        pressure_ = sph_fields::pressure(d);
        accel_ = sph_fields::accel(d);
        kind_ = d.store().kind_field();
        id_ = d.store().id_field();

        auto& sr = d.node("strain_rate", stage::kRates)
                       .reads(struct_res("cell_list"))
                       .reads(field_res("position"))
                       .reads(field_res("kind"))
                       .reads(field_res("velocity"))
                       .reads(field_res("rho"))
                       .writes(field_res("viscosity"))
                       .writes(field_res("shear_rate"));
        sr.writes(struct_res("hbp.counters"));
        if (implicit_)
            sr.writes(struct_res("hbp.viscous_system"));
        else
            sr.writes(global_res("dt_limit.viscous")).reads(field_res("id"));
        // Only a pressure-dependent yield stress waits for the EOS.
        if (r_.pressure_dependent())
            sr.reads(field_res("pressure"));
        if (form_ == Form::stress)
            sr.writes(struct_res("hbp.stress"));
        sr.pair_pass(static_cast<float>(kernel_.support() * kernel_.support()),
                     [this](NodeContext& c) { return strain_rate(c); });

        if (implicit_) {
            declare_solve(d);
            return;
        }
        auto& f = d.node("forces", stage::kForces)
                      .reads(struct_res("cell_list"))
                      .reads(field_res("position"))
                      .reads(field_res("kind"))
                      .reads(field_res("velocity"))
                      .reads(field_res("rho"))
                      .reads(field_res("viscosity"))
                      .accumulates(field_res("accel"));
        if (basal_ == Basal::coulomb)
            f.reads(field_res("pressure"));
        if (form_ == Form::stress)
            f.reads(struct_res("hbp.stress"));
        f.body = [this](NodeContext& c) { forces(c); };
    }

    /// hbp.viscous_solve: after the explicit forces are summed (it reads accel) and before the
    /// CFL reduction and the integrator, which then see the viscous acceleration in accel.
    void declare_solve(Declarations& d) {
        viscous_velocity_ =
            d.field("viscous_velocity",
                    {.type = FieldType::vec3f, .kinds = kind_bit(Kind::fluid), .sortable = false});
        // The last solve's viscous acceleration: the next solve's initial guess. State, so that a
        // resumed run starts its first solve from the same guess.
        viscous_accel_ =
            d.field("viscous_accel",
                    {.type = FieldType::vec3f, .kinds = kind_bit(Kind::fluid), .state = true});
        velocity_n_ = d.field("velocity_n", {.type = FieldType::vec3f});
        // The corrector's base velocity is v^n, which the predictor saves (velocity_n).
        d.node("viscous_solve", stage::kForces + 3)
            .writes(struct_res("hbp.viscous_system"))
            .reads(field_res("kind"))
            .reads(field_res("viscosity"))
            .reads(field_res("rho"))
            .reads(field_res("velocity"))
            .reads(field_res("velocity_n"))
            .reads(global_res("dt"))
            .writes(field_res("accel"))
            .writes(field_res("viscous_velocity"))
            .writes(field_res("viscous_accel"))
            .writes(struct_res("hbp.solver_stats"))
            .body = [this](NodeContext& c) { solve(c); };
    }

    void initialize(Simulation& sim) override {
        if (!active_)
            return;
        auto& st = sim.store();
        has_blocks_ = st.count(Kind::block) > 0;
        setup_ = {consts_, r_, fluid_neighbours_only(), basal_, mu_base_};
        auto eta = st.get<float>(viscosity_);
        std::fill(eta.begin(), eta.end(), 0.0f);
        auto gd = st.get<float>(shear_rate_);
        std::fill(gd.begin(), gd.end(), 0.0f);
        log::info("hbp: model {}, K {} Pa s^n, n {}, {}tau_y = {} + {} max(p,0) tan({:.4g} deg), "
                  "eta_max {}, {} form, basal {}",
                  model_name(), r_.K, r_.n,
                  r_.model == Rheology::Model::hbp ? "m " + std::to_string(r_.m) + " s, " : "",
                  r_.coh, r_.lambda_p, std::atan(r_.tan_phi) * 180 / std::numbers::pi,
                  std::isfinite(r_.eta_max) ? std::to_string(r_.eta_max) : "none",
                  form_ == Form::morris ? "Morris" : "stress-divergence", basal_name(basal_));
    }

    /// The first step starts from rest (|gd| = 0), where the viscosity is largest.
    double initial_dt(const Simulation& sim) const override {
        if (!active_ || implicit_)
            return Module::initial_dt(sim);
        const auto& st = sim.store();
        const auto kind = st.kinds();
        const auto rho = st.get<float>(rho_);
        const auto p = st.get<float>(pressure_);
        double nu = 0;
        for (std::size_t i = 0; i < st.size(); ++i)
            if (kind[i] == kFluid)
                nu = std::max(nu, r_.rest_viscosity(r_.yield_stress(p[i])) / rho[i]);
        // The CFL factor when the cfl module is enabled (it publishes it), else the bare limit.
        const double cfl = sim.has_param("cfl") ? sim.param("cfl") : 1.0;
        return nu > 0 ? cfl * 0.125 * h_ * h_ / nu : Module::initial_dt(sim);
    }

    /// What the module carries between steps (checkpoints): the stress form's stresses, the
    /// counters and maxima run.json reports.
    template <class IO, class Self> static void carried(IO io, Self& m) {
        if (!m.active_)
            return;
        io("stress", *m.stress_);
        io("fluid_evals", m.counters_->fluid_evals);
        io("capped_evals", m.counters_->capped_evals);
        io("capped_steps", m.counters_->capped_steps);
        io("max_eta", m.counters_->max_eta);
        if (m.implicit_) {
            io("solver_total", m.solver_->total);
            io("solver_interval", m.solver_->interval);
        }
    }
    void save_state(const Simulation&, StateWriter& w) const override {
        carried(StateSave{w}, *this);
    }
    void load_state(Simulation&, const StateReader& r) override { carried(StateLoad{r}, *this); }

    void report(const Simulation&, toml::table& m) override {
        if (!active_)
            return;
        toml::table t{{"model", model_name()},
                      {"K", r_.K},
                      {"n", r_.n},
                      {"form", form_ == Form::morris ? "morris" : "stress"},
                      {"basal", basal_name(basal_)},
                      {"max_viscosity", counters_->max_eta}};
        if (r_.model == Rheology::Model::hbp)
            t.insert("m", r_.m);
        if (r_.model != Rheology::Model::newtonian) {
            t.insert("coh", r_.coh); // the constant part of tau_y (tau_y itself when given so)
            t.insert("phi_deg", std::atan(r_.tan_phi) * 180 / std::numbers::pi);
            t.insert("lambda_p", r_.lambda_p);
        }
        if (basal_ == Basal::coulomb)
            t.insert("mu_base", mu_base_);
        t.insert("viscous", implicit_ ? "implicit" : "explicit");
        if (implicit_) {
            const SolverStats& st = solver_->total;
            t.insert(
                "viscous_solver",
                toml::table{{"method", "Jacobi-preconditioned conjugate gradient"},
                            {"tolerance", tolerance_},
                            {"max_iterations", max_iterations_},
                            {"solves", st.solves},
                            {"iterations", st.iterations},
                            {"mean_iterations", st.mean()},
                            {"max_iterations_used", st.max_iterations},
                            {"max_residual", st.max_residual},
                            {"last_iterations", st.last_iterations},
                            {"last_residual", st.last_residual},
                            {"neighbours_per_row",
                             sys_->rows() ? double(sys_->filled()) / double(sys_->rows()) : 0.0},
                            {"series", "viscous_solver.csv"}});
        }
        if (std::isfinite(r_.eta_max)) {
            t.insert("eta_max", r_.eta_max);
            const Counters& n = *counters_;
            t.insert("eta_max_bound",
                     toml::table{{"evaluations", n.capped_evals},
                                 {"fraction", n.fluid_evals > 0
                                                  ? double(n.capped_evals) / double(n.fluid_evals)
                                                  : 0.0},
                                 {"half_steps", n.capped_steps},
                                 {"note", "particle evaluations (and half-steps with at least "
                                          "one) where the cap eta_max bound"}});
        }
        m.insert("rheology", std::move(t));
    }

private:
    std::string model_name() const {
        static const char* kNames[] = {"newtonian", "bingham", "herschel_bulkley", "hbp"};
        return kNames[static_cast<int>(r_.model)];
    }

    /// Free slip needs only fluid neighbours, unless blocks (always no-slip) are present.
    bool fluid_neighbours_only() const { return basal_ == Basal::freeslip && !has_blocks_; }

    struct Stats {
        double nu = 0;  ///< max eta / rho (non-finite counts as the largest double)
        double eta = 0; ///< max eta
        std::size_t index = std::numeric_limits<std::size_t>::max(); ///< of max eta / rho
        std::int64_t capped = 0, fluid = 0;
        static Stats join(const Stats& a, const Stats& b) {
            Stats s = (a.nu > b.nu || (a.nu == b.nu && a.index < b.index)) ? a : b;
            s.eta = std::max(a.eta, b.eta);
            s.capped = a.capped + b.capped;
            s.fluid = a.fluid + b.fluid;
            return s;
        }
    };

    /// hbp.strain_rate: its pass (the engine runs it alone or sharing sph.forces' search), and
    /// after it the rows' coefficients and the statistics (strain_rate_end).
    std::unique_ptr<PairPass> strain_rate(NodeContext& c) {
        const std::size_t n = c.size();
        std::span<Sym6> stress;
        if (form_ == Form::stress) {
            std::vector<Sym6>& all = c.write(stress_);
            if (all.size() < n)
                all.resize(n); // grows only when the particle count grows (never in a run)
            stress = std::span<Sym6>(all.data(), n);
        }
        ViscousSystem* sys = implicit_ ? &c.write(sys_) : nullptr;
        const auto kind = c.read<std::uint8_t>(kind_);
        const auto vel = c.read<Vec3f>(velocity_);
        const auto rho_in = c.read<float>(rho_);
        auto make = [&](auto implicit) {
            return StrainKernel<decltype(implicit)::value>{
                setup_,
                kind,
                vel,
                rho_in,
                r_.pressure_dependent() ? c.read<float>(pressure_) : std::span<const float>{},
                c.write<float>(viscosity_),
                c.write<float>(shear_rate_),
                stress,
                static_cast<float>(kernel_.support() * kernel_.support()),
                sys,
                hbp::neighbours(kind, vel, rho_in),
                hbp::wall_kinds(basal_)};
        };
        if (implicit_) {
            start_rows(*sys, kind, kernel_.support() / dp_);
            const auto k = make(std::true_type{});
            return make_pass(k, [this, &c, k, sys] {
                ViscousSystem& s = *sys;
                if (s.overflow) {
                    // The rows did not fit: room for them and 1/8 more (the neighbour count
                    // grows with compression), then build again, alone (its results are the
                    // same bits as in a shared search). The old arrays go first, so the peak
                    // is the new size alone.
                    const std::uint64_t need = s.entries() + s.entries() / 8;
                    std::vector<std::uint32_t>().swap(s.col);
                    std::vector<float>().swap(s.coef);
                    s.col.resize(need);
                    s.coef.resize(need);
                    s.begin_build();
                    gather_batched(c.read(sim_->cell_list()), k);
                }
                strain_rate_end(c); // the solve finishes the rows (viscous_solver.hpp)
            });
        }
        return make_pass(make(std::false_type{}), [this, &c] { strain_rate_end(c); });
    }

    void strain_rate_end(NodeContext& c) {
        const std::size_t n = c.size();
        const auto kind = c.read<std::uint8_t>(kind_);
        // Viscous limit and cap statistics, in a reduction whose result does not depend on
        // the partition (max with index tie-break, integer counts).
        const auto eta = c.read<float>(viscosity_);
        const auto rho = c.read<float>(rho_);
        const float cap = static_cast<float>(r_.eta_max);
        const Stats s = tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, n, 4096), Stats{},
            [&](const tbb::blocked_range<std::size_t>& r, Stats st) {
                for (std::size_t i = r.begin(); i < r.end(); ++i) {
                    if (kind[i] != kFluid)
                        continue;
                    ++st.fluid;
                    st.capped += eta[i] >= cap;
                    double nu = double(eta[i]) / double(rho[i]);
                    if (!std::isfinite(nu))
                        nu = std::numeric_limits<double>::max();
                    if (nu > st.nu) { // ascending i: the first of equal ones stays
                        st.nu = nu;
                        st.index = i;
                    }
                    st.eta = std::max(st.eta, double(eta[i]));
                }
                return st;
            },
            Stats::join);
        if (limit_) {
            DtLimit& l = c.write(limit_);
            l.dt = s.nu > 0 ? 0.125 * h_ * h_ / s.nu : std::numeric_limits<double>::infinity();
            l.id = s.index < n ? c.read<ParticleId>(id_)[s.index]
                               : std::numeric_limits<std::uint64_t>::max();
        }
        Counters& count = c.write(counters_);
        count.fluid_evals += s.fluid;
        count.capped_evals += s.capped;
        count.capped_steps += s.capped > 0;
        count.max_eta = std::max(count.max_eta, s.eta);
    }

    void forces(NodeContext& c) {
        const float support2 = static_cast<float>(kernel_.support() * kernel_.support());
        const auto kind = c.read<std::uint8_t>(kind_);
        const auto vel = c.read<Vec3f>(velocity_);
        const auto rho = c.read<float>(rho_);
        const auto pres =
            basal_ == Basal::coulomb ? c.read<float>(pressure_) : std::span<const float>{};
        const auto eta = c.read<float>(viscosity_);
        auto accel = c.accum<Vec3f>(accel_);
        HbpNeighbours nb = hbp::neighbours(kind, vel, rho);
        nb.eta = eta.data();
        nb.p = pres.data();
        static_assert(sizeof(Sym6) == 6 * sizeof(float));
        const std::span<const Sym6> stress =
            form_ == Form::stress ? std::span<const Sym6>(c.read(stress_).data(), c.size())
                                  : std::span<const Sym6>{};
        const CellList& cells = c.read(sim_->cell_list());
        nb.stress = stress.empty() ? nullptr : stress.front().c;
        if (form_ == Form::morris)
            gather_batched(cells,
                           ForceKernel<Form::morris>{setup_, kind, vel, rho, pres, eta, stress,
                                                     accel, support2, nb, hbp::wall_kinds(basal_)});
        else
            gather_batched(cells,
                           ForceKernel<Form::stress>{setup_, kind, vel, rho, pres, eta, stress,
                                                     accel, support2, nb, hbp::wall_kinds(basal_)});
    }

    // --- implicit viscosity -------------------------------------------------------------------

    /// hbp.viscous_solve: v* = v^base + c accel (the explicit update without viscosity), the
    /// solve from the guess v* + c a_visc (the last solve's viscous acceleration), then accel +=
    /// (v - v*) / c, which the integrator turns into v.
    void solve(NodeContext& c) {
        const bool pred = c.phase() == Phase::predictor;
        const double cdt = (pred ? 0.5 : 1.0) * c.step().dt;
        const auto vel = c.read<Vec3f>(velocity_);
        const auto vel_n = c.read<Vec3f>(velocity_n_);
        auto accel = c.write<Vec3f>(accel_);
        auto vvel = c.write<Vec3f>(viscous_velocity_);
        auto vacc = c.write<Vec3f>(viscous_accel_);
        ViscousSystem& s = c.write(sys_);
        const auto eta = c.read<float>(viscosity_);
        const auto rho = c.read<float>(rho_);
        const std::size_t n = s.rows();
        rhs_.resize(n);
        x_.resize(n);
        eta_c_.resize(n);
        rho_c_.resize(n);
        viscous_detail::pfor(n, [&](std::size_t a) {
            const Index i = s.particle[a];
            const Vec3f& base = pred ? vel[i] : vel_n[i];
            rhs_[a] = base.cast<double>() + cdt * accel[i].cast<double>();
            x_[a] = rhs_[a] + cdt * vacc[i].cast<double>();
            eta_c_[a] = eta[i];
            rho_c_[a] = rho[i];
        });
        const SolveResult r = solve_viscous(s, cdt, rhs_, x_, tolerance_, max_iterations_, work_,
                                            RowFinish{eta_c_, rho_c_});
        Solver& stats = c.write(solver_);
        stats.total.add(r);
        stats.interval.add(r);
        if (!r.converged) {
            std::ostringstream o;
            o << "step " << c.step().step << " (t = " << c.step().time << " s, "
              << phase_name(c.phase()) << "): the implicit viscous solve did not converge in "
              << r.iterations << " iterations (relative residual " << r.residual
              << ", fluid.rheology.tolerance " << tolerance_
              << "); raise fluid.rheology.max_iterations or lower sph.cfl";
            throw Error(o.str());
        }
        viscous_detail::pfor(n, [&](std::size_t a) {
            const Index i = s.particle[a];
            const Vec3f av = ((x_[a] - rhs_[a]) / cdt).cast<float>();
            accel[i] += av;
            vacc[i] = av;
            vvel[i] = x_[a].cast<float>();
        });
    }

    void sample(Simulation& sim) override {
        if (!active_ || !implicit_)
            return;
        if (!csv_.is_open())
            csv_ =
                CsvWriter(sim.out_dir() / "viscous_solver.csv",
                          {"time_s", "solves", "mean_iterations", "max_iterations", "max_residual"},
                          9, sim.resumed_at());
        SolverStats& s = solver_->interval;
        csv_.row(
            {sim.time(), double(s.solves), s.mean(), double(s.max_iterations), s.max_residual});
        s = {};
    }

    bool implicit_ = false;
    double tolerance_ = 1e-6;
    int max_iterations_ = 500;
    double dp_ = 1;
    // What the nodes share, each reached through its handle (struct:hbp.*). rhs_, x_, eta_c_,
    // rho_c_ and work_ are hbp.viscous_solve's own scratch.
    ViscousSystem sys_own_;
    Shared<ViscousSystem> sys_{struct_res("hbp.viscous_system"), sys_own_};
    std::vector<Vec3d> rhs_, x_;
    std::vector<float> eta_c_, rho_c_; ///< the rows' viscosity and density, compact numbering
    SolverWork work_;
    /// Solves over the run and since the last sample (viscous_solver.csv).
    struct Solver {
        SolverStats total, interval;
    };
    Solver solver_own_;
    Shared<Solver> solver_{struct_res("hbp.solver_stats"), solver_own_};
    CsvWriter csv_;
    FieldId viscous_velocity_ = 0, viscous_accel_ = 0, velocity_n_ = 0;

    bool active_ = true; // `sabo modules` (no case) lists the nodes
    Rheology r_;
    Form form_ = Form::morris;
    Basal basal_ = Basal::noslip;
    bool has_blocks_ = false;
    double mu_base_ = 0, h_ = 1, mass_ = 1;
    WendlandC2 kernel_;
    HbpConst consts_;
    hbp::KernelSetup setup_; ///< what the pair kernels see of the above (initialize())
    Simulation* sim_ = nullptr;
    Shared<DtLimit> limit_;        ///< explicit viscosity only
    std::vector<Sym6> stress_own_; ///< the stress form's stresses, of hbp.strain_rate
    Shared<std::vector<Sym6>> stress_{struct_res("hbp.stress"), stress_own_};
    FieldId viscosity_ = 0, shear_rate_ = 0, velocity_ = 0, rho_ = 0, pressure_ = 0, accel_ = 0,
            kind_ = 0, id_ = 0;
    /// What run.json reports of the viscosity (hbp.strain_rate counts it).
    struct Counters {
        std::int64_t fluid_evals = 0, capped_evals = 0, capped_steps = 0;
        double max_eta = 0;
    };
    Counters counters_own_;
    Shared<Counters> counters_{struct_res("hbp.counters"), counters_own_};
};

} // namespace

void register_module_hbp(Registry& r) {
    r.add("hbp", [] { return std::make_unique<HbpModule>(); });
}

} // namespace sabo
