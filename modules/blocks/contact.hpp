// The DEM contact law between block particles and against walls (PHYSICS.md §4), in double
// precision. Header-only so that unit tests evaluate exactly what the contact node runs.
//
// Normal force (Hertz with Tsuji's delta^(1/4) damping, no adhesion):
//   F_n = max(0, k_n delta^(3/2) - gamma_n delta^(1/4) v_n),  k_n = (4/3) E* sqrt(R*), R* = dp/4,
//   gamma_n = c(e) sqrt(m* k_n).
// [choice] PHYSICS.md gives gamma_n with c = -2 ln e / sqrt(pi^2 + ln^2 e), which is the exact
// relation for a *linear* spring-dashpot. On the Hertz spring that damping restitutes more than
// asked (e = 0.5 comes back as 0.58, e = 0.2 as 0.36). The restitution of the Hertz-Tsuji contact
// depends on c alone (not on the impact speed), so c(e) is found once by integrating the
// non-dimensional impact y'' = -max(0, y^(3/2) + c y^(1/4) y'), y(0) = 0, y'(0) = 1, and solving
// e(c) = e: the input restitution is then what a contact returns.
//
// Tangential force: an incremental spring xi (kept per particle pair, turned into the tangent
// plane every step) with a dashpot, capped by Coulomb:
//   F_t = -min(mu F_n, |k_t xi + gamma_t v_t|) t,  k_t = (2/7) k_n sqrt(delta),
//   gamma_t = (2/7) gamma_n delta^(1/4).
// [choice] PHYSICS.md writes k_t = 2 k_n / 7 and gamma_t = 2 gamma_n / 7; k_n and gamma_n carry
// the units of the Hertz law (N/m^(3/2) and N s/m^(5/4)), so the overlap factors are what make
// k_t xi and gamma_t v_t forces (the Hertz-Mindlin tangential stiffness also grows as
// sqrt(delta)).
//
// Contact geometry. [choice] PHYSICS.md treats the particles as spheres of diameter dp. Spheres
// on a lattice make a corrugated surface: a block sliding on a floor of spheres must climb out
// of the hollows between them, which acts like a friction of order tan 30 deg and keeps a
// frictionless block from ever sliding. Here each particle stands for its lattice cell (a cube
// of side dp) for the geometry of contact: against a wall particle, the normal is the wall's
// surface normal, the overlap dp minus the distance along it, and the force is weighted by the
// area shared by the two cells' faces, (1 - |t1|/dp)(1 - |t2|/dp) for tangential offsets t1,
// t2. Those weights sum to one over a regular lattice wherever the particle is, so the floor is
// flat and a block slides on it as on a plane. Between two blocks the same rule runs in the
// lattice frame of the block with the lower id (the normal along the axis of the largest
// offset), so both sides of a pair compute the same contact.
#pragma once
#include "core/types.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>

namespace sabo {

/// Restitution of the non-dimensional Hertz contact with damping coefficient c (see above).
inline double hertz_restitution(double c, double h = 2e-4) {
    // RK4 on y'' = -max(0, y^1.5 + c y^0.25 y') from y = 0, y' = 1 until the force vanishes
    // (after that the particles fly apart at constant speed). A Hertz impact lasts about 3.2
    // time units; steps of 2e-4 give e to about 1e-6 (the unit test halves them).
    auto acc = [c](double y, double v) {
        if (y <= 0)
            return 0.0;
        return -std::max(0.0, y * std::sqrt(y) + c * std::sqrt(std::sqrt(y)) * v);
    };
    double y = 0, v = 1;
    for (int it = 0; it < 1000000; ++it) {
        const double k1y = v, k1v = acc(y, v);
        const double k2y = v + 0.5 * h * k1v, k2v = acc(y + 0.5 * h * k1y, v + 0.5 * h * k1v);
        const double k3y = v + 0.5 * h * k2v, k3v = acc(y + 0.5 * h * k2y, v + 0.5 * h * k2v);
        const double k4y = v + h * k3v, k4v = acc(y + h * k3y, v + h * k3v);
        y += h / 6 * (k1y + 2 * k2y + 2 * k3y + k4y);
        v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
        if (v < 0 && (y <= 0 || acc(y, v) == 0))
            return -v;
    }
    return 0; // never separated: fully damped
}

/// The damping coefficient c for which the Hertz contact restitutes e (0 < e <= 1).
inline double hertz_damping_for(double e) {
    if (e >= 1)
        return 0;
    double lo = 0, hi = 1;
    while (hertz_restitution(hi) > e)
        hi *= 2;
    for (int it = 0; it < 60; ++it) {
        const double mid = 0.5 * (lo + hi);
        (hertz_restitution(mid) > e ? lo : hi) = mid;
    }
    return 0.5 * (lo + hi);
}

/// PHYSICS.md's linear-spring damping coefficient, for comparison.
inline double linear_damping_for(double e) {
    const double l = std::log(e);
    return -2 * l / std::sqrt(M_PI * M_PI + l * l);
}

/// The contact material of a pair of surfaces.
struct ContactLaw {
    double kn = 0; ///< (4/3) E* sqrt(R*)
    double c = 0;  ///< damping coefficient: gamma_n = c sqrt(m* k_n)
    double mu = 0; ///< Coulomb friction

    static ContactLaw make(double E1, double nu1, double E2, double nu2, double dp, double e,
                           double mu) {
        ContactLaw l;
        const double Estar = 1.0 / ((1 - nu1 * nu1) / E1 + (1 - nu2 * nu2) / E2);
        l.kn = 4.0 / 3.0 * Estar * std::sqrt(dp / 4);
        l.c = hertz_damping_for(e);
        l.mu = mu;
        return l;
    }
};

/// Where two particles touch: the normal from l to k, the overlap and the shared-face weight.
/// Pairs up to kApproach dp apart along the normal (delta > -kApproach dp) are reported with
/// their (negative) overlap, so that the time step can be limited before an impact.
struct ContactGeometry {
    Vec3d n = Vec3d::Zero();
    double delta = -1;
    double w = 0;
    bool touching() const { return delta > 0 && w > 0; }
    bool near() const { return w > 0; }
};
constexpr double kApproach = 0.1;

/// Shared-face weight of two cells of side dp offset by t1, t2 along the face.
inline double face_weight(double t1, double t2, double dp) {
    return std::max(0.0, 1 - std::abs(t1) / dp) * std::max(0.0, 1 - std::abs(t2) / dp);
}

/// Against a wall particle: dx = x_k - x_l, nw the wall's normal field. A unit nw is the
/// surface normal of a face. On edges and corners of axis-aligned walls nw is the sum of the
/// faces' unit normals (length sqrt 2 or sqrt 3): the particle's cell then meets the face whose
/// outward direction separates the two most (the cube rule of block_contact).
inline ContactGeometry wall_contact(const Vec3d& dx, const Vec3d& nw, double dp) {
    ContactGeometry g;
    const double len2 = nw.squaredNorm();
    if (len2 > 1.5) {
        int a = -1;
        double best = -1e300;
        for (int k = 0; k < 3; ++k)
            if (nw[k] != 0) {
                const double d = dx[k] * (nw[k] > 0 ? 1.0 : -1.0);
                if (d > best) {
                    best = d;
                    a = k;
                }
            }
        if (best <= 0)
            return g; // behind the wall
        g.delta = dp - best;
        if (!(g.delta > -kApproach * dp))
            return g;
        g.w = face_weight(dx[(a + 1) % 3], dx[(a + 2) % 3], dp);
        g.n = Vec3d::Unit(a) * (nw[a] > 0 ? 1.0 : -1.0);
        return g;
    }
    if (len2 == 0)
        return g;
    const double d = dx.dot(nw);
    if (d <= 0)
        return g; // behind the wall
    g.delta = dp - d;
    if (!(g.delta > -kApproach * dp))
        return g;
    // Tangent basis: the coordinate axis least aligned with the normal, crossed with it (for an
    // axis-aligned wall the other two coordinate axes).
    int a = 0;
    for (int k = 1; k < 3; ++k)
        if (std::abs(nw[k]) < std::abs(nw[a]))
            a = k;
    const Vec3d e1 = Vec3d::Unit(a).cross(nw).normalized();
    const Vec3d e2 = nw.cross(e1);
    g.w = face_weight(dx.dot(e1), dx.dot(e2), dp);
    g.n = nw;
    return g;
}

/// Between particles of two blocks, in the lattice frame `frame` (world <- lattice) of the block
/// with the lower id: dx = x_k - x_l. The cells are cubes of side dp in that frame: the normal
/// is the axis of the largest offset, the overlap dp minus that offset, the weight the shared
/// face. The lower-id block's faces thus act as flat planes for the other block's particles.
/// Seen from l (dx -> -dx) it gives -n and the same overlap and weight, to the last bit.
inline ContactGeometry block_contact(const Vec3d& dx, const Eigen::Matrix3d& frame, double dp) {
    ContactGeometry g;
    const Vec3d d = frame.transpose() * dx;
    const Vec3d ad = d.cwiseAbs();
    int a = 0;
    for (int k = 1; k < 3; ++k)
        if (ad[k] > ad[a])
            a = k;
    g.delta = dp - ad[a];
    if (!(g.delta > -kApproach * dp))
        return g;
    const int b = (a + 1) % 3, c = (a + 2) % 3;
    g.w = face_weight(ad[b], ad[c], dp);
    g.n = frame.col(a) * (d[a] > 0 ? 1.0 : -1.0);
    return g;
}

/// One contact's force on k and the updated tangential spring.
struct ContactForce {
    Vec3d f = Vec3d::Zero();  ///< force on k (weighted)
    Vec3d xi = Vec3d::Zero(); ///< spring to keep (in the tangent plane, capped)
    double fn = 0;            ///< normal force (unweighted)
};

/// The tangential spring xi turned into the tangent plane of n, keeping its length.
inline Vec3d tangent_spring(const Vec3d& xi, const Vec3d& n) {
    const double len = xi.norm();
    if (len == 0)
        return xi;
    Vec3d t = xi - xi.dot(n) * n;
    const double lt = t.norm();
    return lt > 0 ? Vec3d(t * (len / lt)) : Vec3d::Zero();
}

/// Force on k from l for relative velocity v = v_k - v_l, reduced mass mstar, the spring of
/// the pair at the start of the step `xi` (already in the tangent plane), the spring's
/// advance `h_force` (seconds of tangential motion added for this force evaluation) and
/// `h_keep` (for the spring kept after the step).
inline ContactForce contact_force(const ContactLaw& law, const ContactGeometry& g, const Vec3d& v,
                                  double mstar, const Vec3d& xi, double h_force, double h_keep) {
    ContactForce out;
    const double d = g.delta;
    const double sd = std::sqrt(d), qd = std::sqrt(sd);
    const double gamma_n = law.c * std::sqrt(mstar * law.kn);
    const double vn = v.dot(g.n);
    const Vec3d vt = v - vn * g.n;
    const double fn = std::max(0.0, law.kn * d * sd - gamma_n * qd * vn);
    const double kt = 2.0 / 7.0 * law.kn * sd;
    const double gt = 2.0 / 7.0 * gamma_n * qd;
    const double cap = law.mu * fn;
    Vec3d ft = -(kt * (xi + h_force * vt) + gt * vt);
    const double ftn = ft.norm();
    if (ftn > cap)
        ft *= ftn > 0 ? cap / ftn : 0.0;
    Vec3d keep = xi + h_keep * vt;
    const double kn_keep = kt * keep.norm();
    if (kn_keep > cap)
        keep *= cap / kn_keep; // slipping: the spring holds the Coulomb force
    out.f = g.w * (fn * g.n + ft);
    out.xi = keep;
    out.fn = fn;
    return out;
}

/// The duration of a Hertz impact (PHYSICS.md §4), 3.21 (m*/k_n)^0.4 |vn|^-0.2, is
/// hertz_time_of_key((m*/k_n)^2 / |vn|): the key grows with the duration, so the shortest of
/// many contacts is the one of the smallest key, and a time-step limit over many contacts takes
/// one pow instead of two per contact.
inline double hertz_time_key(double mstar, double kn, double vn) {
    const double r = mstar / kn;
    return r * r / std::abs(vn);
}
inline double hertz_time_of_key(double key) { return 3.21 * std::pow(key, 0.2); }

/// Duration of a Hertz impact at normal speed vn (PHYSICS.md §4): 3.21 (m*/k_n)^0.4 |vn|^-0.2.
inline double hertz_contact_time(double mstar, double kn, double vn) {
    return hertz_time_of_key(hertz_time_key(mstar, kn, vn));
}

/// The impact speed whose largest overlap is delta: a resting contact is as stiff as the
/// impact that would press it that far, so the time-step limit of a contact at rest uses
/// max(|v_n|, this) and stays finite. (delta^2.5 as delta^2 sqrt(delta): no pow.)
inline double hertz_overlap_speed(double mstar, double kn, double delta) {
    return std::sqrt(4.0 * kn * (delta * delta * std::sqrt(delta)) / (5.0 * mstar));
}

} // namespace sabo
