#include "blocks/contact_forces.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>

namespace sabo::blocks {

DtLimit evaluate_contacts(const ContactPass& p, double h_force, double h_keep, bool keep_springs) {
    const BlockSystem& sys = p.sys;
    const std::vector<Body>& bodies = p.bodies;
    ContactTables& ct = p.ct;
    const auto nslots = static_cast<std::uint32_t>(ct.force.size());

    // Touching weight per pair of bodies (and body-wall): each contact gets the pair's
    // reduced mass divided by it, so a face of many contacts restitutes like one contact.
    const std::size_t nb = bodies.size();
    std::fill(ct.neff.begin(), ct.neff.end(), 0.0);
    tbb::parallel_for(std::size_t(0), nb, [&](std::size_t A) {
        const Body& a = bodies[A];
        for (std::uint32_t s = a.slot_begin; s < a.slot_end; ++s)
            for (int q = 0; q < ct.ncand[s]; ++q) {
                const Candidate& cd = ct.cand[ct.at(s, q)];
                // Row A owns pairs with B > A and walls: written by this task only.
                if (cd.active && cd.g.touching() && (cd.body < 0 || cd.body > int(A)))
                    ct.neff[ContactTables::pair(nb, int(A), cd.body)] += cd.g.w;
            }
    });

    const double inv_cfl = 1.0 / p.cfl;
    const std::size_t ns = sys.structures.size();
    tbb::parallel_for(tbb::blocked_range<std::uint32_t>(0, nslots, 256), [&](const auto& r) {
        for (std::uint32_t s = r.begin(); s < r.end(); ++s) {
            const Index i = p.index[s];
            const int A = p.bid[i];
            const Body& a = bodies[A];
            Vec3d f = Vec3d::Zero(), fw = Vec3d::Zero();
            DtLimit lim;
            Spring* keep = ct.row[s] >= 0 ? &ct.springs[ct.at(s, 0)] : nullptr; // interior: none
            Spring old[kMaxContacts];
            const int nold = ct.nsprings[s];
            std::copy(keep, keep + nold, old);
            int nkeep = 0;
            for (int q = 0; q < ct.ncand[s]; ++q) {
                const Candidate& cd = ct.cand[ct.at(s, q)];
                if (!cd.active)
                    continue;
                const ContactLaw& law = cd.body < 0
                                            ? sys.wall_laws[a.structure]
                                            : sys.laws[std::size_t(a.structure) * ns +
                                                       std::size_t(bodies[cd.body].structure)];
                double mstar = a.mass;
                if (cd.body >= 0) {
                    const double mb = bodies[cd.body].mass;
                    mstar = a.mass * mb / (a.mass + mb);
                }
                const double vn = cd.v.dot(cd.g.n);
                if (!cd.g.touching()) {
                    // Closing in: limit dt by the impact it is about to make, as if a whole
                    // face met at once (the smallest share of the mass a contact can get), so
                    // the step resolves the impact from its start.
                    const double faces =
                        std::max(a.face, cd.body >= 0 ? bodies[cd.body].face : 0.0);
                    take(lim, hertz_time_key(mstar / faces, law.kn, vn), p.id[i]);
                    continue;
                }
                // The touching weight of the pair of bodies, as counted from the lower id's
                // side; at least this contact's own (a pair across a periodic boundary could
                // be seen touching from one side only).
                mstar /= std::max(ct.neff[ContactTables::pair(nb, A, cd.body)], cd.g.w);
                Vec3d xi = Vec3d::Zero();
                for (int o = 0; o < nold; ++o)
                    if (old[o].partner_id == cd.partner_id) {
                        xi = tangent_spring(old[o].xi, cd.g.n);
                        break;
                    }
                const auto cf = contact_force(law, cd.g, cd.v, mstar, xi, h_force, h_keep);
                Vec3d fc = cf.f;
                if (cd.body >= 0 && bodies[cd.body].structure == a.structure &&
                    !sys.same_structure_contact_scale.empty())
                    fc *= sys.same_structure_contact_scale[a.structure];
                f += fc;
                if (cd.body < 0)
                    fw += fc;
                if (keep_springs)
                    keep[nkeep++] = {cd.partner_id, 0, cf.xi};
                const double v =
                    std::max(std::abs(vn), hertz_overlap_speed(mstar, law.kn, cd.g.delta));
                take(lim, hertz_time_key(mstar, law.kn, v), p.id[i]);
            }
            if (keep_springs)
                ct.nsprings[s] = nkeep; // the springs of the step are committed here only
            ct.force[s] = f;
            ct.wall[s] = fw;
            ct.slot_limit[s] = lim;
        }
    });
    DtLimit lim;
    for (std::uint32_t s = 0; s < nslots; ++s)
        take(lim, ct.slot_limit[s].dt, ct.slot_limit[s].id);
    // The shortest impact: the smallest key's (slot_limit holds keys, not durations).
    lim.dt = hertz_time_of_key(lim.dt) / 40 * inv_cfl;
    return lim;
}

} // namespace sabo::blocks
