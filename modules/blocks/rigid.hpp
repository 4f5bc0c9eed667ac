// Rigid-body kinematics for the DEM blocks (PHYSICS.md §4), in double precision: mass
// properties from constituent particles, the principal frame, and the rotation update.
//
// [choice] PHYSICS.md §4 writes q <- exp(Omega dt / 2) (x) q with Omega = I(q)^-1 L; here the
// orientation advances by the splitting of the free rigid body into exact rotations about
// the principal axes (Dullweber, Leimkuhler & McLachlan 1997; the body frame is the principal
// frame): |L| is kept to round-off, the kinetic energy has a bounded error instead of a drift,
// and the scheme is second order. External torque enters as kicks of L around it, which is how
// the symplectic predictor/corrector uses it:
//   predictor: L_half = L_n + dt/2 T_n; q_half = free(q_n, L_n, dt/2) (particle velocities at
//              the half-step from L_half);
//   corrector: L' = L_n + dt/2 T_half; q_{n+1} = free(q_n, L', dt); L_{n+1} = L' + dt/2 T_half.
// modules/blocks/blocks.cpp (blocks.integrate) runs exactly this.
// Header-only so that unit tests run exactly what the integration node runs.
#pragma once
#include "core/types.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include <cmath>
#include <span>

namespace sabo {

using Mat3d = Eigen::Matrix3d;
using Quatd = Eigen::Quaterniond;

/// Mass properties of a rigid cluster of equal particles on a lattice of spacing dp.
struct MassProperties {
    double mass = 0;
    Vec3d centre = Vec3d::Zero();
    /// Inertia about the centre in world axes at set-up, including each particle's own inertia
    /// as a cube of side dp (m dp^2 / 6 I), so a lattice-filled box gets the solid box's tensor.
    Mat3d inertia = Mat3d::Zero();
};

inline MassProperties mass_properties(std::span<const Vec3d> x, double particle_mass, double dp) {
    MassProperties p;
    if (x.empty())
        return p;
    for (const auto& xi : x)
        p.centre += xi;
    p.centre /= double(x.size());
    p.mass = particle_mass * double(x.size());
    for (const auto& xi : x) {
        const Vec3d r = xi - p.centre;
        p.inertia += particle_mass * (r.squaredNorm() * Mat3d::Identity() - r * r.transpose());
    }
    p.inertia += (p.mass * dp * dp / 6.0) * Mat3d::Identity();
    return p;
}

/// A body's principal frame: world = Q0 * body, with the principal moments in body axes.
struct PrincipalFrame {
    Vec3d moments = Vec3d::Ones();
    Quatd q0 = Quatd::Identity();
};

inline PrincipalFrame principal_frame(const Mat3d& inertia) {
    Eigen::SelfAdjointEigenSolver<Mat3d> es(inertia);
    Mat3d axes = es.eigenvectors();
    if (axes.determinant() < 0)
        axes.col(2) = -axes.col(2); // a proper rotation
    PrincipalFrame f;
    f.moments = es.eigenvalues();
    f.q0 = Quatd(axes).normalized();
    return f;
}

/// Angular velocity in world axes: Omega = Q diag(1/I) Q^T L.
inline Vec3d angular_velocity(const Vec3d& moments, const Quatd& q, const Vec3d& L) {
    const Vec3d Lb = q.conjugate() * L;
    return q * Vec3d(Lb.cwiseQuotient(moments));
}

/// Kinetic energy of rotation, L . Omega / 2.
inline double rotational_energy(const Vec3d& moments, const Quatd& q, const Vec3d& L) {
    const Vec3d Lb = q.conjugate() * L;
    return 0.5 * Lb.cwiseAbs2().cwiseQuotient(moments).sum();
}

/// Torque-free rotation over dt (world L is unchanged): the body-frame angular momentum and the
/// orientation turn about the principal axes in the symmetric sequence x/2, y/2, z, y/2, x/2;
/// each sub-step is the exact motion of a body spinning about one axis.
inline Quatd free_rotation(const Vec3d& moments, const Quatd& q, const Vec3d& L, double dt) {
    Vec3d Lb = q.conjugate() * L;
    Quatd qb = q;
    auto spin = [&](int axis, double h) {
        // About body axis k: the body turns by angle w h, w = Lb_k / I_k; seen from the body,
        // Lb turns the other way.
        const double angle = Lb[axis] / moments[axis] * h;
        const Eigen::AngleAxisd turn(angle, Vec3d::Unit(axis));
        qb = qb * Quatd(turn);
        Lb = turn.inverse() * Lb;
    };
    spin(0, 0.5 * dt);
    spin(1, 0.5 * dt);
    spin(2, dt);
    spin(1, 0.5 * dt);
    spin(0, 0.5 * dt);
    return qb.normalized();
}

} // namespace sabo
