#include "blocks/body_motion.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <limits>

namespace sabo::blocks {

std::vector<Load> resolve_loads(const std::vector<LoadSpec>& specs, const BlockSystem& sys) {
    std::vector<Load> loads;
    for (const auto& l : specs) {
        const auto& S = sys.structures[l.structure];
        for (int bi = S.first_body; bi < S.first_body + S.bodies; ++bi) {
            const Body& b = sys.bodies[bi];
            if (l.cell && *l.cell != b.cell)
                continue;
            Load r;
            r.body = bi;
            r.force = l.force;
            r.rate = l.rate;
            r.start = l.start;
            r.offset = l.point ? b.offset(*l.point) : Vec3d::Zero();
            loads.push_back(r);
        }
    }
    return loads;
}

void set_up_bodies(BlockSystem& sys, std::span<const Index> index, std::span<const Vec3d> pos,
                   std::span<Vec3d> offset, std::span<Vec3d> arm, std::span<Vec3f> vel) {
    const double dp = sys.dp;
    for (auto& b : sys.bodies) {
        const auto& S = sys.structures[b.structure];
        std::vector<Vec3d> x;
        for (std::uint32_t s = b.slot_begin; s < b.slot_end; ++s)
            x.push_back(pos[index[s]]);
        const double mp = S.density * dp * dp * dp;
        const auto mp_props = mass_properties(x, mp, dp);
        const auto frame = principal_frame(mp_props.inertia);
        b.mass = mp_props.mass;
        b.moments = frame.moments;
        b.q = b.q_n = b.q_init = frame.q0;
        b.R = b.R_n = b.R0 = mp_props.centre;
        b.V = b.V_n = S.velocity;
        b.L = b.L_n = mp_props.inertia * S.angular_velocity;
        b.omega = angular_velocity(b.moments, b.q, b.L);
        for (std::uint32_t s = b.slot_begin; s < b.slot_end; ++s) {
            const Index i = index[s];
            arm[i] = pos[i] - b.R;
            b.radius = std::max(b.radius, arm[i].norm());
            offset[i] = b.q.conjugate() * arm[i];
        }
    }
    for (const auto& b : sys.bodies)
        for (std::uint32_t s = b.slot_begin; s < b.slot_end; ++s) {
            const Index i = index[s];
            vel[i] = (b.V + b.omega.cross(arm[i])).cast<float>();
        }
}

void sum_wrench(const std::vector<Body>& bodies, std::vector<BodyWrench>& wrench,
                std::span<const Index> index, std::span<const Vec3f> ff, std::span<const Vec3d> arm,
                const ContactTables& ct, const std::vector<const SourceWrench*>& sources,
                bool set_wall) {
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
        if (set_wall)
            out.F_wall = Fw;
    });
}

void BodyIntegrator::advance(std::vector<Body>& bodies, const std::vector<BodyWrench>& wrench,
                             bool pred, double h, double t_rates) {
    load_force.assign(bodies.size(), Vec3d::Zero());
    load_torque.assign(bodies.size(), Vec3d::Zero());
    for (const auto& l : loads) {
        const Body& b = bodies[l.body];
        const Vec3d f = l.at(t_rates);
        load_force[l.body] += f;
        load_torque[l.body] += (b.q * l.offset).cross(f);
    }
    for (std::size_t bi = 0; bi < bodies.size(); ++bi) {
        Body& b = bodies[bi];
        const Vec3d A = (wrench[bi].F + load_force[bi]) / b.mass + gravity;
        const Vec3d T = wrench[bi].T + load_torque[bi];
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

void update_maxima(std::vector<Body>& bodies) {
    for (auto& b : bodies) {
        b.max_disp = std::max(b.max_disp, (b.R - b.R0).norm());
        b.max_speed = std::max(b.max_speed, b.V.norm());
        b.max_acc = std::max(b.max_acc, b.A.norm());
        b.max_rot = std::max(b.max_rot, b.rotation_deg());
    }
}

void place_particles(const BlockSystem& sys, const std::vector<Body>& bodies,
                     std::span<const Index> index, std::span<const Vec3d> offset,
                     std::span<Vec3d> pos, std::span<Vec3f> vel, std::span<Vec3d> arm,
                     const Domain& domain, double t) {
    std::vector<char> outside(bodies.size(), 0);
    tbb::parallel_for(std::size_t(0), bodies.size(), [&](std::size_t bi) {
        const Body& b = bodies[bi];
        const Eigen::Matrix3d Q = b.q.toRotationMatrix();
        for (std::uint32_t s = b.slot_begin; s < b.slot_end; ++s) {
            const Index i = index[s];
            arm[i] = Q * offset[i];
            pos[i] = domain.wrap(b.R + arm[i]);
            vel[i] = (b.V + b.omega.cross(arm[i])).cast<float>();
            outside[bi] |= !domain.inside(pos[i]);
        }
    });
    for (std::size_t bi = 0; bi < bodies.size(); ++bi)
        if (outside[bi]) {
            const Body& b = bodies[bi];
            throw Error("block " + std::to_string(bi) + " of structure '" +
                        sys.structures[b.structure].name +
                        "' left the domain at t = " + std::to_string(t) + " s (centre at " +
                        std::to_string(b.R[0]) + ", " + std::to_string(b.R[1]) + ", " +
                        std::to_string(b.R[2]) + " m): enlarge [domain] or add walls");
        }
}

double travel_dt(const BlockSystem& sys, const std::vector<Body>& bodies, const Vec3d& gravity,
                 double travel, double cfl) {
    double dtl = std::numeric_limits<double>::infinity();
    for (const auto& b : bodies) {
        const Structure& S = sys.structures[b.structure];
        const Vec3d V = b.mass > 0 ? b.V : S.velocity;
        const double w = b.mass > 0 ? b.omega.norm() : S.angular_velocity.norm();
        const double v = V.norm() + w * b.radius;
        const double a = std::max(b.A.norm(), gravity.norm()) + w * w * b.radius;
        const double d = travel * sys.dp;
        if (a > 0)
            dtl = std::min(dtl, (std::sqrt(v * v + 2 * a * d) - v) / a);
        else if (v > 0)
            dtl = std::min(dtl, d / v);
    }
    return dtl / cfl;
}

double initial_contact_dt(const BlockSystem& sys, const std::vector<Body>& bodies,
                          const Vec3d& gravity) {
    double dt = std::numeric_limits<double>::infinity();
    const double g = gravity.norm();
    for (const auto& b : bodies) {
        const auto& S = sys.structures[b.structure];
        const double v =
            std::max(S.velocity.norm() + S.angular_velocity.norm() * (S.hi - S.lo).norm(),
                     std::sqrt(2 * g * sys.dp) + 1e-3);
        const double tc = hertz_contact_time(b.mass / b.face, sys.wall_laws[b.structure].kn, v);
        dt = std::min(dt, tc / 40);
    }
    return dt;
}

} // namespace sabo::blocks
