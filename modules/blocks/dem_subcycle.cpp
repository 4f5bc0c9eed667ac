#include "blocks/dem_subcycle.hpp"
#include "blocks/contact_forces.hpp"

#include "core/log.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <limits>

namespace sabo::blocks {

double travel_since_search(const ContactTables& ct, const std::vector<Body>& bodies,
                           std::span<const Index> index, std::span<const Vec3d> offset) {
    double d2 = 0;
    for (const Body& b : bodies) {
        const Eigen::Matrix3d Q = b.q.toRotationMatrix();
        for (std::uint32_t s = b.slot_begin; s < b.slot_end; ++s)
            d2 = std::max(d2, (b.R + Q * offset[index[s]] - ct.found_at[s]).squaredNorm());
    }
    return std::sqrt(d2);
}

namespace {
/// The springs in use (each row's first count entries) from one table to another of the same
/// rows: the rest of a row is never read, and copying it moved the whole table (48 entries a
/// row) twice a half-step.
void copy_springs(const ContactTables& ct, const std::vector<Spring>& from,
                  const std::vector<int>& nfrom, std::vector<Spring>& to, std::vector<int>& nto) {
    to.resize(from.size());
    nto = nfrom;
    for (std::size_t s = 0; s < nfrom.size(); ++s)
        if (nfrom[s] > 0) {
            const std::size_t k = ct.at(std::uint32_t(s), 0);
            std::copy(from.begin() + std::ptrdiff_t(k), from.begin() + std::ptrdiff_t(k + nfrom[s]),
                      to.begin() + std::ptrdiff_t(k));
        }
}
} // namespace

bool search_due(const ContactTables& ct, std::uint64_t generation, const std::vector<Body>& bodies,
                std::span<const Index> index, std::span<const Vec3d> offset, double travel) {
    return travel == 0 || !ct.found || ct.found_generation != generation ||
           ct.found_at.size() != index.size() ||
           travel_since_search(ct, bodies, index, offset) > travel;
}

void found(ContactTables& ct, std::uint64_t generation, const std::vector<Body>& bodies,
           std::span<const Index> index, std::span<const Vec3d> offset) {
    ct.found_at.resize(index.size());
    for (const Body& b : bodies) {
        const Eigen::Matrix3d Q = b.q.toRotationMatrix();
        for (std::uint32_t s = b.slot_begin; s < b.slot_end; ++s)
            ct.found_at[s] = b.R + Q * offset[index[s]];
    }
    ct.found_generation = generation;
    ct.found = true;
}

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
    if (!ct.found || ct.found_at.size() != nslots)
        throw Error("blocks: the DEM sub-cycle ran before blocks.contacts found its candidates");
    travel_.assign(nslots, 0.0);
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
    copy_springs(ct, ct.springs, ct.nsprings, saved_springs_, saved_nsprings_);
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
        copy_springs(ct, saved_springs_, saved_nsprings_, ct.springs, ct.nsprings);
    } else {
        if (std::isfinite(next_dem_dt_))
            dem_dt_ = next_dem_dt_;
        for (std::size_t bi = 0; bi < bodies.size(); ++bi)
            t.wrench[bi].F_wall = wall_mean_[bi];
    }
    const double moved = *std::max_element(travel_.begin(), travel_.end());
    if (moved > kCovered * sys.dp)
        throw Error("blocks: a block point moved " + std::to_string(moved / sys.dp) +
                    " dp in the DEM sub-cycle since its contact candidates were found, more "
                    "than they cover (0.37 dp): lower [sph] cfl");
    for (auto& w : sys.wrench_sources)
        w.end(c, !pred);
}

void DemSubcycle::refresh_candidates(const Tables& t, double dp) {
    const auto& bodies = t.bodies;
    ContactTables& ct = t.ct;
    const auto nslots = static_cast<std::uint32_t>(t.index.size());
    rot_.resize(bodies.size());
    for (std::size_t b = 0; b < bodies.size(); ++b) {
        ct.frames[b] = bodies[b].turn().toRotationMatrix();
        rot_[b] = bodies[b].q.toRotationMatrix();
    }
    // One pass over the slots: a partner block point's arm is computed where it is needed, by
    // the same expression as its own slot's (the same bits).
    tbb::parallel_for(tbb::blocked_range<std::uint32_t>(0, nslots, 256), [&](const auto& r) {
        for (std::uint32_t s = r.begin(); s < r.end(); ++s) {
            const int A = t.bid[t.index[s]];
            const Body& a = bodies[A];
            const Vec3d arm = rot_[A] * t.offset[t.index[s]];
            sub_arm_[s] = arm;
            const Vec3d xk = a.R + arm;
            const Vec3d vk = a.V + a.omega.cross(arm);
            travel_[s] = std::max(travel_[s], (xk - ct.found_at[s]).norm());
            for (int q = 0; q < ct.ncand[s]; ++q) {
                Candidate& cd = ct.cand[ct.at(s, q)];
                if (cd.body < 0) {
                    cd.g = wall_contact(xk - t.pos[cd.partner] + cd.shift,
                                        t.normal[cd.partner].cast<double>(), dp);
                    cd.v = vk;
                } else {
                    const Body& b = bodies[cd.body];
                    const Vec3d arm_l = rot_[cd.body] * t.offset[t.index[cd.partner_slot]];
                    cd.g = block_contact(xk - (b.R + arm_l) + cd.shift,
                                         ct.frames[std::min(A, cd.body)], dp);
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
