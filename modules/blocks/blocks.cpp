// The blocks module (PHYSICS.md §4): rigid DEM blocks made of particles on the dp lattice, the
// fluid force on them, contacts between blocks and against walls, per-block sums and the rigid
// integration inside the symplectic predictor/corrector. This file only wires the parts into
// nodes and module hooks:
//   blocks_setup.*   the case's structures and loads, the block particles, the geometry checks
//   blocks_kernels   the fluid and contact pair kernels
//   contact_table    the contact tables (candidates, springs, forces per slot)
//   contact_forces.* the contact forces of the candidates, the contact time limit
//   body_motion.*    the wrench per body, loads, Newton-Euler, the particles' rigid motion
//   dem_subcycle.*   the DEM sub-cycle inside a fluid half-step
//   blocks_output.*  blocks.csv, forces.csv, run.json
//
// Nodes (each a separate node of the step graph):
//   blocks.slots      (stage 0) slot -> store index of the block particles, after a re-sort.
//   blocks.fluid      (stage 30) fluid force on every block particle (and, with
//                     [blocks] wall_force, on every wall particle): pressure + artificial
//                     viscosity (+ the HBP viscous term), computed from the solid's side as the
//                     exact negative of what sph.forces / hbp.forces give the fluid particle.
//   blocks.fluid_viscous (stage 34, implicit viscosity) its viscous part with the solved
//                     velocity.
//   blocks.contacts   (stage 30) Hertz contacts with tangential springs (contact.hpp), the
//                     contact time-step limit.
//   blocks.sum        (stage 40) force and torque per block, summed over its particles in slot
//                     order (fixed, so the sums do not depend on the thread count; a particle's
//                     own force sums its neighbours in cell order, which re-sorting changes).
//   blocks.integrate  (stage 50) Newton-Euler in the predictor/corrector (rigid.hpp), then the
//                     exact rigid motion of the block particles.
#include "blocks/block_system.hpp"
#include "blocks/blocks_kernels.hpp"
#include "blocks/blocks_output.hpp"
#include "blocks/blocks_setup.hpp"
#include "blocks/body_motion.hpp"
#include "blocks/contact_forces.hpp"
#include "blocks/dem_subcycle.hpp"
#include "blocks/structure_metrics.hpp"
#include "sph/fields.hpp"

#include "core/log.hpp"
#include "module/registry.hpp"
#include "neighbor/pair_loop.hpp"
#include "runtime/simulation.hpp"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

namespace sabo {
namespace {

using namespace blocks;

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
        for (int a = 0; a < 3; ++a)
            motion_.gravity[a] = sim.param(std::string("gravity_") + "xyz"[a]);
        sys_ = &sim.shared<BlockSystem>("blocks");
        bodies_ = Shared<std::vector<Body>>(struct_res("blocks.bodies"), sys_->bodies);
        wrench_ = Shared<std::vector<BodyWrench>>(struct_res("blocks.wrench"), sys_->wrench);
        sys_->dp = dp_;
        Section b = root.table("blocks");
        wall_force_ = b.boolean("wall_force", false);
        // DEM sub-cycle (PHYSICS.md §6 [choice]): the blocks move in sub-steps of their own
        // contact and bond time limit inside each fluid step, the fluid's force on them frozen.
        subcycle_ = sys_->subcycle = b.boolean("subcycle", false);
        // With it, the contact candidates are searched again once a block point has travelled
        // this far (in dp) from where they were found (dem_subcycle.hpp); 0: every half-step.
        search_travel_ =
            dp_ * b.number("search_travel",
                           Range::ge(0).le(kSearchTravelMax).because(
                               "dp; past it a pair about to touch may be no candidate"),
                           kSearchTravel);
        int k = 0;
        for (auto& t : root.tables("structure")) {
            sys_->structures.push_back(read_structure(sim, t, k, *sys_));
            if (auto l = read_structure_load(t, k))
                load_specs_.push_back(*l);
            ++k;
        }
        if (sys_->structures.empty())
            log::warn("blocks: no [[structure]] in the case");
        for (auto& t : root.tables("load"))
            load_specs_.push_back(read_load(t, *sys_));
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
        sph_.h = sim.param("h");
        sph_.rho0 = sim.param("rho0");
        sph_.c0 = sim.param("c0");
        sph_.mass = sim.param("mass");
        sph_.alpha_h = sim.param("alpha_h");
        sph_.beta_h = sim.param("beta_h");
        limit_ = sim.add_dt_limit("contact");
        // Contacts need neighbours up to sqrt(3) dp (a cell's corner); the kernel's 2h covers
        // that for coefh >= 1, a smaller coefh asks for it.
        sim.require_radius(std::sqrt(3.0) * dp_ * (1 + 1e-9));
    }

    void declare(Declarations& d) override;

    void check_geometry(Simulation& sim) override { blocks::check_geometry(sim, *sys_); }

    void create_particles(Simulation& sim) override {
        blocks::create_particles(sim, *sys_, setup_fields());
    }

    /// Structures with cut_by_walls lose their particles closer than dp to a wall particle
    /// (keyed into terrain or walls); any other overlap with walls or other structures is an
    /// error. Fluid particles where the blocks are (closer than dp/2 to a block's box) are
    /// removed.
    void resolve_overlaps(Simulation& sim) override {
        cut_by_walls(sim, *sys_, setup_fields());
        find_surface(sim.store(), *sys_, setup_fields(), ct_);
        check_overlaps(sim, *sys_, setup_fields());
        if (const std::size_t removed = remove_fluid_inside(sim, *sys_))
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
        set_up_bodies(*sys_, index_, st.positions(), st.get<Vec3d>(offset_), st.get<Vec3d>(arm_),
                      st.get<Vec3f>(velocity_));
        motion_.loads = resolve_loads(load_specs_, *sys_);
        std::size_t fluid = 0;
        for (std::size_t i = 0; i < st.size(); ++i)
            fluid += kind[i] == kFluid;
        metrics_.initialize(*sys_, fluid);
        // Contacts are searched from surface particles only (ContactKernel::active): the
        // tables hold rows for those alone.
        ct_.allocate(nslots_, sys_->bodies.size());
        cfl_ = sim.has_param("cfl") ? sim.param("cfl") : 0.2;
        if (subcycle_)
            dem_.initialize(*sys_, nslots_);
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

    double initial_dt(const Simulation&) const override {
        return subcycle_ ? travel_dt(*sys_, sys_->bodies, motion_.gravity, kTravel, cfl_) * cfl_
                         : initial_contact_dt(*sys_, sys_->bodies, motion_.gravity);
    }

    void sample(Simulation& sim) override {
        output_.sample(sim, *sys_,
                       wall_force_ ? std::optional(WallForce{wall_total(), wall_impulse_})
                                   : std::nullopt);
    }

    void report(const Simulation& sim, toml::table& m) override {
        blocks::report(sim, *sys_, metrics_, peak_fluid_force_,
                       subcycle_ ? std::optional(DemCounts{dem_.substeps_run(), searches_})
                                 : std::nullopt,
                       m);
    }

    /// What the module carries between steps (checkpoints). Contact candidates and springs
    /// persist from step to step, the sub-cycle's saved copies and travel bookkeeping from
    /// half-step to half-step; the rest is here because a later node may read it before it
    /// rewrites it.
    template <class IO, class Self> static void carried(IO io, Self& m) {
        io("contact_force", m.ct_.force);
        io("wall_contact", m.ct_.wall);
        io("slot_limit", m.ct_.slot_limit);
        io("neff", m.ct_.neff);
        io("frames", m.ct_.frames);
        io("load_force", m.motion_.load_force);
        io("load_torque", m.motion_.load_torque);
        io("walls_fluid", m.walls_fluid_);
        io("wall_impulse", m.wall_impulse_);
        io("peak_fluid_force", m.peak_fluid_force_);
    }

    void save_state(const Simulation& sim, StateWriter& w) const override {
        // The candidates go on with the resumed run if they are those of the store's order.
        w.put("found", std::uint8_t(ct_.found && ct_.found_generation == sim.store().generation()));
        w.put("found_at", ct_.found_at);
        w.put("contact_searches", searches_);
        w.put("bodies", sys_->bodies);
        w.put("wrench", sys_->wrench);
        ct_.put_packed(w, "candidates", ct_.cand, ct_.ncand);
        ct_.put_packed(w, "springs", ct_.springs, ct_.nsprings);
        dem_.save(w, ct_);
        carried(StateSave{w}, *this);
        metrics_.save(w);
    }

    void load_state(Simulation& sim, const StateReader& r) override {
        // A checkpoint without them (an earlier build's) has the candidates searched again.
        std::uint8_t found = 0;
        if (r.has("found")) {
            r.get("found", found);
            r.get("found_at", ct_.found_at);
            r.get("contact_searches", searches_);
        }
        ct_.found = found != 0;
        ct_.found_generation = sim.store().generation();
        std::vector<Body> bodies;
        r.get("bodies", bodies);
        r.expect_size("bodies", bodies, sys_->bodies.size());
        sys_->bodies = std::move(bodies);
        std::vector<BodyWrench> wrench;
        r.get("wrench", wrench);
        r.expect_size("wrench", wrench, sys_->bodies.size());
        sys_->wrench = std::move(wrench);
        ct_.get_packed(r, "candidates", ct_.cand, ct_.ncand);
        ct_.get_packed(r, "springs", ct_.springs, ct_.nsprings);
        dem_.load(r, ct_);
        carried(StateLoad{r}, *this);
        metrics_.load(r);
    }

private:
    SetupFields setup_fields() const { return {block_id_, slot_}; }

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

    /// The block particles (blocks.slots), as the node reads them.
    std::span<const Index> block_particles(NodeContext& c) const {
        return std::span<const Index>(c.read(slots_).data(), nslots_);
    }

    // --- node bodies ----------------------------------------------------------------------------
    void fluid(NodeContext& c) {
        if (nslots_ == 0 && !wall_force_)
            return;
        const FluidKernel k{{fluid_, c.read<std::uint8_t>(kind_), block_particles(c)},
                            c.read<Vec3f>(velocity_),
                            c.read<float>(rho_),
                            c.read<float>(pressure_),
                            viscous_ && !implicit_viscous_ ? c.read<float>(viscosity_)
                                                           : std::span<const float>{},
                            c.write<Vec3f>(fluid_force_)};
        gather_pairs(c.read(sim_->cell_list()), k);
    }

    void fluid_viscous(NodeContext& c) {
        if (nslots_ == 0 && !wall_force_)
            return;
        const FluidViscousKernel k{{fluid_, c.read<std::uint8_t>(kind_), block_particles(c)},
                                   c.read<Vec3f>(velocity_),
                                   c.read<Vec3f>(viscous_velocity_),
                                   c.read<float>(rho_),
                                   c.read<float>(viscosity_),
                                   c.write<Vec3f>(fluid_force_)};
        gather_pairs(c.read(sim_->cell_list()), k);
    }

    void contacts(NodeContext& c) {
        if (nslots_ == 0)
            return;
        const std::vector<Body>& bodies = c.read(bodies_);
        ContactTables& ct = c.write(contacts_);
        const bool corr = c.phase() == Phase::corrector;
        const double dt = c.step().dt;
        const auto bid = c.read<std::int32_t>(block_id_);
        const auto id = c.read<ParticleId>(id_);
        const auto slots = block_particles(c);
        const auto off = c.read<Vec3d>(offset_);
        auto search = [&](ContactTables& into) {
            into.frames.resize(bodies.size());
            for (std::size_t b = 0; b < bodies.size(); ++b)
                into.frames[b] = bodies[b].turn().toRotationMatrix();
            const ContactKernel k{bodies,
                                  into,
                                  c.read<std::uint8_t>(kind_),
                                  id,
                                  bid,
                                  c.read<std::int32_t>(slot_),
                                  c.read<Vec3d>(arm_),
                                  c.read<Vec3f>(normal_),
                                  c.read<Vec3d>(pos_),
                                  dp_,
                                  subcycle_,
                                  slots};
            gather(c.read(sim_->cell_list()), c.read<Vec3d>(pos_), k);
        };
        if (subcycle_) {
            // The forces come in blocks.integrate's sub-steps; here the candidates (kept while
            // they cover the pairs in reach) and the travel limit.
            c.write(limit_) = DtLimit{travel_dt(*sys_, bodies, motion_.gravity, kTravel, cfl_), 0};
            if (search_due(ct, c.generation(), bodies, slots, off, search_travel_)) {
                search(ct);
                found(ct, c.generation(), bodies, slots, off);
                ++searches_;
            } else {
#ifdef SABO_CHECKED
                // The checked build searches anyway: every pair a search finds closer than the
                // search's reach less twice the largest travel since must be a kept candidate.
                ContactTables fresh = ct;
                search(fresh);
                check_kept(ct, fresh, bodies, slots, bid, c.read<Vec3d>(arm_), c.read<Vec3d>(pos_),
                           id, kReach * dp_ - 2 * travel_since_search(ct, bodies, slots, off));
#endif
            }
            return;
        }
        search(ct);
        const ContactPass pass{*sys_, bodies, ct, slots, id, bid, cfl_};
        c.write(limit_) = evaluate_contacts(pass, corr ? 0.5 * dt : 0, dt, corr);
    }

    void sum(NodeContext& c) {
        const auto ff = c.read<Vec3f>(fluid_force_);
        std::vector<const SourceWrench*> sources;
        for (const auto& w : sys_->wrench_sources)
            sources.push_back(&c.read(w.wrench));
        sum_wrench(c.read(bodies_), c.write(wrench_), c.read(slots_), ff, c.read<Vec3d>(arm_),
                   c.read(contacts_), sources, !subcycle_);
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

    void integrate(NodeContext& c) {
        if (nslots_ == 0)
            return;
        std::vector<Body>& bodies = c.write(bodies_);
        const auto slots = block_particles(c);
        StructureMetrics& metrics = c.write(metrics_h_);
        const bool pred = c.phase() == Phase::predictor;
        const double dt = c.step().dt;
        // External loads at the time of the rates: t_n in the predictor, t_n+1/2 in the corrector.
        const double t_rates = c.step().time + (pred ? 0.0 : 0.5 * dt);
        const auto off = c.read<Vec3d>(offset_);
        if (subcycle_) {
            const DemSubcycle::Tables t{bodies,
                                        c.write(wrench_),
                                        c.write(contacts_),
                                        slots,
                                        off,
                                        c.read<Vec3d>(pos_),
                                        c.read<Vec3f>(normal_),
                                        c.read<std::int32_t>(block_id_),
                                        c.read<ParticleId>(id_)};
            dem_.run(c, *sys_, motion_, t, cfl_, pred, dt);
        } else {
            motion_.advance(bodies, c.read(wrench_), pred, dt, t_rates);
        }
        if (!pred) {
            update_maxima(bodies);
            const std::vector<BodyWrench>& wrench = c.read(wrench_);
            Vec3d total = Vec3d::Zero();
            for (const auto& w : wrench)
                total += w.F_fluid;
            peak_fluid_force_ = std::max(peak_fluid_force_, total.norm());
            metrics.update(*sys_, t_rates);
            if (wall_force_) {
                // Impulse of the walls on fluid and blocks: the corrector's rates advance the
                // step (symplectic), so dt times this half-step's forces.
                wall_impulse_ += dt * wall_total();
            }
        }
        place_particles(*sys_, bodies, slots, off, c.write<Vec3d>(pos_), c.write<Vec3f>(velocity_),
                        c.write<Vec3d>(arm_), sim_->domain(), c.step().time);
    }

#ifdef SABO_CHECKED
    /// Every kept candidate (of the last search) names its partner by the store's current
    /// order, and every candidate of `fresh` (a search now) closer than `covered` (m) is among
    /// them; otherwise the run stops naming the pair.
    static void check_kept(const ContactTables& kept, const ContactTables& fresh,
                           const std::vector<Body>& bodies, std::span<const Index> slots,
                           std::span<const std::int32_t> bid, std::span<const Vec3d> arm,
                           std::span<const Vec3d> pos, std::span<const ParticleId> id,
                           double covered) {
        for (std::uint32_t s = 0; s < slots.size(); ++s)
            for (int q = 0; q < kept.ncand[s]; ++q) {
                // A kept candidate still names its partner by the store's current order.
                const Candidate& c = kept.cand[kept.at(s, q)];
                if (id[c.partner] != c.partner_id ||
                    (c.body >= 0 && slots[c.partner_slot] != c.partner))
                    throw Error("blocks: a kept contact candidate of particle " +
                                std::to_string(id[slots[s]]) + " names its partner " +
                                std::to_string(c.partner_id) + " by index " +
                                std::to_string(c.partner) + ", which is now particle " +
                                std::to_string(id[c.partner]));
            }
        for (std::uint32_t s = 0; s < slots.size(); ++s)
            for (int q = 0; q < fresh.ncand[s]; ++q) {
                const Candidate& f = fresh.cand[fresh.at(s, q)];
                // The separation as the search formed it (with the image it found).
                const Index k = slots[s];
                const Vec3d xk = bodies[std::size_t(bid[k])].R + arm[k];
                const Vec3d xl = f.body < 0 ? pos[f.partner]
                                            : Vec3d(bodies[std::size_t(f.body)].R + arm[f.partner]);
                if (!((xk - xl + f.shift).norm() < covered * (1 - 1e-9)))
                    continue;
                bool in = false;
                for (int r = 0; r < kept.ncand[s] && !in; ++r)
                    in = kept.cand[kept.at(s, r)].partner_id == f.partner_id;
                if (!in)
                    throw Error("blocks: the contact candidates kept since their search miss the "
                                "pair of particles " +
                                std::to_string(id[k]) + " and " + std::to_string(f.partner_id) +
                                ", " + std::to_string((xk - xl + f.shift).norm()) +
                                " m apart, which they cover");
            }
    }
#endif

    /// Force of the walls on fluid and blocks in the latest half-step (with wall_force).
    Vec3d wall_total() const {
        Vec3d f = -walls_fluid_;
        for (const auto& w : sys_->wrench)
            f += w.F_wall;
        return f;
    }

    Simulation* sim_ = nullptr;
    double dp_ = 0, cfl_ = 0.2, eta2_ = 0;
    bool wall_force_ = false, viscous_ = false, viscous_walls_ = false, implicit_viscous_ = false;
    bool subcycle_ = false;
    double search_travel_ = 0; ///< m ([blocks] search_travel dp)
    SphParams sph_;
    FluidSetup fluid_; ///< what the fluid kernels need (set in declare(), with hbp's parameters)
    BlockSystem* sys_ = nullptr; ///< sim.shared<BlockSystem>("blocks")
    std::vector<LoadSpec> load_specs_;
    BodyIntegrator motion_;
    std::uint32_t nslots_ = 0;
    std::vector<Index> index_; ///< slot -> store index
    /// index_ as the resource its nodes declare: each takes it from its context on entry.
    Shared<std::vector<Index>> slots_{struct_res("blocks.slots"), index_};
    std::uint64_t generation_ = ~std::uint64_t(0);
    /// The contact tables (struct:blocks.contacts: blocks.contacts writes them, blocks.sum
    /// reads the forces, the sub-cycle in blocks.integrate writes them).
    ContactTables ct_;
    Shared<ContactTables> contacts_{struct_res("blocks.contacts"), ct_};
    Shared<std::vector<Body>> bodies_;       ///< struct:blocks.bodies (sys_->bodies)
    Shared<std::vector<BodyWrench>> wrench_; ///< struct:blocks.wrench (sys_->wrench)
    Shared<DtLimit> limit_;
    Vec3d walls_fluid_ = Vec3d::Zero(), wall_impulse_ = Vec3d::Zero();
    double peak_fluid_force_ = 0;
    std::uint64_t searches_ = 0; ///< contact candidate searches (blocks.contacts' gathers)
    /// What run.json reports of the structures (struct:blocks.metrics, written by
    /// blocks.integrate after each corrector, with peak_fluid_force_ and wall_impulse_).
    StructureMetrics metrics_;
    Shared<StructureMetrics> metrics_h_{struct_res("blocks.metrics"), metrics_};
    DemSubcycle dem_;
    BlocksOutput output_;
    FieldId velocity_ = 0, rho_ = 0, pressure_ = 0, pos_ = 0, kind_ = 0, id_ = 0, block_id_ = 0,
            slot_ = 0, offset_ = 0, arm_ = 0, fluid_force_ = 0, normal_ = 0, viscosity_ = 0,
            viscous_velocity_ = 0;
};

void BlocksModule::declare(Declarations& d) {
    // After every module's configure (whatever their order in case.modules): is there an
    // HBP fluid whose viscous force on blocks needs its reaction?
    viscous_ = sim_ && sim_->has_param("hbp.eta2");
    if (viscous_) {
        eta2_ = sim_->param("hbp.eta2");
        viscous_walls_ = sim_->param("hbp.noslip_walls") != 0;
        implicit_viscous_ = sim_->param("hbp.implicit") != 0;
    }
    fluid_ = FluidSetup(sph_, eta2_, viscous_walls_, wall_force_);
    velocity_ = sph_fields::velocity(d);
    rho_ = sph_fields::rho(d);
    pressure_ = sph_fields::pressure(d);
    pos_ = d.store().position_field();
    kind_ = d.store().kind_field();
    id_ = d.store().id_field();
    block_id_ = d.field(
        "block_id",
        {.type = FieldType::i32, .kinds = kind_bit(Kind::block), .state = true, .output = true});
    slot_ = d.field("block_slot",
                    {.type = FieldType::i32, .kinds = kind_bit(Kind::block), .state = true});
    offset_ = d.field("block_offset",
                      {.type = FieldType::vec3d, .kinds = kind_bit(Kind::block), .state = true});
    arm_ = d.field("block_arm",
                   {.type = FieldType::vec3d, .kinds = kind_bit(Kind::block), .state = true});
    fluid_force_ =
        d.field("fluid_force", {.type = FieldType::vec3f,
                                .kinds = kind_bit(Kind::block) | kind_bit(Kind::boundary),
                                .sortable = false});
    normal_ = d.field("wall_normal",
                      {.type = FieldType::vec3f, .kinds = kind_bit(Kind::boundary), .state = true});
    if (viscous_)
        viscosity_ = d.field(
            "viscosity", {.type = FieldType::f32, .kinds = kind_bit(Kind::fluid), .output = true});

    // The block particles, by slot (blocks.slots): renewed after a re-sort, before any node
    // that visits the block particles through it.
    d.node("slots", stage::kNeighbors)
        .reads(field_res("kind"))
        .reads(field_res("block_slot"))
        .writes(struct_res("blocks.slots"))
        .body = [this](NodeContext& c) {
        if (c.generation() != generation_)
            rebuild_slots(c.write(slots_), c.read<std::uint8_t>(kind_), c.read<std::int32_t>(slot_),
                          c.generation());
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
        viscous_velocity_ =
            d.field("viscous_velocity",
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
        .reads(field_res("block_offset"))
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

} // namespace

void register_module_blocks(Registry& r) {
    r.add("blocks", [] { return std::make_unique<BlocksModule>(); });
}

} // namespace sabo
