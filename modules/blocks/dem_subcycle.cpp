#include "blocks/dem_subcycle.hpp"
#include "blocks/contact_forces.hpp"

#include "core/log.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <limits>

namespace sabo::blocks {

void DemSubcycle::initialize(const BlockSystem& sys, std::uint32_t nslots) {
    for (const auto& w : sys.wrench_sources)
        if (!w.substep || !w.begin || !w.end || !w.initial_limit)
            throw Error("blocks: [blocks] subcycle = true, but the force source '" +
                        w.wrench.resource() + "' cannot be evaluated in sub-steps");
    sub_arm_.assign(nslots, Vec3d::Zero());
    wall_mean_.assign(sys.bodies.size(), Vec3d::Zero());
    dem_dt_ = 0; // set at the first sub-cycle, once every source is initialised
}

void DemSubcycle::save(StateWriter& w, const ContactTables& ct) const {
    ct.put_packed(w, "saved_springs", saved_springs_, saved_nsprings_);
    carried(StateSave{w}, *this);
}

void DemSubcycle::load(const StateReader& r, const ContactTables& ct) {
    ct.get_packed(r, "saved_springs", saved_springs_, saved_nsprings_);
    carried(StateLoad{r}, *this);
}

void DemSubcycle::run(NodeContext& c, const BlockSystem& sys, BodyIntegrator& motion,
                      const Tables& t, double cfl, bool pred, double dt) {
    auto& bodies = t.bodies;
    ContactTables& ct = t.ct;
    const auto nslots = static_cast<std::uint32_t>(t.index.size());
    // Where the block points were when the candidates were found (this half-step's start).
    ref_.resize(nslots);
    travel_.assign(bodies.size(), 0.0);
    tbb::parallel_for(std::size_t(0), bodies.size(), [&](std::size_t bi) {
        const Body& b = bodies[bi];
        const Eigen::Matrix3d Q = b.q.toRotationMatrix();
        for (std::uint32_t s = b.slot_begin; s < b.slot_end; ++s)
            ref_[s] = b.R + Q * t.offset[t.index[s]];
    });
    if (dem_dt_ == 0) {
        dem_dt_ = initial_contact_dt(sys, bodies, motion.gravity);
        for (const auto& w : sys.wrench_sources)
            dem_dt_ = std::min(dem_dt_, cfl * w.initial_limit());
        log::info("blocks: DEM sub-cycle: blocks move in sub-steps of their contact and bond "
                  "limits (first {:.3g} s) inside each fluid step",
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
    saved_springs_ = ct.springs;
    saved_nsprings_ = ct.nsprings;
    std::vector<const SourceWrench*> sources;
    for (auto& w : sys.wrench_sources) {
        w.begin(c);
        sources.push_back(&c.read(w.wrench));
    }
    const ContactPass pass{sys, bodies, ct, t.index, t.id, t.bid, cfl};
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
            refresh_candidates(t, sys.dp);
            const DtLimit lim = evaluate_contacts(pass, corr ? 0.5 * tau : 0, tau, corr);
            limit = std::min(limit, cfl * lim.dt);
            for (auto& w : sys.wrench_sources)
                limit = std::min(limit, cfl * w.substep(c, corr, t0 + done + tau));
            wrench(t, corr ? tau / duration : 0.0, sources);
            motion.advance(bodies, t.wrench, !corr, tau, t0 + done + (corr ? 0.5 * tau : 0.0));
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
        ct.springs.swap(saved_springs_);
        ct.nsprings.swap(saved_nsprings_);
    } else {
        if (std::isfinite(next_dem_dt_))
            dem_dt_ = next_dem_dt_;
        for (std::size_t bi = 0; bi < bodies.size(); ++bi)
            t.wrench[bi].F_wall = wall_mean_[bi];
    }
    // The candidates were found at the half-step's start within sqrt(3) dp: a pair stays
    // covered while neither point moved more than half of (sqrt(3) - 1) dp.
    const double moved = *std::max_element(travel_.begin(), travel_.end());
    if (moved > 0.5 * (std::sqrt(3.0) - 1) * sys.dp)
        throw Error("blocks: a block point moved " + std::to_string(moved / sys.dp) +
                    " dp within one step of the DEM sub-cycle, more than its contact "
                    "candidates cover (0.37 dp): lower [sph] cfl");
    for (auto& w : sys.wrench_sources)
        w.end(c, !pred);
}

void DemSubcycle::refresh_candidates(const Tables& t, double dp) {
    const auto& bodies = t.bodies;
    ContactTables& ct = t.ct;
    for (std::size_t b = 0; b < bodies.size(); ++b)
        ct.frames[b] = bodies[b].turn().toRotationMatrix();
    tbb::parallel_for(std::size_t(0), bodies.size(), [&](std::size_t A) {
        const Body& a = bodies[A];
        const Eigen::Matrix3d Q = a.q.toRotationMatrix();
        for (std::uint32_t s = a.slot_begin; s < a.slot_end; ++s)
            sub_arm_[s] = Q * t.offset[t.index[s]];
    });
    tbb::parallel_for(std::size_t(0), bodies.size(), [&](std::size_t A) {
        const Body& a = bodies[A];
        for (std::uint32_t s = a.slot_begin; s < a.slot_end; ++s) {
            const Vec3d xk = a.R + sub_arm_[s];
            const Vec3d vk = a.V + a.omega.cross(sub_arm_[s]);
            travel_[A] = std::max(travel_[A], (xk - ref_[s]).norm());
            for (int q = 0; q < ct.ncand[s]; ++q) {
                Candidate& cd = ct.cand[ct.at(s, q)];
                if (cd.body < 0) {
                    cd.g = wall_contact(xk - t.pos[cd.partner] + cd.shift,
                                        t.normal[cd.partner].cast<double>(), dp);
                    cd.v = vk;
                } else {
                    const Body& b = bodies[cd.body];
                    const Vec3d& arm_l = sub_arm_[cd.partner_slot];
                    cd.g = block_contact(xk - (b.R + arm_l) + cd.shift,
                                         ct.frames[std::min(int(A), cd.body)], dp);
                    cd.v = vk - (b.V + b.omega.cross(arm_l));
                }
                cd.active = cd.engaged();
            }
        }
    });
}

void DemSubcycle::wrench(const Tables& t, double share,
                         const std::vector<const SourceWrench*>& sources) {
    const ContactTables& ct = t.ct;
    tbb::parallel_for(std::size_t(0), t.bodies.size(), [&](std::size_t bi) {
        const Body& b = t.bodies[bi];
        BodyWrench& out = t.wrench[bi];
        Vec3d F = out.F_fluid, T = out.T_fluid, Fw = Vec3d::Zero();
        for (std::uint32_t s = b.slot_begin; s < b.slot_end; ++s) {
            F += ct.force[s];
            T += sub_arm_[s].cross(ct.force[s]);
            Fw += ct.wall[s];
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

} // namespace sabo::blocks
