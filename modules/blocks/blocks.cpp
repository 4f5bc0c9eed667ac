// The blocks module (PHYSICS.md §4): rigid DEM blocks made of particles on the dp lattice, the
// fluid force on them, contacts between blocks and against walls, per-block sums and the rigid
// integration inside the symplectic predictor/corrector.
//
// Nodes (each a separate node of the step graph):
//   blocks.fluid      (stage 30) fluid force on every block particle (and, with
//                     [blocks] wall_force, on every wall particle): pressure + artificial
//                     viscosity (+ the HBP viscous term), computed from the solid's side as the
//                     exact negative of what sph.forces / hbp.forces give the fluid particle.
//   blocks.contacts   (stage 30) Hertz contacts with tangential springs (contact.hpp), the
//                     contact time-step limit.
//   blocks.sum        (stage 40) force and torque per block, summed over its particles in slot
//                     order (fixed, so the sums do not depend on the thread count; a particle's
//                     own force sums its neighbours in cell order, which re-sorting changes).
//   blocks.integrate  (stage 50) Newton-Euler in the predictor/corrector (rigid.hpp), then the
//                     exact rigid motion of the block particles.
#include "blocks/block_system.hpp"
#include "blocks/structure_metrics.hpp"
#include "boundary/wall_geometry.hpp"
#include "hbp/rheology.hpp"
#include "sph/fields.hpp"
#include "sph/sph.hpp"

#include "core/log.hpp"
#include "module/registry.hpp"
#include "neighbor/pair_loop.hpp"
#include "runtime/simulation.hpp"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <map>
#include <numbers>
#include <optional>
#include <set>
#include <unordered_map>

namespace sabo {
namespace {

constexpr auto kFluid = static_cast<std::uint8_t>(Kind::fluid);
constexpr auto kWall = static_cast<std::uint8_t>(Kind::boundary);
constexpr auto kBlock = static_cast<std::uint8_t>(Kind::block);

/// An external force on blocks: a [[load]] entry, or a structure's `load` (on each of its
/// blocks at their centres). F(t) = force + rate (t - start) from t = start, applied at a point
/// fixed in the block (default its centre), so an off-centre load also gives a torque.
struct LoadSpec {
    int structure = 0;
    std::optional<std::array<long, 3>> cell; ///< one block of the split grid, else all
    Vec3d force = Vec3d::Zero(), rate = Vec3d::Zero();
    double start = 0;
    std::optional<Vec3d> point; ///< world point at t = 0
};

/// A load resolved onto one body.
struct Load {
    int body = 0;
    Vec3d force = Vec3d::Zero(), rate = Vec3d::Zero();
    double start = 0;
    Vec3d offset = Vec3d::Zero(); ///< point of application, body frame

    Vec3d at(double t) const {
        return t >= start ? Vec3d(force + rate * (t - start)) : Vec3d(Vec3d::Zero());
    }
};

/// A candidate contact of one block particle (slot), found by the neighbour pass.
struct Candidate {
    ParticleId partner_id;
    int body; ///< partner's block, -1 for a wall
    ContactGeometry g;
    Vec3d v; ///< v_k - v_l
    // For the DEM sub-cycle, which re-evaluates the pair at each sub-step's body state:
    Index partner = 0; ///< store index of l (a wall particle's position is fixed)
    std::uint32_t partner_slot = 0;
    Vec3d shift = Vec3d::Zero(); ///< periodic image: dx = x_k - x_l + shift
    bool active = true;          ///< engaged(), as last evaluated
    /// The bytes after `active` as a member, zero: a checkpoint writes the struct's bytes, and
    /// implicit padding would carry whatever the memory held (the same run's checkpoints then
    /// differed in them).
    std::uint8_t unused[7] = {};

    /// Touching, or about to (within kApproach dp and closing): the latter only limit dt.
    bool engaged() const { return g.touching() || (g.near() && v.dot(g.n) < 0); }
};

/// Tangential spring of one contact pair, kept between steps.
struct Spring {
    ParticleId partner_id;
    std::uint32_t unused = 0; ///< the bytes before xi as a member, zero (see Candidate::unused)
    Vec3d xi;
};
// No implicit padding in what a checkpoint writes byte for byte.
static_assert(sizeof(Spring) == sizeof(ParticleId) + sizeof(std::uint32_t) + sizeof(Vec3d));
static_assert(sizeof(Candidate) == 2 * sizeof(std::uint32_t) + sizeof(ContactGeometry) +
                                       2 * sizeof(Vec3d) + 2 * sizeof(std::uint32_t) +
                                       sizeof(bool) + 7);

/// Per particle: up to 4 face patches on each of 3 faces at a corner, plus edge and corner
/// neighbours with small weights; the sub-cycle keeps every partner within sqrt(3) dp (a
/// particle in a corner against walls and two other blocks has up to 36). An overflow is an
/// error naming the particle.
constexpr int kMaxContacts = 48;
/// With the DEM sub-cycle, the largest travel of a block point in one step (in dp), which
/// keeps the contact candidates found at the step's start valid.
constexpr double kTravel = 0.2;

class BlocksModule final : public Module {
public:
    std::string name() const override { return "blocks"; }
    /// Reads the sph module's parameters (dp, h, ...) in configure().
    std::vector<std::string> dependencies() const override { return {"sph"}; }
    std::string description() const override {
        return "rigid DEM blocks: fluid force, Hertz contacts with friction, per-block sums, "
               "Newton-Euler integration";
    }

    void configure(Simulation& sim, Section root) override {
        sim_ = &sim;
        dp_ = sim.param("dp");
        h_ = sim.param("h");
        for (int a = 0; a < 3; ++a)
            gravity_[a] = sim.param(std::string("gravity_") + "xyz"[a]);
        sys_ = &sim.shared<BlockSystem>("blocks");
        bodies_ = Shared<std::vector<Body>>(struct_res("blocks.bodies"), sys_->bodies);
        wrench_ = Shared<std::vector<BodyWrench>>(struct_res("blocks.wrench"), sys_->wrench);
        sys_->dp = dp_;
        Section b = root.table("blocks");
        wall_force_ = b.boolean("wall_force", false);
        // DEM sub-cycle (PHYSICS.md §6 [choice]): the blocks move in sub-steps of their own
        // contact and bond time limit inside each fluid step, the fluid's force on them frozen.
        subcycle_ = sys_->subcycle = b.boolean("subcycle", false);
        int k = 0;
        for (auto& t : root.tables("structure")) {
            sys_->structures.push_back(read_structure(sim, t, k));
            LoadSpec l;
            l.structure = k++;
            l.force = t.vec3("load", Vec3d::Zero());
            l.start = t.number("load_start", Range::ge(0).because("s"), 0.0);
            if (l.force != Vec3d::Zero())
                load_specs_.push_back(l);
        }
        if (sys_->structures.empty())
            log::warn("blocks: no [[structure]] in the case");
        for (auto& t : root.tables("load"))
            read_load(t);
        // Pair laws: between structures (mean restitution and friction) and against walls
        // (the wall taken as the structure's own material).
        const std::size_t ns = sys_->structures.size();
        sys_->laws.resize(ns * ns);
        for (std::size_t i = 0; i < ns; ++i)
            for (std::size_t j = 0; j < ns; ++j) {
                const auto& a = sys_->structures[i];
                const auto& c = sys_->structures[j];
                sys_->laws[i * ns + j] = ContactLaw::make(a.E, a.nu, c.E, c.nu, dp_,
                                                          0.5 * (a.restitution + c.restitution),
                                                          0.5 * (a.friction + c.friction));
            }
        for (const auto& s : sys_->structures)
            sys_->wall_laws.push_back(
                ContactLaw::make(s.E, s.nu, s.E, s.nu, dp_, s.floor_restitution, s.floor_friction));
        sph_.dp = dp_;
        sph_.h = h_;
        sph_.rho0 = sim.param("rho0");
        sph_.c0 = sim.param("c0");
        sph_.mass = sim.param("mass");
        sph_.alpha_h = sim.param("alpha_h");
        sph_.beta_h = sim.param("beta_h");
        kernel_ = WendlandC2(h_);
        sph_const_ = SphConst(sph_, kernel_);
        limit_ = sim.add_dt_limit("contact");
        // Contacts need neighbours up to sqrt(3) dp (a cell's corner); the kernel's 2h covers
        // that for coefh >= 1, a smaller coefh asks for it.
        sim.require_radius(std::sqrt(3.0) * dp_ * (1 + 1e-9));
    }

    void declare(Declarations& d) override {
        // After every module's configure (whatever their order in case.modules): is there an
        // HBP fluid whose viscous force on blocks needs its reaction?
        viscous_ = sim_ && sim_->has_param("hbp.eta2");
        if (viscous_) {
            eta2_ = sim_->param("hbp.eta2");
            viscous_walls_ = sim_->param("hbp.noslip_walls") != 0;
            implicit_viscous_ = sim_->param("hbp.implicit") != 0;
        }
        velocity_ = sph_fields::velocity(d);
        rho_ = sph_fields::rho(d);
        pressure_ = sph_fields::pressure(d);
        pos_ = d.store().position_field();
        kind_ = d.store().kind_field();
        id_ = d.store().id_field();
        block_id_ = d.field("block_id", {.type = FieldType::i32,
                                         .kinds = kind_bit(Kind::block),
                                         .state = true,
                                         .output = true});
        slot_ = d.field("block_slot",
                        {.type = FieldType::i32, .kinds = kind_bit(Kind::block), .state = true});
        offset_ =
            d.field("block_offset",
                    {.type = FieldType::vec3d, .kinds = kind_bit(Kind::block), .state = true});
        arm_ = d.field("block_arm",
                       {.type = FieldType::vec3d, .kinds = kind_bit(Kind::block), .state = true});
        fluid_force_ =
            d.field("fluid_force", {.type = FieldType::vec3f,
                                    .kinds = kind_bit(Kind::block) | kind_bit(Kind::boundary),
                                    .sortable = false});
        normal_ =
            d.field("wall_normal",
                    {.type = FieldType::vec3f, .kinds = kind_bit(Kind::boundary), .state = true});
        if (viscous_)
            viscosity_ =
                d.field("viscosity",
                        {.type = FieldType::f32, .kinds = kind_bit(Kind::fluid), .output = true});

        // The block particles, by slot (blocks.slots): renewed after a re-sort, before any node
        // that visits the block particles through it.
        d.node("slots", stage::kNeighbors)
            .reads(field_res("kind"))
            .reads(field_res("block_slot"))
            .writes(struct_res("blocks.slots"))
            .body = [this](NodeContext& c) {
            if (c.generation() != generation_)
                rebuild_slots(c.write(slots_), c.read<std::uint8_t>(kind_),
                              c.read<std::int32_t>(slot_), c.generation());
        };
        auto& f = d.node("fluid", stage::kForces)
                      .reads(struct_res("cell_list"))
                      .reads(struct_res("blocks.slots"))
                      .reads(field_res("position"))
                      .reads(field_res("kind"))
                      .reads(field_res("velocity"))
                      .reads(field_res("rho"))
                      .reads(field_res("pressure"))
                      .writes(field_res("fluid_force"));
        if (viscous_ && !implicit_viscous_)
            f.reads(field_res("viscosity"));
        f.body = [this](NodeContext& c) { fluid(c); };
        if (implicit_viscous_) {
            // The viscous reaction with the fluid's velocity from hbp.viscous_solve, after it.
            viscous_velocity_ = d.field(
                "viscous_velocity",
                {.type = FieldType::vec3f, .kinds = kind_bit(Kind::fluid), .sortable = false});
            d.node("fluid_viscous", stage::kForces + 4)
                .reads(struct_res("cell_list"))
                .reads(struct_res("blocks.slots"))
                .reads(field_res("position"))
                .reads(field_res("kind"))
                .reads(field_res("velocity"))
                .reads(field_res("rho"))
                .reads(field_res("viscosity"))
                .reads(field_res("viscous_velocity"))
                .writes(field_res("fluid_force"))
                .body = [this](NodeContext& c) { fluid_viscous(c); };
        }

        d.node("contacts", stage::kForces)
            .reads(struct_res("cell_list"))
            .reads(field_res("position"))
            .reads(field_res("kind"))
            .reads(field_res("block_id"))
            .reads(field_res("block_slot"))
            .reads(field_res("block_arm"))
            .reads(field_res("wall_normal"))
            .reads(field_res("id"))
            .reads(struct_res("blocks.bodies"))
            .reads(struct_res("blocks.slots"))
            .reads(global_res("dt"))
            .writes(struct_res("blocks.contacts"))
            .writes(global_res("dt_limit.contact"))
            .body = [this](NodeContext& c) { contacts(c); };

        auto& sum_node = d.node("sum", stage::kSums)
                             .reads(field_res("fluid_force"))
                             .reads(field_res("block_arm"))
                             .reads(field_res("kind"))
                             .reads(struct_res("blocks.bodies"))
                             .reads(struct_res("blocks.slots"))
                             .reads(struct_res("blocks.contacts"))
                             .writes(struct_res("blocks.wrench"));
        if (sys_)
            for (const auto& w : sys_->wrench_sources)
                sum_node.reads(w.wrench.resource());
        sum_node.body = [this](NodeContext& c) { sum(c); };

        auto& integrate_node = d.node("integrate", stage::kIntegrate)
                                   .reads(struct_res("blocks.wrench"))
                                   .reads(struct_res("blocks.slots"))
                                   .reads(global_res("dt"))
                                   .reads(field_res("block_offset"))
                                   .writes(struct_res("blocks.bodies"))
                                   .writes(struct_res("blocks.metrics"))
                                   .writes(field_res("position"))
                                   .writes(field_res("velocity"))
                                   .writes(field_res("block_arm"));
        if (sys_ && sys_->subcycle) {
            // The sub-cycle evaluates the contacts and the other sources itself.
            integrate_node.writes(struct_res("blocks.contacts"))
                .writes(struct_res("blocks.wrench"))
                .reads(field_res("id"))
                .reads(field_res("block_id"))
                .reads(field_res("wall_normal"));
            for (const auto& w : sys_->wrench_sources) {
                integrate_node.writes(w.wrench.resource());
                if (!w.state.empty())
                    integrate_node.writes(w.state);
            }
        }
        integrate_node.body = [this](NodeContext& c) { integrate(c); };
    }

    /// Before any particle: each structure has at least one particle per block along every
    /// axis, no two structures' boxes overlap, and a structure not cut by the walls has no
    /// particle in wall material (one that is cut keeps some). resolve_overlaps() checks the
    /// particles themselves afterwards (nothing closer than dp to a wall or another structure).
    void check_geometry(Simulation& sim) override {
        const auto& walls = sim.shared<WallGeometry>("walls");
        const auto& all = sys_->structures;
        double total = 0; // lattice points of the structures' boxes: an upper bound
        for (const auto& S : all) {
            const auto n = lattice(S);
            total += double(n[0]) * double(n[1]) * double(n[2]);
        }
        sim.store().check_room(total, "the structures");
        for (std::size_t s = 0; s < all.size(); ++s) {
            const auto& S = all[s];
            const auto n = lattice(S);
            for (int a = 0; a < 3; ++a)
                if (n[a] < S.split[a])
                    throw Error(fmt::format("{}: structure '{}' is {} particles along {}, fewer "
                                            "than its split {} (dp = {:.6g})",
                                            S.line, S.name, n[a], "xyz"[a], S.split[a], dp_));
            // Boxes only: meshes whose bounds overlap may still be apart (the particle check
            // after set-up sees them).
            for (std::size_t o = 0; o < s; ++o)
                if (!S.mesh && !all[o].mesh && (S.lo.array() < all[o].hi.array()).all() &&
                    (all[o].lo.array() < S.hi.array()).all())
                    throw Error(S.line + ": structure '" + S.name + "' overlaps structure '" +
                                all[o].name + "' (" + all[o].line +
                                "): their boxes share a volume");
            std::vector<char> inside;
            if (S.mesh)
                inside = S.mesh->sample(S.lo, dp_, n);
            const auto in = walls.overlap(S.lo, dp_, n, 0.0, 1e9, S.mesh ? &inside : nullptr);
            if (!S.cut_by_walls && in.fraction > 0)
                throw Error(fmt::format("{}: structure '{}': {:.1f} % of it lies in wall "
                                        "material ({}): move it clear, or set cut_by_walls = true "
                                        "to remove that part",
                                        S.line, S.name, 100 * in.fraction, join(in.walls)));
            if (S.cut_by_walls && in.fraction == 1)
                throw Error(S.line + ": structure '" + S.name +
                            "' lies entirely in wall material (" + join(in.walls) +
                            "): cut_by_walls would leave nothing of it");
        }
    }

    /// Particles per axis of a structure: floor(L / dp), like a fluid fill.
    std::array<long, 3> lattice(const Structure& S) const {
        std::array<long, 3> n;
        for (int a = 0; a < 3; ++a)
            n[a] = static_cast<long>(std::floor((S.hi[a] - S.lo[a]) / dp_ + 1e-9));
        return n;
    }

    void create_particles(Simulation& sim) override {
        auto& st = sim.store();
        std::uint32_t slot = 0;
        for (std::size_t s = 0; s < sys_->structures.size(); ++s) {
            auto& S = sys_->structures[s];
            S.first_body = static_cast<int>(sys_->bodies.size());
            S.bodies = static_cast<int>(S.split[0] * S.split[1] * S.split[2]);
            const auto n = lattice(S);
            const std::vector<char> in =
                S.mesh ? S.mesh->sample(S.lo, dp_, n) : std::vector<char>();
            // Blocks in x-fastest order; each block's particles get consecutive slots.
            for (long bk = 0; bk < S.split[2]; ++bk)
                for (long bj = 0; bj < S.split[1]; ++bj)
                    for (long bi = 0; bi < S.split[0]; ++bi) {
                        Body body;
                        body.structure = static_cast<int>(s);
                        body.cell = {bi, bj, bk};
                        body.slot_begin = slot;
                        const int id = static_cast<int>(sys_->bodies.size());
                        auto range = [&](int a, long c) {
                            return std::pair<long, long>{c * n[a] / S.split[a],
                                                         (c + 1) * n[a] / S.split[a]};
                        };
                        const auto [i0, i1] = range(0, bi);
                        const auto [j0, j1] = range(1, bj);
                        const auto [k0, k1] = range(2, bk);
                        body.face = double(std::max(
                            {(i1 - i0) * (j1 - j0), (j1 - j0) * (k1 - k0), (i1 - i0) * (k1 - k0)}));
                        for (long k = k0; k < k1; ++k)
                            for (long j = j0; j < j1; ++j)
                                for (long i = i0; i < i1; ++i) {
                                    if (S.mesh && !in[std::size_t((k * n[1] + j) * n[0] + i)])
                                        continue;
                                    const Vec3d x = S.lo + dp_ * Vec3d(i + 0.5, j + 0.5, k + 0.5);
                                    if (!sim.domain().inside(x))
                                        throw Error(sim.config().file() + ": structure '" + S.name +
                                                    "' has particles outside the domain");
                                    const Index p = st.add(Kind::block, x);
                                    st.get<std::int32_t>(block_id_)[p] = id;
                                    st.get<std::int32_t>(slot_)[p] =
                                        static_cast<std::int32_t>(slot++);
                                }
                        body.slot_end = slot;
                        if (body.slot_end == body.slot_begin)
                            throw Error(fmt::format(
                                "{}: block ({}, {}, {}) of structure '{}' has no particle: its "
                                "mesh leaves that cell of the split grid empty (split it "
                                "coarser)",
                                S.line, bi, bj, bk, S.name));
                        sys_->bodies.push_back(body);
                        sys_->wrench.emplace_back();
                    }
        }
    }

    /// Structures with cut_by_walls lose their particles closer than dp to a wall particle
    /// (keyed into terrain or walls); any other overlap with walls or other structures is an
    /// error. Fluid particles where the blocks are (closer than dp/2 to a block's box) are
    /// removed.
    void resolve_overlaps(Simulation& sim) override {
        cut_by_walls(sim);
        find_surface(sim.store());
        check_overlaps(sim);
        const auto& st = sim.store();
        const double e = 1e-9 * dp_, half = 0.5 * dp_;
        const auto kind = st.kinds();
        const auto pos = st.positions();
        const std::size_t removed = sim.remove_particles([&](Index i) {
            if (kind[i] != kFluid)
                return false;
            for (const auto& S : sys_->structures)
                if ((pos[i].array() > S.lo.array() - half + e).all() &&
                    (pos[i].array() < S.hi.array() + half - e).all())
                    return true;
            return false;
        });
        if (removed)
            log::info("blocks: removed {} fluid particles inside structures", removed);
    }

    void initialize(Simulation& sim) override {
        auto& st = sim.store();
        const auto kind = st.kinds();
        auto bid = st.get<std::int32_t>(block_id_);
        // Block particles got their id at creation; every other particle is -1.
        for (std::size_t i = 0; i < st.size(); ++i)
            if (kind[i] != kBlock)
                bid[i] = -1;
        nslots_ = sys_->bodies.empty() ? 0 : sys_->bodies.back().slot_end;
        index_.assign(nslots_, 0);
        rebuild_slots(index_, st.kinds(), st.get<std::int32_t>(slot_), st.generation());
        const auto pos = st.positions();
        auto off = st.get<Vec3d>(offset_);
        auto arm = st.get<Vec3d>(arm_);
        for (auto& b : sys_->bodies) {
            const auto& S = sys_->structures[b.structure];
            std::vector<Vec3d> x;
            for (std::uint32_t s = b.slot_begin; s < b.slot_end; ++s)
                x.push_back(pos[index_[s]]);
            const double mp = S.density * dp_ * dp_ * dp_;
            const auto mp_props = mass_properties(x, mp, dp_);
            const auto frame = principal_frame(mp_props.inertia);
            b.mass = mp_props.mass;
            b.moments = frame.moments;
            b.q = b.q_n = b.q_init = frame.q0;
            b.R = b.R_n = b.R0 = mp_props.centre;
            b.V = b.V_n = S.velocity;
            b.L = b.L_n = mp_props.inertia * S.angular_velocity;
            b.omega = angular_velocity(b.moments, b.q, b.L);
            for (std::uint32_t s = b.slot_begin; s < b.slot_end; ++s) {
                const Index i = index_[s];
                arm[i] = pos[i] - b.R;
                b.radius = std::max(b.radius, arm[i].norm());
                off[i] = b.q.conjugate() * arm[i];
            }
        }
        resolve_loads();
        std::size_t fluid = 0;
        for (std::size_t i = 0; i < st.size(); ++i)
            fluid += kind[i] == kFluid;
        metrics_.initialize(*sys_, fluid);
        auto vel = st.get<Vec3f>(velocity_);
        for (std::uint32_t s = 0; s < nslots_; ++s) {
            const Index i = index_[s];
            const auto& b = sys_->bodies[bid[i]];
            vel[i] = (b.V + b.omega.cross(arm[i])).cast<float>();
        }
        // Contacts are searched from surface particles only (ContactKernel::active): the
        // tables hold rows for those alone.
        ct_.springs.assign(std::size_t(nrows_) * kMaxContacts, Spring{});
        ct_.nsprings.assign(nslots_, 0);
        ct_.cand.assign(std::size_t(nrows_) * kMaxContacts, Candidate{});
        ct_.ncand.assign(nslots_, 0);
        ct_.force.assign(nslots_, Vec3d::Zero());
        ct_.wall.assign(nslots_, Vec3d::Zero());
        ct_.slot_limit.assign(nslots_, DtLimit{});
        neff_.assign(sys_->bodies.size() * (sys_->bodies.size() + 1), 0.0);
        cfl_ = sim.has_param("cfl") ? sim.param("cfl") : 0.2;
        if (subcycle_) {
            for (const auto& w : sys_->wrench_sources)
                if (!w.substep || !w.begin || !w.end || !w.initial_limit)
                    throw Error("blocks: [blocks] subcycle = true, but the force source '" +
                                w.wrench.resource() + "' cannot be evaluated in sub-steps");
            sub_arm_.assign(nslots_, Vec3d::Zero());
            wall_mean_.assign(sys_->bodies.size(), Vec3d::Zero());
            dem_dt_ = 0; // set at the first sub-cycle, once every source is initialised
        }
        for (std::size_t s = 0; s < sys_->structures.size(); ++s) {
            const auto& S = sys_->structures[s];
            const auto& w = sys_->wall_laws[s];
            log::info(
                "blocks: structure '{}': {} blocks, density {} kg/m3, E {:.3g} Pa, nu {}, "
                "k_n {:.4g} N/m^1.5 against walls, restitution {} / floor {} (floor damping c "
                "{:.4f}; PHYSICS.md's linear rule would give {:.4f}), friction {} / floor {}",
                S.name, S.split[0] * S.split[1] * S.split[2], S.density, S.E, S.nu, w.kn,
                S.restitution, S.floor_restitution, w.c, linear_damping_for(S.floor_restitution),
                S.friction, S.floor_friction);
        }
    }

    double initial_dt(const Simulation& sim) const override {
        return subcycle_ ? cfl_travel_dt() * cfl_ : initial_contact_dt(sim);
    }

    /// With the sub-cycle, the step limit that keeps the contact candidates valid: no block
    /// point travels more than kTravel dp in a step (v dt + a dt^2 / 2, with the latest
    /// acceleration, at least gravity's, and the spin's centripetal one), divided by C_CFL.
    double cfl_travel_dt() const {
        double dtl = std::numeric_limits<double>::infinity();
        for (const auto& b : sys_->bodies) {
            const Structure& S = sys_->structures[b.structure];
            const Vec3d V = b.mass > 0 ? b.V : S.velocity;
            const double w = b.mass > 0 ? b.omega.norm() : S.angular_velocity.norm();
            const double v = V.norm() + w * b.radius;
            const double a = std::max(b.A.norm(), gravity_.norm()) + w * w * b.radius;
            const double d = kTravel * dp_;
            if (a > 0)
                dtl = std::min(dtl, (std::sqrt(v * v + 2 * a * d) - v) / a);
            else if (v > 0)
                dtl = std::min(dtl, d / v);
        }
        return dtl / cfl_;
    }

    double initial_contact_dt(const Simulation&) const {
        // The contact limit of the first step, before any contact was seen: a block of mass M
        // meeting a wall with its largest face at its initial speed (at least the speed of a
        // fall through dp).
        double dt = std::numeric_limits<double>::infinity();
        const double g = gravity_.norm();
        for (const auto& b : sys_->bodies) {
            const auto& S = sys_->structures[b.structure];
            const double v =
                std::max(S.velocity.norm() + S.angular_velocity.norm() * (S.hi - S.lo).norm(),
                         std::sqrt(2 * g * dp_) + 1e-3);
            const double tc =
                hertz_contact_time(b.mass / b.face, sys_->wall_laws[b.structure].kn, v);
            dt = std::min(dt, tc / 40);
        }
        return dt;
    }

    void sample(Simulation& sim) override {
        if (sys_->bodies.empty() || !sim.writes_output())
            return;
        if (!blocks_csv_.is_open()) {
            blocks_csv_ = CsvWriter(
                sim.out_dir() / "blocks.csv",
                {"time_s",         "block",     "x_m",      "y_m",      "z_m",      "vx_m_s",
                 "vy_m_s",         "vz_m_s",    "ax_m_s2",  "ay_m_s2",  "az_m_s2",  "rotation_deg",
                 "displacement_m", "mass_kg",   "wx_rad_s", "wy_rad_s", "wz_rad_s", "Lx_kg_m2_s",
                 "Ly_kg_m2_s",     "Lz_kg_m2_s"},
                17, sim.resumed_at());
            std::vector<std::string> cols{"time_s", "target", "fx_N", "fy_N", "fz_N"};
            if (wall_force_)
                for (const char* c : {"jx_N_s", "jy_N_s", "jz_N_s"})
                    cols.push_back(c);
            forces_csv_ = CsvWriter(sim.out_dir() / "forces.csv", cols, 17, sim.resumed_at());
        }
        const double t = sim.time();
        for (std::size_t i = 0; i < sys_->bodies.size(); ++i) {
            const auto& b = sys_->bodies[i];
            blocks_csv_.row({t,
                             double(i),
                             b.R[0],
                             b.R[1],
                             b.R[2],
                             b.V[0],
                             b.V[1],
                             b.V[2],
                             b.A[0],
                             b.A[1],
                             b.A[2],
                             b.rotation_deg(),
                             (b.R - b.R0).norm(),
                             b.mass,
                             b.omega[0],
                             b.omega[1],
                             b.omega[2],
                             b.L[0],
                             b.L[1],
                             b.L[2]});
        }
        // forces.csv: target = block id, -1 - s for structure s's total, -1000 for all blocks,
        // -2000 for the walls (with wall_force; its jx.. columns are the impulse the walls gave
        // fluid and blocks since t = 0).
        const std::size_t extra = wall_force_ ? 3 : 0;
        auto row = [&](double target, const Vec3d& f, const Vec3d& j) {
            std::vector<double> r{t, target, f[0], f[1], f[2]};
            for (std::size_t k = 0; k < extra; ++k)
                r.push_back(j[k]);
            forces_csv_.row(r);
        };
        Vec3d total = Vec3d::Zero();
        std::vector<Vec3d> per(sys_->structures.size(), Vec3d::Zero());
        for (std::size_t i = 0; i < sys_->bodies.size(); ++i) {
            row(double(i), sys_->wrench[i].F_fluid, Vec3d::Zero());
            per[sys_->bodies[i].structure] += sys_->wrench[i].F_fluid;
            total += sys_->wrench[i].F_fluid;
        }
        for (std::size_t s = 0; s < per.size(); ++s)
            row(-1.0 - double(s), per[s], Vec3d::Zero());
        row(-1000, total, Vec3d::Zero());
        if (wall_force_)
            row(-2000, wall_total(), wall_impulse_);
    }

    /// What the module carries between steps (checkpoints). Contact candidates and springs
    /// persist from step to step, the sub-cycle's saved copies and travel bookkeeping from
    /// half-step to half-step; the rest is here because a later node may read it before it
    /// rewrites it.
    template <class IO, class Self> static void carried(IO io, Self& m) {
        io("contact_force", m.ct_.force);
        io("wall_contact", m.ct_.wall);
        io("slot_limit", m.ct_.slot_limit);
        io("neff", m.neff_);
        io("frames", m.frames_);
        io("outside", m.outside_);
        io("load_force", m.load_force_);
        io("load_torque", m.load_torque_);
        io("step0", m.step0_);
        io("sub_arm", m.sub_arm_);
        io("ref", m.ref_);
        io("wall_mean", m.wall_mean_);
        io("travel", m.travel_);
        io("walls_fluid", m.walls_fluid_);
        io("wall_impulse", m.wall_impulse_);
        io("peak_fluid_force", m.peak_fluid_force_);
        io("dem_dt", m.dem_dt_);
        io("next_dem_dt", m.next_dem_dt_);
        io("sub_steps", m.sub_steps_);
        io("substeps_run", m.substeps_run_);
    }

    void save_state(const Simulation&, StateWriter& w) const override {
        w.put("bodies", sys_->bodies);
        w.put("wrench", sys_->wrench);
        put_packed(w, "candidates", ct_.cand, ct_.ncand);
        put_packed(w, "springs", ct_.springs, ct_.nsprings);
        put_packed(w, "saved_springs", saved_springs_, saved_nsprings_);
        carried(StateSave{w}, *this);
        metrics_.save(w);
    }

    void load_state(Simulation&, const StateReader& r) override {
        std::vector<Body> bodies;
        r.get("bodies", bodies);
        r.expect_size("bodies", bodies, sys_->bodies.size());
        sys_->bodies = std::move(bodies);
        std::vector<BodyWrench> wrench;
        r.get("wrench", wrench);
        r.expect_size("wrench", wrench, sys_->bodies.size());
        sys_->wrench = std::move(wrench);
        get_packed(r, "candidates", ct_.cand, ct_.ncand);
        get_packed(r, "springs", ct_.springs, ct_.nsprings);
        get_packed(r, "saved_springs", saved_springs_, saved_nsprings_);
        carried(StateLoad{r}, *this);
        metrics_.load(r);
    }

    /// Tables of a row of kMaxContacts entries per surface slot (row_), of which count[s] are
    /// used: only those are saved (a checkpoint of the whole tables would be mostly unused
    /// entries).
    template <class T>
    void put_packed(StateWriter& w, const std::string& key, const std::vector<T>& table,
                    const std::vector<int>& count) const {
        std::vector<T> used;
        for (std::size_t s = 0; s < count.size(); ++s)
            for (int q = 0; q < count[s]; ++q)
                used.push_back(table[at(std::uint32_t(s), q)]);
        w.put(key, used);
        w.put(key + ".count", count);
        w.put(key + ".rows", table.size());
    }
    template <class T>
    void get_packed(const StateReader& r, const std::string& key, std::vector<T>& table,
                    std::vector<int>& count) const {
        std::vector<T> used;
        std::size_t rows = 0;
        r.get(key, used);
        r.get(key + ".count", count);
        r.get(key + ".rows", rows);
        table.assign(rows, T{});
        std::size_t k = 0;
        for (std::size_t s = 0; s < count.size(); ++s) {
            if (count[s] < 0 || count[s] > kMaxContacts ||
                k + std::size_t(count[s]) > used.size() ||
                (count[s] > 0 && (s >= row_.size() || row_[s] < 0 ||
                                  (std::size_t(row_[s]) + 1) * kMaxContacts > rows)))
                r.fail(key, "does not match its counts");
            for (int q = 0; q < count[s]; ++q)
                table[at(std::uint32_t(s), q)] = used[k++];
        }
    }

    void report(const Simulation& sim, toml::table& m) override {
        toml::table blocks;
        double most = -1;
        int most_id = -1;
        for (std::size_t i = 0; i < sys_->bodies.size(); ++i) {
            const auto& b = sys_->bodies[i];
            const auto& S = sys_->structures[b.structure];
            blocks.insert(std::to_string(i),
                          toml::table{{"structure", S.name},
                                      {"cell", toml::array{b.cell[0], b.cell[1], b.cell[2]}},
                                      {"mass", b.mass},
                                      {"max_displacement", b.max_disp},
                                      {"max_velocity", b.max_speed},
                                      {"max_acceleration", b.max_acc},
                                      {"max_rotation_deg", b.max_rot},
                                      {"final_position", toml::array{b.R[0], b.R[1], b.R[2]}}});
            if (b.max_disp > most) {
                most = b.max_disp;
                most_id = static_cast<int>(i);
            }
        }
        m.insert("blocks", std::move(blocks));
        if (most_id >= 0) {
            m.insert("most_moved_block", most_id);
            m.insert("max_block_displacement", most);
        }
        m.insert("peak_impact_force", peak_fluid_force_);
        if (subcycle_)
            m.insert("dem_substeps", std::int64_t(substeps_run_)); // predictors' and correctors'

        const auto kind = sim.store().kinds();
        const auto pos = sim.store().positions();
        metrics_.report(
            *sys_, sim.store().size(), [&](std::size_t i) { return kind[i] == kFluid; },
            [&](std::size_t i) { return pos[i]; }, m);
    }

private:
    Structure read_structure(Simulation& sim, Section& t, int k) {
        Structure S;
        S.name = t.string("name", "structure" + std::to_string(k));
        S.line = t.where();
        if (t.has("mesh")) {
            // A closed STL / OBJ surface: its inside on the lattice from its bounds' minimum.
            if (t.has("min") || t.has("max"))
                t.fail("mesh", "replaces min and max: give one or the other");
            S.mesh = std::make_shared<const TriMesh>(load_mesh(t, "mesh"));
            S.lo = S.mesh->lo();
            S.hi = S.mesh->hi();
        } else {
            S.lo = t.vec3("min");
            S.hi = t.vec3("max");
        }
        for (int a = 0; a < 3; ++a)
            if (!(S.hi[a] > S.lo[a]))
                t.fail("max", "must be greater than min on every axis");
        const Domain& d = sim.domain();
        for (int a = 0; a < 3; ++a)
            if (S.lo[a] < d.lo[a] - 1e-12 || S.hi[a] > d.hi[a] + 1e-12)
                t.fail(S.lo[a] < d.lo[a] - 1e-12 ? "min" : "max",
                       "lies outside the domain on axis " + std::string(1, "xyz"[a]));
        const Vec3d split = t.vec3("split", Vec3d(1, 1, 1));
        for (int a = 0; a < 3; ++a) {
            if (!(split[a] >= 1) || split[a] != std::floor(split[a]))
                t.fail("split", "must be 3 integers >= 1 (blocks along x, y, z)");
            S.split[a] = static_cast<long>(split[a]);
        }
        S.density = t.number("density", Range::gt(0).because("kg/m^3"));
        S.E = t.number("E", Range::gt(0).because("Young's modulus, Pa"));
        S.nu = t.number("nu", Range::ge(0).lt(0.5).because("Poisson's ratio"));
        S.restitution = t.number("restitution", Range::gt(0).le(1), 0.5);
        S.floor_restitution = t.number("floor_restitution", Range::gt(0).le(1), S.restitution);
        S.friction = t.number("friction", Range::ge(0).because("Coulomb coefficient"), 0.5);
        S.floor_friction =
            t.number("floor_friction", Range::ge(0).because("Coulomb coefficient"), S.friction);
        S.velocity = t.vec3("velocity", Vec3d::Zero());
        S.angular_velocity = t.vec3("angular_velocity", Vec3d::Zero());
        S.cut_by_walls = t.boolean("cut_by_walls", false);
        S.flow = t.vec3("flow_direction", Vec3d::UnitX());
        if (!(S.flow.norm() > 0))
            t.fail("flow_direction", "must be a non-zero vector (the direction of the flow)");
        S.flow.normalize();
        for (const auto& o : sys_->structures)
            if (o.name == S.name)
                t.fail("name", "'" + S.name + "' is used by another structure");
        return S;
    }

    void read_load(Section& t) {
        LoadSpec l;
        const std::string name = t.string("structure");
        l.structure = sys_->find(name);
        if (l.structure < 0)
            t.fail("structure", "no [[structure]] is named '" + name + "'");
        const auto& S = sys_->structures[l.structure];
        if (t.has("block")) {
            const Vec3d c = t.vec3("block");
            std::array<long, 3> cell;
            for (int a = 0; a < 3; ++a) {
                if (c[a] != std::floor(c[a]) || c[a] < 0 || c[a] >= double(S.split[a]))
                    t.fail("block", "must be 3 integers, the block's place in the structure's "
                                    "split grid (0 <= i < split)");
                cell[a] = static_cast<long>(c[a]);
            }
            l.cell = cell;
        }
        l.force = t.vec3("force", Vec3d::Zero());
        l.rate = t.vec3("rate", Vec3d::Zero());
        l.start = t.number("start", Range::ge(0).because("s"), 0.0);
        if (t.has("point"))
            l.point = t.vec3("point");
        if (l.force == Vec3d::Zero() && l.rate == Vec3d::Zero())
            t.fail("force", "a [[load]] needs a non-zero force or rate");
        load_specs_.push_back(l);
    }

    /// The loads on each body, once the bodies have their centre and frame.
    void resolve_loads() {
        loads_.clear();
        for (const auto& l : load_specs_) {
            const auto& S = sys_->structures[l.structure];
            for (int bi = S.first_body; bi < S.first_body + S.bodies; ++bi) {
                const Body& b = sys_->bodies[bi];
                if (l.cell && *l.cell != b.cell)
                    continue;
                Load r;
                r.body = bi;
                r.force = l.force;
                r.rate = l.rate;
                r.start = l.start;
                r.offset = l.point ? b.offset(*l.point) : Vec3d::Zero();
                loads_.push_back(r);
            }
        }
    }

    /// Slot -> store index, after particles were added or re-sorted.
    /// index[slot] = the store index of the block particle in that slot, for the particle
    /// order of `generation`.
    void rebuild_slots(std::vector<Index>& index, std::span<const std::uint8_t> kind,
                       std::span<const std::int32_t> slot, std::uint64_t generation) {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, kind.size(), 4096),
                          [&](const auto& r) {
                              for (std::size_t i = r.begin(); i < r.end(); ++i)
                                  if (kind[i] == kBlock)
                                      index[slot[i]] = static_cast<Index>(i);
                          });
        generation_ = generation;
    }

    // --- blocks.fluid -----------------------------------------------------------------------
    struct FluidKernel {
        const BlocksModule& m;
        std::span<const std::uint8_t> kind;
        std::span<const Vec3f> vel;
        std::span<const float> rho, pres, eta;
        std::span<Vec3f> force;
        float support2;               ///< the cut-off test of sph.forces and hbp.forces (float)
        std::span<const Index> slots; ///< blocks.slots: the block particles
        using Acc = Vec3f;
        /// dx and r2 bit for bit as sph.forces sees the pair (from the other side).
        static constexpr bool kCellOffsets = true;
        /// The block particles alone, unless the walls' force is wanted too.
        std::optional<std::span<const Index>> subset() const {
            if (m.wall_force_)
                return std::nullopt;
            return slots;
        }
        bool active(Index i) const {
            return kind[i] == kBlock || (m.wall_force_ && kind[i] == kWall);
        }
        bool fluid_only(Index) const { return true; }
        void begin(Index, Acc& a) const { a.setZero(); }
        void pair(Index k, Index j, const Vec3d& dx, double r2, Acc& a) const {
            const float r2f = static_cast<float>(r2); // exact: the pair loop's float r2
            // The same cut-off test as the fluid side's nodes, so no pair counts on one side.
            if (!(r2f < support2))
                return;
            // Exactly minus sph.forces' pressure + AV term on j from k.
            a += sph_solid_term(m.sph_const_, dx.cast<float>(), r2f, vel[k], vel[j], rho[k], rho[j],
                                pres[k], pres[j]);
            if (!eta.empty() && (kind[k] == kBlock || m.viscous_walls_)) {
                // Exactly minus hbp.forces' no-slip wall term on j (Morris form with j's
                // viscosity on both sides and the ghost velocity of k).
                const float Fw = m.kernel_.grad_factor(std::sqrt(r2f));
                a -= morris_wall_term(static_cast<float>(m.sph_.mass), eta[j], rho[j], rho[k], Fw,
                                      r2f, static_cast<float>(m.eta2_), vel[j], vel[k]);
            }
        }
        /// The force is m_k = rho0 dp^3 (the fluid particle mass, PHYSICS.md §4) times the sum.
        void end(Index k, const Acc& a) const { force[k] = static_cast<float>(m.sph_.mass) * a; }
    };

    /// blocks.fluid_viscous (implicit viscosity): minus the no-slip wall term that the implicit
    /// solve gave fluid particle j from k, with j's solved velocity (viscous_velocity), added to
    /// the pressure force blocks.fluid left in fluid_force.
    struct FluidViscousKernel {
        const BlocksModule& m;
        std::span<const std::uint8_t> kind;
        std::span<const Vec3f> vel, vvel;
        std::span<const float> rho, eta;
        std::span<Vec3f> force;
        float support2;
        std::span<const Index> slots; ///< blocks.slots: the block particles
        using Acc = Vec3f;
        static constexpr bool kCellOffsets = true;
        /// The block particles alone, unless the walls' force is wanted too.
        std::optional<std::span<const Index>> subset() const {
            if (m.wall_force_)
                return std::nullopt;
            return slots;
        }
        bool active(Index i) const {
            return kind[i] == kBlock || (m.wall_force_ && kind[i] == kWall);
        }
        bool fluid_only(Index) const { return true; }
        void begin(Index, Acc& a) const { a.setZero(); }
        void pair(Index k, Index j, const Vec3d&, double r2, Acc& a) const {
            const float r2f = static_cast<float>(r2);
            if (!(r2f < support2) || !(kind[k] == kBlock || m.viscous_walls_))
                return;
            const float Fw = m.kernel_.grad_factor(std::sqrt(r2f));
            a -= morris_wall_term(static_cast<float>(m.sph_.mass), eta[j], rho[j], rho[k], Fw, r2f,
                                  static_cast<float>(m.eta2_), vvel[j], vel[k]);
        }
        void end(Index k, const Acc& a) const { force[k] += static_cast<float>(m.sph_.mass) * a; }
    };

    /// The block particles (blocks.slots), as the node reads them.
    std::span<const Index> block_particles(NodeContext& c) const {
        return std::span<const Index>(c.read(slots_).data(), nslots_);
    }

    void fluid_viscous(NodeContext& c) {
        if (nslots_ == 0 && !wall_force_)
            return;
        FluidViscousKernel k{*this,
                             c.read<std::uint8_t>(kind_),
                             c.read<Vec3f>(velocity_),
                             c.read<Vec3f>(viscous_velocity_),
                             c.read<float>(rho_),
                             c.read<float>(viscosity_),
                             c.write<Vec3f>(fluid_force_),
                             static_cast<float>(kernel_.support() * kernel_.support()),
                             block_particles(c)};
        gather_pairs(c.read(sim_->cell_list()), k);
    }

    void fluid(NodeContext& c) {
        if (nslots_ == 0 && !wall_force_)
            return;
        FluidKernel k{*this,
                      c.read<std::uint8_t>(kind_),
                      c.read<Vec3f>(velocity_),
                      c.read<float>(rho_),
                      c.read<float>(pressure_),
                      viscous_ && !implicit_viscous_ ? c.read<float>(viscosity_)
                                                     : std::span<const float>{},
                      c.write<Vec3f>(fluid_force_),
                      static_cast<float>(kernel_.support() * kernel_.support()),
                      block_particles(c)};
        gather_pairs(c.read(sim_->cell_list()), k);
    }

    // --- blocks.contacts ----------------------------------------------------------------------
    struct ContactKernel {
        BlocksModule& m;
        std::span<const std::uint8_t> kind;
        std::span<const ParticleId> id;
        std::span<const std::int32_t> bid, slot;
        std::span<const Vec3d> arm;
        std::span<const Vec3f> normal;
        std::span<const Vec3d> pos;
        const std::vector<Eigen::Matrix3d>& frames;
        double r2max;
        std::span<const Index> slots; ///< blocks.slots: the block particles
        struct Acc {};
        /// Only block particles make contacts.
        std::optional<std::span<const Index>> subset() const { return slots; }
        bool active(Index i) const { return kind[i] == kBlock && m.surface_[slot[i]]; }
        double radius2() const { return r2max; }
        bool fluid_only(Index) const { return false; }
        void begin(Index i, Acc&) const { m.ct_.ncand[slot[i]] = 0; }
        void pair(Index k, Index l, const Vec3d& dx, double r2, Acc&) const {
            if (r2 >= r2max || kind[l] == kFluid || (kind[l] != kWall && kind[l] != kBlock))
                return;
            const int A = bid[k];
            const Body& a = m.sys_->bodies[A];
            const Vec3d vk = a.V + a.omega.cross(arm[k]);
            Candidate cd;
            cd.partner_id = id[l];
            if (kind[l] == kWall) {
                cd.body = -1;
                cd.g = wall_contact(dx, normal[l].cast<double>(), m.dp_);
                cd.v = vk;
            } else {
                const int B = bid[l];
                if (B == A)
                    return;
                cd.body = B;
                cd.g = block_contact(dx, frames[std::min(A, B)], m.dp_);
                const Body& b = m.sys_->bodies[B];
                cd.v = vk - (b.V + b.omega.cross(arm[l]));
            }
            // The sub-cycle keeps every pair within reach: it may touch within the step.
            cd.active = cd.engaged();
            if (!cd.active && !m.subcycle_)
                return;
            if (m.subcycle_) {
                cd.partner = l;
                const Vec3d xl = cd.body < 0 ? pos[l] : Vec3d(m.sys_->bodies[cd.body].R + arm[l]);
                if (cd.body >= 0)
                    cd.partner_slot = static_cast<std::uint32_t>(slot[l]);
                cd.shift = dx - ((a.R + arm[k]) - xl);
            }
            const std::uint32_t s = slot[k];
            if (m.ct_.ncand[s] >= kMaxContacts)
                throw Error("blocks: particle " + std::to_string(id[k]) + " has more than " +
                            std::to_string(kMaxContacts) + " contacts (overlapping structures?)");
            m.ct_.cand[m.at(s, m.ct_.ncand[s]++)] = cd;
        }
        void end(Index, const Acc&) const {}
    };

    std::size_t neff_index(int A, int B) const {
        // Canonical (lower id first) so that both sides of a pair read the same count.
        const std::size_t nb = sys_->bodies.size();
        if (B < 0)
            return std::size_t(A) * (nb + 1) + nb;
        return std::size_t(std::min(A, B)) * (nb + 1) + std::size_t(std::max(A, B));
    }

    void contacts(NodeContext& c) {
        if (nslots_ == 0)
            return;
        // What the node declared, taken from its context (the kernel and evaluate_contacts
        // below work on these tables).
        const std::vector<Body>& bodies = c.read(bodies_);
        c.write(contacts_);
        const bool corr = c.phase() == Phase::corrector;
        const double dt = c.step().dt;
        std::vector<Eigen::Matrix3d>& frames = frames_;
        frames.resize(bodies.size());
        for (std::size_t b = 0; b < bodies.size(); ++b)
            frames[b] = bodies[b].turn().toRotationMatrix();
        const auto slot = c.read<std::int32_t>(slot_);
        const auto bid = c.read<std::int32_t>(block_id_);
        const auto own_id = c.read<ParticleId>(id_);
        ContactKernel k{*this,
                        c.read<std::uint8_t>(kind_),
                        own_id,
                        bid,
                        slot,
                        c.read<Vec3d>(arm_),
                        c.read<Vec3f>(normal_),
                        c.read<Vec3d>(pos_),
                        frames,
                        3.0 * dp_ * dp_ * (1 + 1e-9),
                        block_particles(c)};
        gather(c.read(sim_->cell_list()), c.read<Vec3d>(pos_), k);
        if (subcycle_) {
            // The forces come in blocks.integrate's sub-steps; here only the travel limit.
            c.write(limit_) = DtLimit{cfl_travel_dt(), 0};
            return;
        }
        c.write(limit_) = evaluate_contacts(corr ? 0.5 * dt : 0, dt, corr, own_id, bid);
    }

    /// Contact forces of the candidates that are active (into ct_.force, ct_.wall):
    /// the tangential springs start from ct_.springs and advance h_force for the force; with
    /// `keep` the springs advanced h_keep are stored back. Returns the contact time limit.
    DtLimit evaluate_contacts(double h_force, double h_keep, bool keep_springs,
                              std::span<const ParticleId> own_id,
                              std::span<const std::int32_t> bid) {

        // Touching weight per pair of bodies (and body-wall): each contact gets the pair's
        // reduced mass divided by it, so a face of many contacts restitutes like one contact.
        const std::size_t nb = sys_->bodies.size();
        std::fill(neff_.begin(), neff_.end(), 0.0);
        tbb::parallel_for(std::size_t(0), nb, [&](std::size_t A) {
            const Body& a = sys_->bodies[A];
            for (std::uint32_t s = a.slot_begin; s < a.slot_end; ++s)
                for (int q = 0; q < ct_.ncand[s]; ++q) {
                    const Candidate& cd = ct_.cand[at(s, q)];
                    // Row A owns pairs with B > A and walls: written by this task only.
                    if (cd.active && cd.g.touching() && (cd.body < 0 || cd.body > int(A)))
                        neff_[neff_index(int(A), cd.body)] += cd.g.w;
                }
        });

        const double inv_cfl = 1.0 / cfl_;
        const std::size_t ns = sys_->structures.size();
        tbb::parallel_for(tbb::blocked_range<std::uint32_t>(0, nslots_, 256), [&](const auto& r) {
            for (std::uint32_t s = r.begin(); s < r.end(); ++s) {
                const Index i = index_[s];
                const int A = bid[i];
                const Body& a = sys_->bodies[A];
                Vec3d f = Vec3d::Zero(), fw = Vec3d::Zero();
                DtLimit lim;
                Spring* keep = row_[s] >= 0 ? &ct_.springs[at(s, 0)] : nullptr; // interior: none
                Spring old[kMaxContacts];
                const int nold = ct_.nsprings[s];
                std::copy(keep, keep + nold, old);
                int nkeep = 0;
                for (int q = 0; q < ct_.ncand[s]; ++q) {
                    const Candidate& cd = ct_.cand[at(s, q)];
                    if (!cd.active)
                        continue;
                    const ContactLaw& law =
                        cd.body < 0 ? sys_->wall_laws[a.structure]
                                    : sys_->laws[std::size_t(a.structure) * ns +
                                                 std::size_t(sys_->bodies[cd.body].structure)];
                    double mstar = a.mass;
                    if (cd.body >= 0) {
                        const double mb = sys_->bodies[cd.body].mass;
                        mstar = a.mass * mb / (a.mass + mb);
                    }
                    const double vn = cd.v.dot(cd.g.n);
                    if (!cd.g.touching()) {
                        // Closing in: limit dt by the impact it is about to make, as if a
                        // whole face met at once (the smallest share of the mass a contact
                        // can get), so the step resolves the impact from its start.
                        const double faces =
                            std::max(a.face, cd.body >= 0 ? sys_->bodies[cd.body].face : 0.0);
                        const double tc = hertz_contact_time(mstar / faces, law.kn, vn);
                        take(lim, tc / 40 * inv_cfl, own_id[i]);
                        continue;
                    }
                    // The touching weight of the pair of bodies, as counted from the lower id's
                    // side; at least this contact's own (a pair across a periodic boundary
                    // could be seen touching from one side only).
                    mstar /= std::max(neff_[neff_index(A, cd.body)], cd.g.w);
                    Vec3d xi = Vec3d::Zero();
                    for (int o = 0; o < nold; ++o)
                        if (old[o].partner_id == cd.partner_id) {
                            xi = tangent_spring(old[o].xi, cd.g.n);
                            break;
                        }
                    const auto cf = contact_force(law, cd.g, cd.v, mstar, xi, h_force, h_keep);
                    Vec3d fc = cf.f;
                    if (cd.body >= 0 && sys_->bodies[cd.body].structure == a.structure &&
                        !sys_->same_structure_contact_scale.empty())
                        fc *= sys_->same_structure_contact_scale[a.structure];
                    f += fc;
                    if (cd.body < 0)
                        fw += fc;
                    if (keep_springs)
                        keep[nkeep++] = {cd.partner_id, 0, cf.xi};
                    const double v =
                        std::max(std::abs(vn), hertz_overlap_speed(mstar, law.kn, cd.g.delta));
                    take(lim, hertz_contact_time(mstar, law.kn, v) / 40 * inv_cfl, own_id[i]);
                }
                if (keep_springs)
                    ct_.nsprings[s] = nkeep; // the springs of the step are committed here only
                ct_.force[s] = f;
                ct_.wall[s] = fw;
                ct_.slot_limit[s] = lim;
            }
        });
        DtLimit lim;
        for (std::uint32_t s = 0; s < nslots_; ++s)
            take(lim, ct_.slot_limit[s].dt, ct_.slot_limit[s].id);
        return lim;
    }

    /// Force of the walls on fluid and blocks in the latest half-step (with wall_force).
    Vec3d wall_total() const {
        Vec3d f = -walls_fluid_;
        for (const auto& w : sys_->wrench)
            f += w.F_wall;
        return f;
    }

    static void take(DtLimit& lim, double dt, std::uint64_t id) {
        if (dt < lim.dt || (dt == lim.dt && id < lim.id))
            lim = {dt, id};
    }

    // --- blocks.sum ---------------------------------------------------------------------------
    void sum(NodeContext& c) {
        const auto ff = c.read<Vec3f>(fluid_force_);
        const auto arm = c.read<Vec3d>(arm_);
        const std::vector<Body>& bodies = c.read(bodies_);
        std::vector<BodyWrench>& wrench = c.write(wrench_);
        const std::vector<Index>& index = c.read(slots_);
        const Contacts& ct = c.read(contacts_);
        std::vector<const SourceWrench*> sources;
        for (const auto& w : sys_->wrench_sources)
            sources.push_back(&c.read(w.wrench));
        tbb::parallel_for(std::size_t(0), bodies.size(), [&](std::size_t bi) {
            const Body& b = bodies[bi];
            Vec3d F = Vec3d::Zero(), T = Vec3d::Zero(), Ff = Vec3d::Zero(), Fw = Vec3d::Zero();
            Vec3d Tf = Vec3d::Zero();
            for (std::uint32_t s = b.slot_begin; s < b.slot_end; ++s) {
                const Index i = index[s];
                const Vec3d fl = ff[i].cast<double>();
                const Vec3d f = fl + ct.force[s];
                F += f;
                T += arm[i].cross(f);
                Ff += fl;
                Tf += arm[i].cross(fl);
                Fw += ct.wall[s];
            }
            // Other modules' forces on whole bodies (e.g. bonds), in registration order.
            for (const SourceWrench* w : sources) {
                F += w->force[bi];
                T += w->torque[bi];
            }
            BodyWrench& out = wrench[bi];
            out.F = F;
            out.T = T;
            out.F_fluid = Ff;
            out.T_fluid = Tf;
            if (!subcycle_)
                out.F_wall = Fw; // the sub-cycle sets its mean over the sub-steps
        });
        if (wall_force_) {
            const auto kind = c.read<std::uint8_t>(kind_);
            walls_fluid_ = tbb::parallel_deterministic_reduce(
                tbb::blocked_range<std::size_t>(0, ff.size(), 4096), Vec3d(Vec3d::Zero()),
                [&](const auto& r, Vec3d acc) {
                    for (std::size_t i = r.begin(); i < r.end(); ++i)
                        if (kind[i] == kWall)
                            acc += ff[i].cast<double>();
                    return acc;
                },
                [](const Vec3d& x, const Vec3d& y) { return Vec3d(x + y); });
        }
    }

    // --- blocks.integrate ---------------------------------------------------------------------
    void integrate(NodeContext& c) {
        if (nslots_ == 0)
            return;
        // What the node declared, taken from its context (the helpers below work on these
        // tables); the sub-cycle also writes the wrench and the contacts.
        c.write(bodies_);
        c.read(slots_);
        c.write(metrics_h_);
        if (subcycle_) {
            c.write(wrench_);
            c.write(contacts_);
        } else {
            c.read(wrench_);
        }
        const bool pred = c.phase() == Phase::predictor;
        const double dt = c.step().dt;
        // External loads at the time of the rates: t_n in the predictor, t_n+1/2 in the corrector.
        const double t_rates = c.step().time + (pred ? 0.0 : 0.5 * dt);
        if (subcycle_)
            subcycle(c, pred, dt);
        else
            advance_bodies(pred, dt, t_rates);
        if (!pred)
            for (auto& b : sys_->bodies) {
                b.max_disp = std::max(b.max_disp, (b.R - b.R0).norm());
                b.max_speed = std::max(b.max_speed, b.V.norm());
                b.max_acc = std::max(b.max_acc, b.A.norm());
                b.max_rot = std::max(b.max_rot, b.rotation_deg());
            }
        if (!pred) {
            Vec3d total = Vec3d::Zero();
            for (const auto& w : sys_->wrench)
                total += w.F_fluid;
            peak_fluid_force_ = std::max(peak_fluid_force_, total.norm());
            metrics_.update(*sys_, t_rates);
            if (wall_force_) {
                // Impulse of the walls on fluid and blocks: the corrector's rates advance the
                // step (symplectic), so dt times this half-step's forces.
                wall_impulse_ += dt * wall_total();
            }
        }
        auto pos = c.write<Vec3d>(pos_);
        auto vel = c.write<Vec3f>(velocity_);
        auto arm = c.write<Vec3d>(arm_);
        const auto off = c.read<Vec3d>(offset_);
        const Domain& dom = sim_->domain();
        outside_.assign(sys_->bodies.size(), 0);
        tbb::parallel_for(std::size_t(0), sys_->bodies.size(), [&](std::size_t bi) {
            const Body& b = sys_->bodies[bi];
            const Eigen::Matrix3d Q = b.q.toRotationMatrix();
            for (std::uint32_t s = b.slot_begin; s < b.slot_end; ++s) {
                const Index i = index_[s];
                arm[i] = Q * off[i];
                pos[i] = dom.wrap(b.R + arm[i]);
                vel[i] = (b.V + b.omega.cross(arm[i])).cast<float>();
                outside_[bi] |= !dom.inside(pos[i]);
            }
        });
        // A block is never dropped piecemeal like an escaping fluid particle: leaving the
        // domain stops the run.
        for (std::size_t bi = 0; bi < sys_->bodies.size(); ++bi)
            if (outside_[bi]) {
                const Body& b = sys_->bodies[bi];
                throw Error("block " + std::to_string(bi) + " of structure '" +
                            sys_->structures[b.structure].name + "' left the domain at t = " +
                            std::to_string(c.step().time) + " s (centre at " +
                            std::to_string(b.R[0]) + ", " + std::to_string(b.R[1]) + ", " +
                            std::to_string(b.R[2]) + " m): enlarge [domain] or add walls");
            }
    }

    /// The DEM sub-cycle of a half-step: from the step's start state n, m sub-steps of
    /// tau = dt / (2m) to n+1/2 (predictor) or 2m sub-steps to n+1 (corrector), each a
    /// predictor and a corrector of the bodies with contacts and the other force sources
    /// evaluated at the sub-step's state and this half-step's fluid wrench held fixed. m comes
    /// from the smallest contact or source limit of the previous step. Contact springs and the
    /// sources' states chain through the sub-steps; only the corrector's are kept.
    void subcycle(NodeContext& c, bool pred, double dt) {
        auto& bodies = sys_->bodies;
        // Where the block points were when the candidates were found (this half-step's start).
        ref_.resize(nslots_);
        travel_.assign(bodies.size(), 0.0);
        const auto off = c.read<Vec3d>(offset_);
        tbb::parallel_for(std::size_t(0), bodies.size(), [&](std::size_t bi) {
            const Body& b = bodies[bi];
            const Eigen::Matrix3d Q = b.q.toRotationMatrix();
            for (std::uint32_t s = b.slot_begin; s < b.slot_end; ++s)
                ref_[s] = b.R + Q * off[index_[s]];
        });
        if (dem_dt_ == 0) {
            dem_dt_ = initial_contact_dt(*sim_);
            for (const auto& w : sys_->wrench_sources)
                dem_dt_ = std::min(dem_dt_, cfl_ * w.initial_limit());
            log::info("blocks: DEM sub-cycle: blocks move in sub-steps of their contact and "
                      "bond limits (first {:.3g} s) inside each fluid step",
                      dem_dt_);
        }
        if (pred) {
            step0_.resize(bodies.size());
            for (std::size_t i = 0; i < bodies.size(); ++i)
                step0_[i] = {bodies[i].R, bodies[i].V, bodies[i].L, bodies[i].q};
            sub_steps_ = std::max(1L, static_cast<long>(std::ceil(0.5 * dt / dem_dt_ - 1e-9)));
            next_dem_dt_ = std::numeric_limits<double>::infinity();
        } else {
            for (std::size_t i = 0; i < bodies.size(); ++i) {
                Body& b = bodies[i];
                b.R = step0_[i].R;
                b.V = step0_[i].V;
                b.L = step0_[i].L;
                b.q = step0_[i].q;
                b.omega = angular_velocity(b.moments, b.q, b.L);
            }
        }
        const auto pos = c.read<Vec3d>(pos_);
        const auto normal = c.read<Vec3f>(normal_);
        const auto bid = c.read<std::int32_t>(block_id_);
        const auto own_id = c.read<ParticleId>(id_);
        saved_springs_ = ct_.springs;
        saved_nsprings_ = ct_.nsprings;
        std::vector<const SourceWrench*> sources;
        for (auto& w : sys_->wrench_sources) {
            w.begin(c);
            sources.push_back(&c.read(w.wrench));
        }
        // m sub-steps over the half-step's duration; a sub-step whose own limit is shorter (an
        // impact begins) re-divides what is left of it.
        const double duration = pred ? 0.5 * dt : dt;
        long left = pred ? sub_steps_ : 2 * sub_steps_;
        double tau = duration / double(left), done = 0;
        const double t0 = c.step().time;
        std::fill(wall_mean_.begin(), wall_mean_.end(), Vec3d::Zero());
        while (left > 0) {
            double limit = std::numeric_limits<double>::infinity();
            for (const bool corr : {false, true}) {
                refresh_candidates(off, pos, normal);
                const DtLimit lim = evaluate_contacts(corr ? 0.5 * tau : 0, tau, corr, own_id, bid);
                limit = std::min(limit, cfl_ * lim.dt);
                for (auto& w : sys_->wrench_sources)
                    limit = std::min(limit, cfl_ * w.substep(c, corr, t0 + done + tau));
                dem_wrench(corr ? tau / duration : 0.0, sources);
                advance_bodies(!corr, tau, t0 + done + (corr ? 0.5 * tau : 0.0));
            }
            next_dem_dt_ = std::min(next_dem_dt_, limit);
            done += tau;
            --left;
            if (left > 0 && limit < tau) {
                left = static_cast<long>(std::ceil((duration - done) / limit - 1e-9));
                tau = (duration - done) / double(left);
            }
            substeps_run_ += 1;
        }
        if (pred) {
            ct_.springs.swap(saved_springs_);
            ct_.nsprings.swap(saved_nsprings_);
        } else {
            if (std::isfinite(next_dem_dt_))
                dem_dt_ = next_dem_dt_;
            for (std::size_t bi = 0; bi < bodies.size(); ++bi)
                sys_->wrench[bi].F_wall = wall_mean_[bi];
        }
        // The candidates were found at the half-step's start within sqrt(3) dp: a pair stays
        // covered while neither point moved more than half of (sqrt(3) - 1) dp.
        const double moved = *std::max_element(travel_.begin(), travel_.end());
        if (moved > 0.5 * (std::sqrt(3.0) - 1) * dp_)
            throw Error("blocks: a block point moved " + std::to_string(moved / dp_) +
                        " dp within one step of the DEM sub-cycle, more than its contact "
                        "candidates cover (0.37 dp): lower [sph] cfl");
        for (auto& w : sys_->wrench_sources)
            w.end(c, !pred);
    }

    /// Contact geometry and relative velocity of every candidate at the bodies' current state
    /// (sub_arm_ per slot updated first).
    void refresh_candidates(std::span<const Vec3d> off, std::span<const Vec3d> pos,
                            std::span<const Vec3f> normal) {
        auto& bodies = sys_->bodies;
        for (std::size_t b = 0; b < bodies.size(); ++b)
            frames_[b] = bodies[b].turn().toRotationMatrix();
        tbb::parallel_for(std::size_t(0), bodies.size(), [&](std::size_t A) {
            const Body& a = bodies[A];
            const Eigen::Matrix3d Q = a.q.toRotationMatrix();
            for (std::uint32_t s = a.slot_begin; s < a.slot_end; ++s)
                sub_arm_[s] = Q * off[index_[s]];
        });
        tbb::parallel_for(std::size_t(0), bodies.size(), [&](std::size_t A) {
            const Body& a = bodies[A];
            for (std::uint32_t s = a.slot_begin; s < a.slot_end; ++s) {
                const Vec3d xk = a.R + sub_arm_[s];
                const Vec3d vk = a.V + a.omega.cross(sub_arm_[s]);
                travel_[A] = std::max(travel_[A], (xk - ref_[s]).norm());
                for (int q = 0; q < ct_.ncand[s]; ++q) {
                    Candidate& cd = ct_.cand[at(s, q)];
                    if (cd.body < 0) {
                        cd.g = wall_contact(xk - pos[cd.partner] + cd.shift,
                                            normal[cd.partner].cast<double>(), dp_);
                        cd.v = vk;
                    } else {
                        const Body& b = bodies[cd.body];
                        const Vec3d& arm_l = sub_arm_[cd.partner_slot];
                        cd.g = block_contact(xk - (b.R + arm_l) + cd.shift,
                                             frames_[std::min(int(A), cd.body)], dp_);
                        cd.v = vk - (b.V + b.omega.cross(arm_l));
                    }
                    cd.active = cd.engaged();
                }
            }
        });
    }

    /// b.F, b.T of a sub-step: the frozen fluid wrench, the contacts (at sub_arm_) and the
    /// sources, in slot and registration order.
    /// `share`: this sub-step's share of the half-step, weighting its wall contact force into
    /// the half-step's mean (F_wall, for forces.csv's wall row).
    void dem_wrench(double share, const std::vector<const SourceWrench*>& sources) {
        tbb::parallel_for(std::size_t(0), sys_->bodies.size(), [&](std::size_t bi) {
            const Body& b = sys_->bodies[bi];
            BodyWrench& out = sys_->wrench[bi];
            Vec3d F = out.F_fluid, T = out.T_fluid, Fw = Vec3d::Zero();
            for (std::uint32_t s = b.slot_begin; s < b.slot_end; ++s) {
                F += ct_.force[s];
                T += sub_arm_[s].cross(ct_.force[s]);
                Fw += ct_.wall[s];
            }
            wall_mean_[bi] += share * Fw;
            for (const SourceWrench* w : sources) {
                F += w->force[bi];
                T += w->torque[bi];
            }
            out.F = F;
            out.T = T;
        });
    }

    /// One predictor (half of h from the state at its start, saved as the _n values) or
    /// corrector (h from the _n values) of every body, with the wrench b.F, b.T (without
    /// gravity and loads) and the loads at t_rates.
    void advance_bodies(bool pred, double h, double t_rates) {
        load_force_.assign(sys_->bodies.size(), Vec3d::Zero());
        load_torque_.assign(sys_->bodies.size(), Vec3d::Zero());
        for (const auto& l : loads_) {
            const Body& b = sys_->bodies[l.body];
            const Vec3d f = l.at(t_rates);
            load_force_[l.body] += f;
            load_torque_[l.body] += (b.q * l.offset).cross(f);
        }
        for (std::size_t bi = 0; bi < sys_->bodies.size(); ++bi) {
            Body& b = sys_->bodies[bi];
            const Vec3d A = (sys_->wrench[bi].F + load_force_[bi]) / b.mass + gravity_;
            const Vec3d T = sys_->wrench[bi].T + load_torque_[bi];
            if (pred) {
                b.R_n = b.R;
                b.V_n = b.V;
                b.L_n = b.L;
                b.q_n = b.q;
                b.V = b.V_n + 0.5 * h * A;
                b.R = b.R_n + 0.5 * h * b.V_n;
                b.L = b.L_n + 0.5 * h * T;
                b.q = free_rotation(b.moments, b.q_n, b.L_n, 0.5 * h);
            } else {
                b.V = b.V_n + h * A;
                b.R = b.R_n + 0.5 * h * (b.V_n + b.V);
                const Vec3d Lh = b.L_n + 0.5 * h * T;
                b.q = free_rotation(b.moments, b.q_n, Lh, h);
                b.L = Lh + 0.5 * h * T;
                b.A = A;
            }
            b.omega = angular_velocity(b.moments, b.q, b.L);
        }
    }

    /// Wall and block particles within dp of the boxes of the given structures, in cells of dp.
    using Grid = std::unordered_map<std::uint64_t, std::vector<Index>>;
    using Cell = std::array<std::int64_t, 3>;
    Cell grid_cell(const Simulation& sim, const Vec3d& x) const {
        const Vec3d c = ((x - sim.domain().lo) / dp_).array().floor();
        return {std::int64_t(c[0]), std::int64_t(c[1]), std::int64_t(c[2])};
    }
    static std::uint64_t grid_key(const Cell& c) {
        // 21 bits per axis: domains up to 2 million dp long.
        auto u = [](std::int64_t v) { return std::uint64_t(v) & 0x1fffff; };
        return u(c[0]) | (u(c[1]) << 21) | (u(c[2]) << 42);
    }
    Grid solid_grid(const Simulation& sim, bool only_cut) const {
        const auto& st = sim.store();
        const auto kind = st.kinds();
        const auto pos = st.positions();
        Vec3d lo = Vec3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
        for (const auto& S : sys_->structures)
            if (!only_cut || S.cut_by_walls) {
                lo = lo.cwiseMin(S.lo - Vec3d::Constant(2 * dp_));
                hi = hi.cwiseMax(S.hi + Vec3d::Constant(2 * dp_));
            }
        Grid grid;
        for (Index i = 0; i < st.size(); ++i)
            if ((kind[i] == kWall || (kind[i] == kBlock && !only_cut)) &&
                (pos[i].array() >= lo.array()).all() && (pos[i].array() <= hi.array()).all())
                grid[grid_key(grid_cell(sim, pos[i]))].push_back(i);
        return grid;
    }
    /// Calls f(j) for the particles of the grid in the 27 cells around x.
    template <class F>
    void near(const Simulation& sim, const Grid& grid, const Vec3d& x, F f) const {
        const Cell c = grid_cell(sim, x);
        for (std::int64_t dz = -1; dz <= 1; ++dz)
            for (std::int64_t dy = -1; dy <= 1; ++dy)
                for (std::int64_t dx = -1; dx <= 1; ++dx) {
                    auto it = grid.find(grid_key({c[0] + dx, c[1] + dy, c[2] + dz}));
                    if (it != grid.end())
                        for (Index j : it->second)
                            f(j);
                }
    }

    void cut_by_walls(Simulation& sim) {
        bool any = false;
        for (const auto& S : sys_->structures)
            any |= S.cut_by_walls;
        if (!any)
            return;
        const Grid walls = solid_grid(sim, true);
        const auto& geometry = sim.shared<WallGeometry>("walls");
        auto& st = sim.store();
        const auto kind = st.kinds();
        const auto pos = st.positions();
        const auto bid = st.get<std::int32_t>(block_id_);
        const double lim2 = dp_ * dp_ * (1 - 1e-6);
        std::vector<char> drop(st.size(), 0);
        for (Index i = 0; i < st.size(); ++i)
            if (kind[i] == kBlock &&
                sys_->structures[sys_->bodies[bid[i]].structure].cut_by_walls) {
                // In wall material (below a terrain surface: farther from its particles than
                // dp when deeper than its layers) or closer than dp to a wall particle.
                drop[i] = geometry.contains(pos[i], 0.0);
                near(sim, walls, pos[i],
                     [&](Index j) { drop[i] |= (pos[i] - pos[j]).squaredNorm() < lim2; });
            }
        const std::size_t removed = sim.remove_particles([&](Index i) { return drop[i] != 0; });
        // Slots again consecutive per body, in the old order.
        const auto kind2 = st.kinds();
        auto slot = st.get<std::int32_t>(slot_);
        const auto bid2 = st.get<std::int32_t>(block_id_);
        std::vector<std::pair<std::int32_t, Index>> order;
        for (Index i = 0; i < st.size(); ++i)
            if (kind2[i] == kBlock)
                order.push_back({slot[i], i});
        std::sort(order.begin(), order.end());
        std::vector<std::uint32_t> count(sys_->bodies.size(), 0);
        for (std::size_t s = 0; s < order.size(); ++s) {
            slot[order[s].second] = static_cast<std::int32_t>(s);
            ++count[bid2[order[s].second]];
        }
        std::uint32_t next = 0;
        for (std::size_t b = 0; b < sys_->bodies.size(); ++b) {
            Body& body = sys_->bodies[b];
            if (count[b] == 0)
                throw Error(sim.config().file() + ": block " + std::to_string(b) + " (cell " +
                            std::to_string(body.cell[0]) + ", " + std::to_string(body.cell[1]) +
                            ", " + std::to_string(body.cell[2]) + ") of structure '" +
                            sys_->structures[body.structure].name +
                            "' lies entirely inside walls (cut_by_walls): change its split or box");
            body.slot_begin = next;
            next += count[b];
            body.slot_end = next;
        }
        log::info("blocks: cut {} block particles closer than dp to walls (cut_by_walls)", removed);
    }

    /// Per slot: is the particle on its block's surface (a lattice neighbour missing)? Only
    /// those can touch another body: the contact search skips the others.
    void find_surface(const ParticleStore& st) {
        const auto kind = st.kinds();
        const auto pos = st.positions();
        const auto slot = st.get<std::int32_t>(slot_);
        const auto bid = st.get<std::int32_t>(block_id_);
        std::vector<std::set<std::array<long, 3>>> lattice(sys_->bodies.size());
        auto cell = [&](Index i) {
            const Vec3d c = ((pos[i] - sys_->structures[sys_->bodies[bid[i]].structure].lo) / dp_)
                                .array()
                                .floor();
            return std::array<long, 3>{long(c[0]), long(c[1]), long(c[2])};
        };
        std::size_t n = 0;
        for (Index i = 0; i < st.size(); ++i)
            if (kind[i] == kBlock) {
                lattice[bid[i]].insert(cell(i));
                ++n;
            }
        surface_.assign(n, 0);
        for (Index i = 0; i < st.size(); ++i)
            if (kind[i] == kBlock) {
                const auto c = cell(i);
                const auto& mine = lattice[bid[i]];
                for (int a = 0; a < 3 && !surface_[slot[i]]; ++a)
                    for (long d : {-1L, 1L}) {
                        auto o = c;
                        o[a] += d;
                        surface_[slot[i]] |= !mine.count(o);
                    }
            }
        row_.assign(n, -1);
        nrows_ = 0;
        for (std::size_t s = 0; s < n; ++s)
            if (surface_[s])
                row_[s] = static_cast<std::int32_t>(nrows_++);
    }

    /// Block particles closer than dp to a wall particle or to a particle of another block at
    /// t = 0 mean overlapping geometry (the contact would explode): an error naming both.
    void check_overlaps(const Simulation& sim) const {
        const auto& st = sim.store();
        const auto kind = st.kinds();
        const auto pos = st.positions();
        const auto bid = st.get<std::int32_t>(block_id_);
        const Grid grid = solid_grid(sim, false);
        const double lim2 = dp_ * dp_ * (1 - 1e-6);
        for (Index i = 0; i < st.size(); ++i) {
            if (kind[i] != kBlock)
                continue;
            near(sim, grid, pos[i], [&](Index j) {
                if (j == i || (kind[j] == kBlock && bid[j] == bid[i]) ||
                    (pos[i] - pos[j]).squaredNorm() >= lim2)
                    return;
                const auto& S = sys_->structures[sys_->bodies[bid[i]].structure];
                const std::string other =
                    kind[j] == kWall
                        ? std::string("a wall")
                        : "structure '" + sys_->structures[sys_->bodies[bid[j]].structure].name +
                              "'";
                throw Error(S.line + ": structure '" + S.name + "' overlaps " + other +
                            " (particles closer than dp): move it clear" +
                            (kind[j] == kWall ? " or set cut_by_walls = true" : ""));
            });
        }
    }

    Simulation* sim_ = nullptr;
    double dp_ = 0, h_ = 0, cfl_ = 0.2, eta2_ = 0;
    Vec3d gravity_ = Vec3d::Zero();
    bool wall_force_ = false, viscous_ = false, viscous_walls_ = false, implicit_viscous_ = false;
    FieldId viscous_velocity_ = 0;
    SphParams sph_;
    WendlandC2 kernel_;
    SphConst sph_const_; ///< the pair constants of sph.forces (its pressure + viscosity terms)
    BlockSystem* sys_ = nullptr; ///< sim.shared<BlockSystem>("blocks")
    std::vector<LoadSpec> load_specs_;
    std::vector<Load> loads_;
    std::uint32_t nslots_ = 0;
    std::vector<Index> index_; ///< slot -> store index
    /// index_ as the resource its nodes declare: each takes it from its context on entry.
    Shared<std::vector<Index>> slots_{struct_res("blocks.slots"), index_};
    std::uint64_t generation_ = ~std::uint64_t(0);
    /// The contact tables (struct:blocks.contacts: blocks.contacts writes them, blocks.sum
    /// reads the forces, the sub-cycle in blocks.integrate writes them).
    struct Contacts {
        std::vector<Candidate> cand; ///< per surface slot a row of kMaxContacts (row_)
        std::vector<int> ncand;      ///< per slot, candidates in its row
        std::vector<Spring> springs; ///< tangential springs, rows as cand
        std::vector<int> nsprings;
        std::vector<Vec3d> force, wall; ///< per slot: contact force, its part from walls
        std::vector<DtLimit> slot_limit;
    };
    Contacts ct_;
    Shared<Contacts> contacts_{struct_res("blocks.contacts"), ct_};
    Shared<std::vector<Body>> bodies_;       ///< struct:blocks.bodies (sys_->bodies)
    Shared<std::vector<BodyWrench>> wrench_; ///< struct:blocks.wrench (sys_->wrench)
    std::vector<double> neff_;
    std::vector<Eigen::Matrix3d> frames_;
    std::vector<char> outside_;
    std::vector<Vec3d> load_force_, load_torque_;
    std::vector<char> surface_; ///< per slot: on its block's surface
    /// Per slot: its row of the contact tables (ct_.cand, ct_.springs), -1 inside a block.
    std::vector<std::int32_t> row_;
    std::uint32_t nrows_ = 0;
    /// Entry q of surface slot s's row in the contact tables.
    std::size_t at(std::uint32_t s, int q) const {
        return std::size_t(row_[s]) * kMaxContacts + std::size_t(q);
    }
    Shared<DtLimit> limit_;
    Vec3d walls_fluid_ = Vec3d::Zero(), wall_impulse_ = Vec3d::Zero();
    double peak_fluid_force_ = 0;
    /// What run.json reports of the structures (struct:blocks.metrics, written by
    /// blocks.integrate after each corrector, with peak_fluid_force_ and wall_impulse_).
    StructureMetrics metrics_;
    Shared<StructureMetrics> metrics_h_{struct_res("blocks.metrics"), metrics_};
    // DEM sub-cycle.
    struct State0 {
        Vec3d R, V, L;
        Quatd q;
    };
    bool subcycle_ = false;
    double dem_dt_ = 0, next_dem_dt_ = 0; ///< sub-step limit (s)
    long sub_steps_ = 1;                  ///< of the predictor; the corrector takes twice
    std::vector<State0> step0_;
    std::vector<Vec3d> sub_arm_;   ///< per slot, Q d_k at the sub-step's state
    std::vector<Vec3d> ref_;       ///< per slot, the point where the candidates were found
    std::vector<Vec3d> wall_mean_; ///< per body, the corrector's mean wall contact force
    std::uint64_t substeps_run_ = 0;
    std::vector<double> travel_; ///< per body, the largest travel from ref_ in the sub-cycle
    std::vector<Spring> saved_springs_;
    std::vector<int> saved_nsprings_;
    CsvWriter blocks_csv_, forces_csv_;
    FieldId velocity_ = 0, rho_ = 0, pressure_ = 0, pos_ = 0, kind_ = 0, id_ = 0, block_id_ = 0,
            slot_ = 0, offset_ = 0, arm_ = 0, fluid_force_ = 0, normal_ = 0, viscosity_ = 0;
};

} // namespace

void register_module_blocks(Registry& r) {
    r.add("blocks", [] { return std::make_unique<BlocksModule>(); });
}

} // namespace sabo
