// The bond between constituent particles of neighbouring blocks (PHYSICS.md §5), in double
// precision. Header-only so that unit tests evaluate exactly what the bonds node runs.
//
// A bond joins particle k (of block A) and particle l (of block B, or a fixed foundation point)
// that were (1 + 1e-3) dp apart or closer at t = 0. It acts in parallel with the contact of
// PHYSICS.md §4 and carries alpha times an elastic force:
//   normal     F_n = -alpha k_n sgn(u)|u|^(3/2) n  (law "hertz"; u = d - d0, opening positive;
//                                                    k_n the contact's (4/3) E* sqrt(dp/4))
//              F_n = -alpha K_n u n                (law "linear"; K_n = lambda_K E dp)
//              F_n = -alpha k_n A_b u n            (law "joint", the default: a joint's normal
//                                                    stiffness per area k_n, Pa/m, times the
//                                                    bond's share of the interface A_b = dp^2)
//   tangential F_t = -alpha r k_n |xi|^(1/2) xi     (hertz)   or  -alpha r K_n xi  (linear;
//                                                    joint: r K_n = k_s A_b)
// [choice] With the joint law (3DEC's Coulomb-slip joint, PFC's parallel bond: stiffness per
// area times area) an interface of area A has N_b A_b = A whatever dp, so its stiffness
// (k_n A, k_s A), strength (sigma_t0 A, c0 A) and softening (u_ult) are the same at any
// resolution. With the Hertz law an interface stiffens as dp^-1.5 under refinement (N_b ~ dp^-2,
// k_n ~ sqrt(dp)), with the linear law as dp^-1 (K_n = lambda_K E dp); their strengths are
// the joint's.
// [choice] The bond's geometry is kept in total form, in the lattice frame of block A (the lower
// id, as the contact's): its axis n is its rest direction turned with A (fixed for the
// foundation), the normal displacement u = dx . n - d0 and the tangential displacement
// xi = dx - (dx . n) n, less the plastic offset xi_p kept as bond state. A rigid shear of the
// interface thus opens no bond, and in compression -u is the contact's overlap, so the two act
// on the same measure. r = K_t / K_n (default 2/7, the contact's ratio).
// In compression the Hertz bond is exactly alpha times the contact's elastic force (the
// method's F_bb = alpha F_pb).
// [choice] The tangential law of the Hertz bond uses its own displacement (|xi|^(1/2)), not the
// normal overlap as the contact's k_t does: a bond at rest has no overlap and must still resist
// shear.
//
// Strength, degraded by alpha, on stresses = forces / dp^2 (the tributary area of a particle):
//   tension cut-off: sigma_b = |F_n| / dp^2 in tension >= alpha sigma_t0 breaks the bond;
//   Mohr-Coulomb shear: tau_max = c + max(0, sigma_c) tan(phi_b), c = alpha c0 (with softening
//   c = alpha c0 max(0, 1 - u_p / u_ult)); beyond it the elastic tangential force is capped:
//   the plastic offset takes the excess (return mapping), its length adds to the plastic slip
//   u_p, and u_p >= u_ult breaks the bond.
// [choice] sigma_c is the whole compressive normal stress across the bond's area: the bond's
// own compressive force plus the elastic contact force of the pair (k_n |u|^(3/2) in
// compression: the contact's shared-face weights of a particle sum to one over its lattice
// neighbours, so a sheared face still presses with that per particle),
// so that an interface pressed by sigma_N resists N_b dp^2 (alpha c0 + sigma_N tan phi_b) in
// shear (friction of the contact itself comes on top where the structure's friction > 0).
//
// Damping F_d = -beta 2 sqrt(m* K) v (normal and tangential parts with their own tangent
// stiffness K = dF/du; v the difference of the two blocks' velocities at the bond's midpoint,
// which vanishes for a rigid motion of the pair); m* is the reduced mass of the two
// bodies divided by the number of bonds between them, so an interface is damped as a whole at
// beta of critical. While a bond slips plastically its tangential force is the cap alone.
#pragma once
#include "blocks/contact.hpp"

#include <cmath>
#include <limits>

namespace sabo {

enum class BondLaw : std::uint8_t { hertz, linear, joint };

/// A spring linear in its displacement (the linear and joint laws) or of Hertz's power 3/2.
inline bool linear_spring(BondLaw law) { return law != BondLaw::hertz; }

/// Why a bond broke.
enum class BreakMode : std::uint8_t { none = 0, tension = 1, shear = 2 };

struct BondParams {
    BondLaw law = BondLaw::hertz;
    double alpha = 1;
    double kn = 0;         ///< hertz: N/m^1.5; linear: N/m (lambda_K E dp); joint: N/m (k_n A_b)
    double kn_contact = 0; ///< the contact's Hertz k_n, for the compressive stress
    double shear_ratio = 2.0 / 7.0; ///< tangential / normal stiffness (joint: k_s / k_n)
    double area = 0; ///< dp^2
    double sigma_t0 = 0, c0 = 0, tan_phi = 0, u_ult = 0;
    bool softening = false;
    double beta = 0.1;
};

/// Elastic force magnitude -alpha k sgn(x)|x|^(3/2) or -alpha k x, and its slope dF/dx.
struct Spring1d {
    double f = 0, k = 0;
};
inline Spring1d bond_spring(BondLaw law, double k, double x) {
    if (linear_spring(law))
        return {-k * x, k};
    const double s = std::sqrt(std::abs(x));
    return {-k * x * s, 1.5 * k * s};
}
/// The displacement whose elastic force has magnitude f (inverse of bond_spring).
inline double bond_spring_inverse(BondLaw law, double k, double f) {
    if (!(k > 0))
        return 0;
    return linear_spring(law) ? f / k : std::pow(f / k, 2.0 / 3.0);
}

/// One bond's force on k and its state after the evaluation.
struct BondForce {
    Vec3d f = Vec3d::Zero();    ///< on k, from l
    Vec3d xi_p = Vec3d::Zero(); ///< plastic tangential offset (world axes)
    double up = 0;              ///< plastic slip
    BreakMode broken = BreakMode::none;
    bool yielding = false;       ///< at the shear cap in this evaluation
    std::uint8_t unused[6] = {}; ///< what would be padding, zero: checkpoints write the bytes
    double sigma = 0;            ///< normal stress, tension positive (elastic), Pa
    double tau = 0;              ///< shear stress (elastic, capped), Pa
};
static_assert(sizeof(BondForce) == 2 * sizeof(Vec3d) + 4 * sizeof(double),
              "BondForce has implicit padding: checkpoints would not be reproducible");

/// Force of the bond for dx = x_k - x_l, its axis n (unit), rest length d0, relative velocity
/// v of the two blocks at the bond's midpoint, the per-bond reduced mass mstar and the committed
/// plastic offset xi_p (world axes, across n) and slip up.
inline BondForce bond_force(const BondParams& p, const Vec3d& dx, const Vec3d& n, double d0,
                            const Vec3d& v, double mstar, const Vec3d& xi_p, double up) {
    BondForce out;
    out.up = up;
    out.xi_p = xi_p;
    const double along = dx.dot(n);
    const double u = along - d0;
    const Spring1d sn = bond_spring(p.law, p.alpha * p.kn, u);
    out.sigma = -sn.f / p.area;
    // sigma_b >= alpha sigma_t0, tested on the undegraded stress (alpha cancels): the bond breaks
    // at the same opening for any alpha, and at alpha = 0 no round-off opening counts as a break.
    if (u > 0 && -bond_spring(p.law, p.kn, u).f / p.area >= p.sigma_t0) {
        out.broken = BreakMode::tension;
        return out;
    }
    const Vec3d xt = dx - along * n; // tangential offset from the rest position
    const double contact = u < 0 ? p.kn_contact * (-u) * std::sqrt(-u) : 0.0;
    const double sigma_c = (std::max(0.0, sn.f) + contact) / p.area;
    const double cohesion = p.alpha * p.c0 * (p.softening ? std::max(0.0, 1 - up / p.u_ult) : 1.0);
    const double cap = (cohesion + sigma_c * p.tan_phi) * p.area;

    const double kt = p.alpha * p.shear_ratio * p.kn;
    const Vec3d xe = xt - xi_p; // elastic tangential displacement
    const double lxe = xe.norm();
    const Spring1d st = bond_spring(p.law, kt, lxe);
    double ft_mag = -st.f;
    const double vn = v.dot(n);
    const Vec3d vt = v - vn * n;
    Vec3d ft = lxe > 0 ? Vec3d(-ft_mag / lxe * xe) : Vec3d(Vec3d::Zero());
    if (ft_mag > cap) {
        // Return mapping: the elastic part shrinks to the cap, the plastic offset takes the rest.
        out.yielding = true;
        const double lcap = bond_spring_inverse(p.law, kt, cap);
        out.xi_p = xt - xe * (lcap / lxe);
        out.up = up + (lxe - lcap);
        ft *= cap / ft_mag;
        ft_mag = cap;
        if (out.up >= p.u_ult) {
            out.broken = BreakMode::shear;
            return out;
        }
    } else {
        ft -= p.beta * 2 * std::sqrt(mstar * st.k) * vt;
    }
    out.tau = ft_mag / p.area;
    const double fn = sn.f - p.beta * 2 * std::sqrt(mstar * sn.k) * vn;
    out.f = fn * n + ft;
    return out;
}

/// Time scale of the bond's vibration for the time-step limit (the bonds node takes dt <= this
/// / 40, as the contact takes t_c / 40): half a period pi sqrt(m*/K) at the bond's tangent
/// stiffness K, normal and tangential, the shorter one.
/// [choice] A Hertz bond at rest has no stiffness, and one loaded quickly stiffens within a
/// step, so for that law K is at least its stiffness at the tensile break and at the shear cap
/// (cohesion alone): the stiffest it gets before it fails in tension or slips; in compression,
/// its stiffness at the current overlap. The contact in parallel limits the step by its own
/// stiffness (blocks.contacts), so alpha = 0 leaves the step as without bonds.
inline double bond_time(const BondParams& p, double u, double xi, double mstar) {
    const double kt = p.alpha * p.shear_ratio * p.kn;
    double kn_tan = 0, kt_tan = 0;
    if (linear_spring(p.law)) {
        kn_tan = p.alpha * p.kn;
        kt_tan = kt;
    } else {
        const double u_break = bond_spring_inverse(p.law, p.kn, p.sigma_t0 * p.area);
        const double xi_cap = bond_spring_inverse(p.law, p.shear_ratio * p.kn, p.c0 * p.area);
        kn_tan = bond_spring(p.law, p.alpha * p.kn, std::max(std::abs(u), u_break)).k;
        kt_tan = bond_spring(p.law, kt, std::max(xi, xi_cap)).k;
    }
    const double k = std::max(kn_tan, kt_tan);
    return k > 0 ? M_PI * std::sqrt(mstar / k) : std::numeric_limits<double>::infinity();
}
} // namespace sabo
