// The bonds module (PHYSICS.md §5): elastic-plastic bonds between the constituent particles of
// neighbouring blocks of one structure (and, as an option, between blocks and the walls they rest
// on: the foundation), with strengths degraded by alpha. The law is in bond_law.hpp.
//
// Node:
//   bonds.forces  (stage 30) every bond's force from the body table alone (positions and
//                 velocities of the bond's two points follow from each block's centre, frame,
//                 velocity and spin), then the force and torque on each block, summed over its
//                 bonds in bond order; the bond time-step limit. It reads no particle field and
//                 no cell list, so the graph runs it beside the fluid's pair forces. The state
//                 (spring, plastic slip, breakage) is committed in the corrector only.
// blocks.sum adds the result to each block (a BlockSystem wrench source). With the DEM
// sub-cycle ([blocks] subcycle) the node does nothing: blocks.integrate evaluates the bonds at
// each sub-step through the source's hooks, on a working copy of the states committed after
// the step's corrector.
//
// [bonds] mode = "literal" makes no bond and instead scales the contact force between blocks
// of one structure by (1 - alpha): the method's literal F = F_fb + (1 - alpha) F_pb, kept for
// comparison (at alpha = 1 the blocks of a structure then pass through each other).
#include "bonds/bond_law.hpp"
#include "bonds/bond_table.hpp"

#include "blocks/block_system.hpp"
#include "core/log.hpp"
#include "module/registry.hpp"
#include "runtime/simulation.hpp"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <limits>
#include <map>
#include <numeric>
#include <optional>
#include <tuple>

namespace sabo {
namespace {

using bonds::Bond;
using bonds::BondState;

constexpr auto kWall = static_cast<std::uint8_t>(Kind::boundary);
constexpr auto kBlock = static_cast<std::uint8_t>(Kind::block);

class BondsModule final : public Module {
    /// The bond states (struct:bonds.state): committed, and the sub-cycle's working copy.
    struct States {
        std::vector<BondState> committed, work;
    };
    /// The half-step's evaluation (struct:bonds.wrench): per bond its force, midpoint and time
    /// limit, and the wrench on each body that blocks.sum adds.
    struct Evaluation {
        std::vector<BondForce> force;
        std::vector<Vec3d> mid;
        std::vector<double> limits;
        SourceWrench wrench;
    };

public:
    std::string name() const override { return "bonds"; }
    std::string description() const override {
        return "elastic-plastic bonds between neighbouring blocks of a structure, strengths "
               "scaled by the degradation coefficient alpha";
    }
    std::vector<std::string> dependencies() const override { return {"blocks"}; }

    void configure(Simulation& sim, Section root) override {
        sim_ = &sim;
        sys_ = &sim.shared<BlockSystem>("blocks");
        dp_ = sim.param("dp");
        Section s = root.table("bonds");
        p_.alpha = s.number("alpha", Range::ge(0).le(1).because("1 intact, lower degraded"), 1.0);
        literal_ = s.choice("mode", {"bonded", "literal"}, "bonded") == "literal";
        // The strengths are case inputs to calibrate (PHYSICS.md §5): no defaults, except in
        // mode literal, which makes no bond (the keys are then checked but unused).
        const std::optional<double> required =
            literal_ ? std::optional<double>(0.0) : std::optional<double>();
        const std::string law = s.choice("law", {"joint", "hertz", "linear"}, "joint");
        p_.law = law == "joint"    ? BondLaw::joint
                 : law == "linear" ? BondLaw::linear
                                   : BondLaw::hertz;
        stiffness_factor_ =
            s.number("stiffness_factor",
                     Range::gt(0).because("linear law: K_n = stiffness_factor E dp"), 1.0);
        p_.shear_ratio = s.number(
            "shear_ratio", Range::gt(0).because("tangential / normal bond stiffness"), 2.0 / 7.0);
        // The joint law's stiffnesses per area (Pa/m); without them, from the blocks (params()).
        joint_kn_ = s.number("kn", Range::gt(0).because("joint law: normal stiffness, Pa/m"),
                             std::optional<double>(0.0));
        joint_ks_ = s.number("ks", Range::gt(0).because("joint law: shear stiffness, Pa/m"),
                             std::optional<double>(0.0));
        p_.sigma_t0 = s.number(
            "sigma_t0", Range::gt(0).because("tensile strength of the intact bond, Pa"), required);
        p_.c0 = s.number("c0", Range::ge(0).because("cohesion of the intact bond, Pa"), required);
        const double phi =
            s.number("phi_b_deg", Range::ge(0).lt(90).because("friction angle, degrees"), 30.0);
        p_.tan_phi = std::tan(phi * M_PI / 180);
        // Default: 0.1 dp (hertz, linear); the joint law's must not depend on dp: L / 30 of the
        // blocks' size L along the bond (the 0.1 dp of the coarse pier, whose blocks are 3 dp).
        u_ult_given_ = s.number("u_ult",
                                Range::gt(0).because("plastic slip at which a bond breaks, m"),
                                std::optional<double>(0.0));
        p_.u_ult = u_ult_given_ > 0 ? u_ult_given_ : 0.1 * dp_;
        p_.softening = s.boolean("softening", false);
        p_.beta = s.number("damping", Range::ge(0).because("fraction of critical damping"), 0.1);
        p_.area = dp_ * dp_;
        to_foundation_ = s.boolean("to_foundation", false);
        // Which structures are bonded (all by default); blocks has read them (a dependency).
        const auto names = s.strings("structures", {});
        bonded_.assign(sys_->structures.size(), names.empty());
        for (const auto& n : names) {
            const int k = sys_->find(n);
            if (k < 0)
                throw Error(s.where("structures") + ": bonds.structures names '" + n +
                            "', which is no [[structure]]");
            bonded_[k] = true;
        }
        if (literal_) {
            // No bonds: the contact between blocks of one (bonded) structure carries 1 - alpha.
            sys_->same_structure_contact_scale.assign(sys_->structures.size(), 1.0);
            for (std::size_t k = 0; k < bonded_.size(); ++k)
                if (bonded_[k])
                    sys_->same_structure_contact_scale[k] = 1 - p_.alpha;
            return;
        }
        bodies_ = Shared<const std::vector<Body>>(struct_res("blocks.bodies"), sys_->bodies);
        WrenchSource w{Shared<const SourceWrench>(struct_res("bonds.wrench"), eval_own_.wrench)};
        // The DEM sub-cycle's hooks (blocks.integrate, which declares what they touch): a
        // working copy of the bond states chains the sub-steps.
        w.begin = [this](NodeContext& c) {
            States& s = c.write(states_);
            s.work = s.committed;
        };
        w.substep = [this](NodeContext& c, bool corr, double t_end) {
            if (bonds_.empty())
                return std::numeric_limits<double>::infinity();
            return update(c, c.write(states_).work, corr, t_end).dt;
        };
        w.end = [this](NodeContext& c, bool keep) {
            if (keep) {
                States& s = c.write(states_);
                s.committed.swap(s.work);
            }
        };
        w.initial_limit = [this] { return rest_dt() / cfl_; };
        w.state = struct_res("bonds.state");
        sys_->wrench_sources.push_back(std::move(w));
        limit_ = sim.add_dt_limit("bond");
    }

    void declare(Declarations& d) override {
        if (literal_)
            return;
        d.node("forces", stage::kForces)
            .reads(struct_res("blocks.bodies"))
            .reads(global_res("dt"))
            .writes(struct_res("bonds.wrench"))
            .writes(struct_res("bonds.state"))
            .writes(global_res("dt_limit.bond"))
            .body = [this](NodeContext& c) { forces(c); };
    }

    void initialize(Simulation& sim) override {
        // The CFL factor is published by the cfl module's configure(), whatever the order.
        cfl_ = sim.has_param("cfl") ? sim.param("cfl") : 0.2;
        if (literal_) {
            log::info("bonds: mode literal: no bonds; contacts between blocks of one structure "
                      "carry 1 - alpha = {}",
                      1 - p_.alpha);
            return;
        }
        create_bonds(sim);
        states_->committed.assign(bonds_.size(), BondState{});
        Evaluation& ev = *eval_;
        ev.force.assign(bonds_.size(), BondForce{});
        ev.mid.assign(bonds_.size(), Vec3d::Zero());
        ev.limits.assign(bonds_.size(), std::numeric_limits<double>::infinity());
        ev.wrench.force.assign(sys_->bodies.size(), Vec3d::Zero());
        ev.wrench.torque.assign(sys_->bodies.size(), Vec3d::Zero());
        // Per body, its bonds in bond order with the sign of the force on it.
        by_body_begin_.assign(sys_->bodies.size() + 1, 0);
        for (const auto& b : bonds_) {
            ++by_body_begin_[b.a + 1];
            if (b.b >= 0)
                ++by_body_begin_[b.b + 1];
        }
        std::partial_sum(by_body_begin_.begin(), by_body_begin_.end(), by_body_begin_.begin());
        by_body_.assign(by_body_begin_.back(), 0);
        std::vector<std::uint32_t> fill(by_body_begin_.begin(), by_body_begin_.end() - 1);
        for (std::uint32_t i = 0; i < bonds_.size(); ++i) {
            by_body_[fill[bonds_[i].a]++] = std::int64_t(i) + 1;
            if (bonds_[i].b >= 0)
                by_body_[fill[bonds_[i].b]++] = -(std::int64_t(i) + 1);
        }
        for (std::size_t s = 0; s < sys_->structures.size(); ++s) {
            if (!bonded_[s])
                continue;
            const auto& S = sys_->structures[s];
            std::size_t between = 0, foundation = 0;
            for (const auto& b : bonds_)
                if (b.structure == int(s))
                    ++(b.b < 0 ? foundation : between);
            // The first bond of the structure for the stiffness the log shows.
            const auto first = std::find_if(bonds_.begin(), bonds_.end(),
                                            [&](const Bond& b) { return b.structure == int(s); });
            const double kn = first == bonds_.end() ? 0.0 : params(*first).kn;
            const char* name = p_.law == BondLaw::joint    ? "joint"
                               : p_.law == BondLaw::linear ? "linear"
                                                           : "hertz";
            log::info("bonds: structure '{}': {} bonds between its {} blocks, {} to the "
                      "foundation; alpha {}, {} law, k_n {:.4g} {} a bond{}, breaks in tension at "
                      "{:.4g} N ({:.3g} dp opening), shear cohesion {:.4g} N per bond",
                      S.name, between, S.bodies, foundation, p_.alpha, name, kn,
                      p_.law == BondLaw::hertz ? "N/m^1.5" : "N/m",
                      p_.law == BondLaw::joint
                          ? fmt::format(" ({:.4g} Pa/m times {:.3g} m^2)", kn / p_.area, p_.area)
                          : std::string(),
                      p_.alpha * p_.sigma_t0 * p_.area,
                      bond_spring_inverse(p_.law, kn, p_.sigma_t0 * p_.area) / dp_,
                      p_.alpha * p_.c0 * p_.area);
        }
        if (bonds_.empty())
            log::warn("bonds: no bonds were made (no two blocks of a bonded structure touch{})",
                      to_foundation_ ? ", no block rests on a wall" : "");
    }

    double initial_dt(const Simulation&) const override {
        // With the DEM sub-cycle the bonds limit its sub-steps, not the step.
        return sys_->subcycle ? std::numeric_limits<double>::infinity() : rest_dt();
    }

    /// The limit of bonds at rest (bond_time: a Hertz bond counts as stiff as at its break).
    double rest_dt() const {
        double dt = std::numeric_limits<double>::infinity();
        for (std::size_t i = 0; i < bonds_.size(); ++i)
            dt = std::min(dt, bond_time(params(bonds_[i]), 0, 0, bonds_[i].mstar) / kDivisor);
        return dt;
    }

    void sample(Simulation& sim) override {
        if (literal_ || !sim.writes_output())
            return;
        if (!csv_.is_open())
            csv_ = CsvWriter(sim.out_dir() / "bonds.csv",
                             {"time_s", "structure", "bonds", "intact", "yielded", "broken"}, 9,
                             sim.resumed_at());
        for (const auto& c : bonds::counts(bonds_, committed(), bonded_))
            csv_.row({sim.time(), double(c.structure), double(c.total), double(c.intact),
                      double(c.yielded), double(c.broken)});
        std::size_t broken = 0;
        for (const auto& s : committed())
            broken += s.broken != BreakMode::none;
        const bool changed = broken != written_broken_;
        if (changed) {
            bonds::write_breaks(sim.out_dir(), sim.time(), bonds_, committed());
            written_broken_ = broken;
        }
        if (!first_logged_ && broken > 0) {
            first_logged_ = true;
            const auto [t, i] = bonds::first_break(committed());
            const auto& st = committed()[i];
            log::info("bonds: first break at t = {:.6g} s ({}) between block {} and {} of "
                      "structure '{}' at ({:.4g}, {:.4g}, {:.4g}) m",
                      t, st.broken == BreakMode::tension ? "tension" : "shear", bonds_[i].a,
                      bonds::partner(bonds_[i].b), sys_->structures[bonds_[i].structure].name,
                      st.break_position[0], st.break_position[1], st.break_position[2]);
        }
        if (changed) {
            // Log each interface once, when its last bond breaks.
            std::vector<bonds::Interface> sep;
            for (const auto& f : bonds::interfaces(bonds_, committed()))
                if (f.separated())
                    sep.push_back(f);
            std::stable_sort(sep.begin(), sep.end(),
                             [](const bonds::Interface& x, const bonds::Interface& y) {
                                 return x.last_break < y.last_break;
                             });
            for (std::size_t k = logged_separated_; k < sep.size(); ++k)
                log::info("bonds: block {} and {} of structure '{}' separated at t = {:.6g} s: "
                          "all {} bonds between them broken ({} in tension, {} in shear)",
                          sep[k].a, bonds::partner(sep[k].b),
                          sys_->structures[sep[k].structure].name, sep[k].last_break, sep[k].total,
                          sep[k].tension, sep[k].shear);
            logged_separated_ = sep.size(); // broken bonds stay broken: it only grows
        }
    }

    /// What the module carries between steps besides the committed bond states (checkpoints).
    template <class IO, class Self> static void carried(IO io, Self& m) {
        io("work", m.states_->work);
        io("eval", m.eval_->force);
        io("mid", m.eval_->mid);
        io("limits", m.eval_->limits);
        io("force", m.eval_->wrench.force);
        io("torque", m.eval_->wrench.torque);
        io("first_logged", m.first_logged_);
        io("written_broken", m.written_broken_);
        io("logged_separated", m.logged_separated_);
    }

    void save_state(const Simulation&, StateWriter& w) const override {
        w.put("state", committed());
        carried(StateSave{w}, *this);
    }

    void load_state(Simulation&, const StateReader& r) override {
        std::vector<BondState> state;
        r.get("state", state);
        r.expect_size("state", state, bonds_.size());
        states_->committed = std::move(state);
        carried(StateLoad{r}, *this);
    }

    void report(const Simulation& sim, toml::table& m) override {
        if (literal_)
            return;
        if (sim.writes_output())
            bonds::write_breaks(sim.out_dir(), sim.time(), bonds_, committed());
        toml::table per;
        std::size_t total = 0, broken = 0, yielded = 0, separated = 0;
        double first_separation = std::numeric_limits<double>::infinity();
        const std::vector<bonds::Interface> faces = bonds::interfaces(bonds_, committed());
        for (const auto& c : bonds::counts(bonds_, committed(), bonded_)) {
            total += c.total;
            broken += c.broken;
            yielded += c.yielded;
            toml::table t{{"bonds", std::int64_t(c.total)},
                          {"intact", std::int64_t(c.intact)},
                          {"yielded", std::int64_t(c.yielded)},
                          {"broken", std::int64_t(c.broken)},
                          {"intact_bond_fraction", fraction(c.total - c.broken, c.total)}};
            if (c.first_break >= 0)
                t.insert("first_break_time", c.first_break);
            toml::array list;
            std::int64_t sep = 0;
            for (const auto& f : faces) {
                if (f.structure != c.structure)
                    continue;
                toml::table e{{"blocks", toml::array{f.a, f.b}},
                              {"bonds", std::int64_t(f.total)},
                              {"broken", std::int64_t(f.broken)},
                              {"broken_in_tension", std::int64_t(f.tension)},
                              {"broken_in_shear", std::int64_t(f.shear)},
                              {"separated", f.separated()},
                              {"offset", bonds::offset(sys_->bodies, f)}};
                if (f.broken > 0)
                    e.insert("first_break_time", f.first_break);
                if (f.separated()) {
                    e.insert("separation_time", f.last_break);
                    first_separation = std::min(first_separation, f.last_break);
                    ++sep;
                }
                list.push_back(std::move(e));
            }
            separated += std::size_t(sep);
            t.insert("separated_interfaces", sep);
            t.insert("interfaces", std::move(list));
            per.insert(sys_->structures[c.structure].name, std::move(t));
        }
        m.insert("bonds", std::move(per));
        m.insert("intact_bond_fraction", fraction(total - broken, total));
        m.insert("broken_bonds", std::int64_t(broken));
        m.insert("yielded_bonds", std::int64_t(yielded));
        m.insert("separated_interfaces", std::int64_t(separated));
        if (broken > 0)
            m.insert("first_break_time", bonds::first_break(committed()).first);
        if (separated > 0)
            m.insert("first_separation_time", first_separation);
    }

private:
    static constexpr double kDivisor = 40; ///< steps per bond vibration time, as t_c / 40

    const ContactLaw& law_for(int s) const { return sys_->law(s, s); }

    /// The law's parameters for a bond (stiffnesses from its structure's material).
    BondParams params(const Bond& b) const {
        BondParams p = p_;
        const auto& S = sys_->structures[b.structure];
        const ContactLaw& c = b.b < 0 ? sys_->wall_laws[b.structure] : law_for(b.structure);
        p.kn_contact = c.kn;
        if (p_.law == BondLaw::joint) {
            const auto [kn, ks] = joint_stiffness(b);
            p.kn = kn * p.area;
            p.shear_ratio = ks / kn;
            if (!(u_ult_given_ > 0))
                p.u_ult = block_size(b) / 30;
        } else {
            p.kn = p_.law == BondLaw::hertz ? c.kn : stiffness_factor_ * S.E * dp_;
        }
        return p;
    }

    /// The size of a bond's blocks along its axis: its structure's box over its split.
    double block_size(const Bond& b) const {
        const auto& S = sys_->structures[b.structure];
        int axis = 0;
        b.n0.cwiseAbs().maxCoeff(&axis);
        return (S.hi[axis] - S.lo[axis]) / double(S.split[std::size_t(axis)]);
    }

    /// The joint law's normal and shear stiffness per area (Pa/m) of a bond: [bonds] kn and ks,
    /// or by default those of the blocks it joins: two half-blocks of length L in series, L the
    /// blocks' size along the bond's axis (its structure's box over its split), k_n = E / L,
    /// and k_s = k_n / (2 (1 + nu)) (G / E). A bond to the foundation takes its block's.
    std::pair<double, double> joint_stiffness(const Bond& b) const {
        const auto& S = sys_->structures[b.structure];
        const double kn = joint_kn_ > 0 ? joint_kn_ : S.E / block_size(b);
        const double ks = joint_ks_ > 0 ? joint_ks_ : kn / (2 * (1 + S.nu));
        return {kn, ks};
    }

    /// Bonds between particles (1 + 1e-3) dp apart or closer at t = 0, in a fixed order (k in
    /// slot order, partners in neighbour order).
    void create_bonds(Simulation& sim) {
        const auto& st = sim.store();
        const auto kind = st.kinds();
        const auto pos = st.positions();
        const auto ids = st.get<ParticleId>(st.id_field());
        const auto bid = st.get<std::int32_t>(st.id("block_id"));
        const auto slot = st.get<std::int32_t>(st.id("block_slot"));
        CellList cl;
        cl.build(sim.grid(), pos, kind);
        const std::size_t nslots = sys_->bodies.empty() ? 0 : sys_->bodies.back().slot_end;
        std::vector<Index> by_slot(nslots, ~Index(0));
        for (Index i = 0; i < st.size(); ++i)
            if (kind[i] == kBlock)
                by_slot.at(std::size_t(slot[i])) = i;
        for (Index i : by_slot)
            if (i == ~Index(0))
                throw Error("bonds: a block particle slot has no particle (internal error)");
        const double reach2 = std::pow((1 + 1e-3) * dp_, 2);
        std::map<std::pair<int, int>, int> pair_count;
        for (Index k : by_slot) {
            const int A = bid[k];
            const Body& a = sys_->bodies[A];
            if (!bonded_[a.structure])
                continue;
            cl.for_each_neighbor(k, pos, [&](Index l, const Vec3d& dx, double r2) {
                if (r2 > reach2)
                    return;
                Bond b;
                b.a = A;
                b.structure = a.structure;
                b.id_k = ids[k];
                b.id_l = ids[l];
                b.d0 = std::sqrt(r2);
                b.n0 = a.q.conjugate() * Vec3d(dx / b.d0);
                // The periodic image of l next to k: a whole domain length on a periodic axis.
                const Vec3d gap = (pos[k] - dx) - pos[l];
                const Vec3d L = sim.domain().length();
                for (int ax = 0; ax < 3; ++ax)
                    b.shift[ax] =
                        std::abs(gap[ax]) > 0.5 * L[ax] ? std::copysign(L[ax], gap[ax]) : 0.0;
                b.da = a.offset(pos[k]);
                if (kind[l] == kBlock) {
                    const int B = bid[l];
                    if (B <= A || sys_->bodies[B].structure != a.structure)
                        return; // each pair once, from the lower id; one structure only
                    b.b = B;
                    b.db = sys_->bodies[B].offset(pos[l]);
                } else if (kind[l] == kWall) {
                    // Foundation: walls right below a block's particles (a dam keyed into terrain
                    // rests on it with its upper lifts too; a side wall is never below).
                    if (!to_foundation_ || !(dx[2] > 0.5 * dp_))
                        return;
                    b.b = -1;
                    b.db = pos[l];
                    b.n0 = dx / b.d0; // the wall does not turn
                } else {
                    return;
                }
                ++pair_count[{b.a, b.b}];
                bonds_.push_back(b);
            });
        }
        for (auto& b : bonds_) {
            const double ma = sys_->bodies[b.a].mass;
            const double mr =
                b.b < 0 ? ma : ma * sys_->bodies[b.b].mass / (ma + sys_->bodies[b.b].mass);
            b.mstar = mr / pair_count[{b.a, b.b}];
        }
    }

    /// Position of a bond's two points (l's image next to k), their midpoint and the
    /// velocities of the two blocks at that midpoint (where the force acts; their difference
    /// vanishes for a rigid motion of the pair, so damping does not brake a spinning pair).
    struct Ends {
        Vec3d xk, xl, mid, va, vb;
    };
    static Ends ends(const std::vector<Body>& bodies, const Bond& b) {
        const Body& A = bodies[b.a];
        Ends e;
        e.xk = A.point(b.da);
        e.xl = b.b >= 0 ? Vec3d(bodies[b.b].point(b.db) + b.shift) : Vec3d(b.db + b.shift);
        e.mid = 0.5 * (e.xk + e.xl);
        e.va = A.point_velocity(e.mid);
        e.vb = b.b >= 0 ? bodies[b.b].point_velocity(e.mid - b.shift) : Vec3d::Zero();
        return e;
    }

    /// One bond's force at the bodies' state (into ev) from its state in `states`; with `corr`
    /// the new state is written back there (the step's corrector commits; the predictor's is a
    /// trial).
    void evaluate(const std::vector<Body>& bodies, Evaluation& ev, std::size_t i,
                  std::vector<BondState>& states, bool corr, double t_end) const {
        BondState& s = states[i];
        if (s.broken != BreakMode::none) {
            ev.force[i] = BondForce{};
            ev.force[i].broken = s.broken;
            ev.limits[i] = std::numeric_limits<double>::infinity();
            return;
        }
        const Bond& b = bonds_[i];
        const BondParams p = params(b);
        const Ends e = ends(bodies, b);
        const Vec3d dx = e.xk - e.xl;
        const Vec3d v = e.va - e.vb;
        // The bond's axis and plastic offset turn with block a (the lower id, whose lattice
        // frame the contact also uses); a foundation bond's stay.
        const Quatd qa = b.b >= 0 ? bodies[b.a].q : Quatd::Identity();
        const Vec3d n = qa * b.n0;
        const Vec3d xi_p = qa * s.xi_p;
        const BondForce f = bond_force(p, dx, n, b.d0, v, b.mstar, xi_p, s.up);
        ev.mid[i] = e.mid;
        ev.limits[i] = std::numeric_limits<double>::infinity();
        if (f.broken == BreakMode::none) {
            const double along = dx.dot(n);
            const double xe = (dx - along * n - f.xi_p).norm();
            ev.limits[i] = bond_time(p, along - b.d0, xe, b.mstar) / kDivisor / cfl_;
        }
        if (corr) {
            // The step's state is committed here only (the predictor's is a trial).
            s.xi_p = qa.conjugate() * f.xi_p;
            s.up = f.up;
            if (f.broken != BreakMode::none) {
                s.broken = f.broken;
                s.break_time = t_end;
                s.break_position = ev.mid[i];
            }
        }
        ev.force[i] = f;
    }

    // --- bonds.forces -------------------------------------------------------------------------
    void forces(NodeContext& c) {
        if (bonds_.empty())
            return;
        if (sys_->subcycle) {
            // blocks.integrate evaluates the bonds in its sub-steps (the hooks in configure).
            c.write(limit_) = DtLimit{};
            return;
        }
        const bool corr = c.phase() == Phase::corrector;
        const double dt = c.step().dt;
        c.write(limit_) = update(c, c.write(states_).committed, corr, c.step().time + dt);
    }

    /// Every bond's force at the bodies' state, the wrench on each body and the bonds'
    /// time-step limit, from the bond states `states` (bonds.state) in node c (bonds.forces, or
    /// blocks.integrate's sub-steps).
    DtLimit update(NodeContext& c, std::vector<BondState>& states, bool corr, double t_end) {
        const std::vector<Body>& bodies = c.read(bodies_);
        Evaluation& ev = c.write(eval_);
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, bonds_.size(), 256),
                          [&](const auto& r) {
                              for (std::size_t i = r.begin(); i < r.end(); ++i)
                                  evaluate(bodies, ev, i, states, corr, t_end);
                          });
        // Force and torque on each block, its bonds in bond order (no thread-count dependence).
        tbb::parallel_for(std::size_t(0), bodies.size(), [&](std::size_t bi) {
            const Body& B = bodies[bi];
            Vec3d F = Vec3d::Zero(), T = Vec3d::Zero();
            for (std::uint32_t j = by_body_begin_[bi]; j < by_body_begin_[bi + 1]; ++j) {
                const std::int64_t e = by_body_[j];
                const std::size_t i = std::size_t(std::abs(e) - 1);
                if (ev.force[i].broken != BreakMode::none)
                    continue;
                const Vec3d f = e > 0 ? ev.force[i].f : Vec3d(-ev.force[i].f);
                // Both ends take the force at the bond's midpoint: equal and opposite forces on
                // one line of action keep the angular momentum of the pair.
                Vec3d arm = ev.mid[i] - B.R;
                if (e < 0)
                    arm -= bonds_[i].shift; // B's own image of the midpoint
                F += f;
                T += arm.cross(f);
            }
            ev.wrench.force[bi] = F;
            ev.wrench.torque[bi] = T;
        });
        DtLimit lim;
        lim.dt = tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, ev.limits.size(), 4096),
            std::numeric_limits<double>::infinity(),
            [&](const auto& r, double m) {
                for (std::size_t i = r.begin(); i < r.end(); ++i)
                    m = std::min(m, ev.limits[i]);
                return m;
            },
            [](double x, double y) { return std::min(x, y); });
        if (std::isfinite(lim.dt))
            for (std::size_t i = 0; i < ev.limits.size(); ++i)
                if (ev.limits[i] == lim.dt) {
                    lim.id = bonds_[i].id_k;
                    break;
                }
        return lim;
    }

    Simulation* sim_ = nullptr;
    BlockSystem* sys_ = nullptr;
    double dp_ = 0, cfl_ = 0.2, stiffness_factor_ = 1;
    double joint_kn_ = 0, joint_ks_ = 0; ///< [bonds] kn, ks (Pa/m); 0: from the blocks
    double u_ult_given_ = 0;             ///< [bonds] u_ult (m); 0: the law's default
    BondParams p_;
    bool literal_ = false, to_foundation_ = false, first_logged_ = false;
    std::vector<char> bonded_; ///< per structure
    std::vector<Bond> bonds_;
    States states_own_;
    Shared<States> states_{struct_res("bonds.state"), states_own_};
    Evaluation eval_own_;
    Shared<Evaluation> eval_{struct_res("bonds.wrench"), eval_own_};
    Shared<const std::vector<Body>> bodies_; ///< struct:blocks.bodies
    std::vector<std::uint32_t> by_body_begin_;
    std::vector<std::int64_t> by_body_; ///< +(bond + 1) for end a, -(bond + 1) for end b
    Shared<DtLimit> limit_;
    const std::vector<BondState>& committed() const { return states_->committed; }
    static double fraction(std::size_t a, std::size_t b) { return b ? double(a) / double(b) : 1.0; }
    CsvWriter csv_;
    std::size_t written_broken_ = 0;
    std::size_t logged_separated_ = 0; ///< separated interfaces the log has told
};

} // namespace

void register_module_bonds(Registry& r) {
    r.add("bonds", [] { return std::make_unique<BondsModule>(); });
}

} // namespace sabo
