// Herschel-Bulkley-Papanastasiou rheology (PHYSICS.md §3): apparent viscosity as a function of
// the shear-rate magnitude and the yield stress, and the shear-rate magnitude of a velocity
// gradient. Header-only so that the unit tests evaluate exactly what the pair loops use.
#pragma once
#include "core/types.hpp"

#include <Eigen/Core>
#include <cmath>
#include <limits>

namespace sabo {

using Mat3f = Eigen::Matrix<float, 3, 3>;

struct Rheology {
    /// newtonian: eta = K. bingham / herschel_bulkley: the ideal laws K |gd|^(n-1) + tau_y / |gd|
    /// (unbounded at rest, so they need eta_max). hbp: the Papanastasiou-regularised law
    /// K |gd|^(n-1) + tau_y (1 - exp(-m |gd|)) / |gd|.
    enum class Model { newtonian, bingham, herschel_bulkley, hbp };
    Model model = Model::newtonian;
    double K = 1e-3;     ///< consistency, Pa s^n
    double n = 1;        ///< flow index
    double m = 100;      ///< Papanastasiou regularisation, s
    double coh = 0;      ///< cohesion (or the constant tau_y), Pa
    double tan_phi = 0;  ///< Mohr-Coulomb friction, tan(phi)
    double lambda_p = 1; ///< pore-pressure-like reduction of the frictional yield stress
    double eta_max = std::numeric_limits<double>::infinity(); ///< optional cap, Pa s

    /// Below this shear rate the small-rate limit is used (PHYSICS.md §3).
    static constexpr double kSmallRate = 1e-6;

    bool pressure_dependent() const { return tan_phi != 0 && lambda_p != 0; }

    /// tau_y = coh + lambda_p max(p, 0) tan(phi).
    double yield_stress(double p) const { return coh + lambda_p * std::max(p, 0.0) * tan_phi; }

    /// Apparent viscosity before the cap.
    double viscosity_uncapped(double gd, double tau_y) const {
        if (model == Model::newtonian)
            return K;
        const double g = std::max(gd, kSmallRate);
        // n = 1 is pow(g, 0) = 1 exactly, without the call (a percent of a debris step): hbp
        // with tau_y = 0, n = 1 is Newtonian to the bit.
        const double power = n == 1.0 ? K : K * std::pow(g, n - 1);
        if (tau_y == 0)
            return power;
        if (model == Model::hbp) {
            // (1 - exp(-m g)) / g -> m as g -> 0; -expm1 keeps the digits at small m g.
            const double yield = gd < kSmallRate ? m : -std::expm1(-m * g) / g;
            return power + tau_y * yield;
        }
        return power + tau_y / g; // ideal Bingham / Herschel-Bulkley
    }

    /// Apparent viscosity with the cap; *capped tells whether the cap bound.
    double viscosity(double gd, double tau_y, bool* capped = nullptr) const {
        const double eta = viscosity_uncapped(gd, tau_y);
        const bool c = eta > eta_max;
        if (capped)
            *capped = c;
        return c ? eta_max : eta;
    }

    /// The viscosity at rest (|gd| = 0), where a run starts: the initial time step uses it.
    double rest_viscosity(double tau_y) const { return viscosity(0.0, tau_y); }
};

/// |gd| = sqrt(2 D':D') with D = (G + G^T)/2 and D' its deviator: simple shear u = g y gives g,
/// a rigid rotation gives 0.
inline float shear_rate(const Mat3f& grad) {
    const Mat3f D = 0.5f * (grad + grad.transpose());
    const float tr = D.trace() / 3.0f;
    const Mat3f Dd = D - tr * Mat3f::Identity();
    return std::sqrt(2.0f * Dd.cwiseProduct(Dd).sum());
}

/// The deviatoric strain rate D' (symmetric).
inline Mat3f deviatoric_strain_rate(const Mat3f& grad) {
    const Mat3f D = 0.5f * (grad + grad.transpose());
    return D - (D.trace() / 3.0f) * Mat3f::Identity();
}

/// One neighbour's term of the velocity gradient (grad v)_i = sum_j V_j (v_j - v_i) (x) grad_i
/// W_ij with grad_i W_ij = F r_ij, r_ij = x_i - x_j: G += (V_j F) (v_j - v_i) r_ij^T.
inline void add_gradient_term(Mat3f& G, float VjF, const Vec3f& dv, const Vec3f& rij) {
    G.noalias() += (VjF * dv) * rij.transpose();
}

/// The velocity a wall (boundary or block) particle with velocity v_wall shows fluid particle i
/// in the no-slip treatment: 2 v_wall - v_i, mirrored about the wall's own velocity.
inline Vec3f ghost_velocity(const Vec3f& vi, const Vec3f& v_wall) {
    return 2.0f * v_wall - vi;
}

/// Morris viscous acceleration on i from j: m_j (eta_i + eta_j) / (rho_i rho_j)
/// (r_ij . grad_i W_ij) / (r^2 + eps^2) v_ij, with r_ij . grad_i W_ij = F r^2. Antisymmetric in
/// i, j to the last bit. morris_factor is the scalar in front of v_ij.
inline float morris_factor(float mj, float eta_i, float eta_j, float rho_i, float rho_j, float F,
                           float r2, float eps2) {
    return mj * (eta_i + eta_j) / (rho_i * rho_j) * F * r2 / (r2 + eps2);
}
inline Vec3f morris_term(float mj, float eta_i, float eta_j, float rho_i, float rho_j, float F,
                         float r2, float eps2, const Vec3f& vij) {
    return morris_factor(mj, eta_i, eta_j, rho_i, rho_j, F, r2, eps2) * vij;
}

/// The no-slip viscous term on fluid particle i from a wall (boundary or block) particle w, as
/// hbp's pair loops see it: the Morris term with eta_i on both sides and the ghost velocity
/// 2 v_w - v_i; F = WendlandC2::grad_factor<float>(sqrt(r2)). blocks.fluid subtracts it from w
/// (its reaction), and force_batch (hbp_batch.hpp) adds the same bits to i.
inline Vec3f morris_wall_term(float mj, float eta_i, float rho_i, float rho_w, float F, float r2,
                              float eps2, const Vec3f& vi, const Vec3f& vw) {
    return morris_term(mj, eta_i, eta_i, rho_i, rho_w, F, r2, eps2, vi - ghost_velocity(vi, vw));
}

/// Symmetric tensor stored as its 6 distinct components (xx, yy, zz, xy, xz, yz).
struct Sym6 {
    float c[6];
    static Sym6 from(const Mat3f& m) {
        return {{m(0, 0), m(1, 1), m(2, 2), m(0, 1), m(0, 2), m(1, 2)}};
    }
    Vec3f dot(const Vec3f& v) const {
        return {c[0] * v[0] + c[3] * v[1] + c[4] * v[2], c[3] * v[0] + c[1] * v[1] + c[5] * v[2],
                c[4] * v[0] + c[5] * v[1] + c[2] * v[2]};
    }
};

/// Stress-divergence acceleration on i from j: m_j (tau_i / rho_i^2 + tau_j / rho_j^2) . grad_i
/// W_ij, grad_i W_ij = F r_ij.
inline Vec3f stress_term(float mj, const Sym6& ti, const Sym6& tj, float rho_i, float rho_j,
                         float F, const Vec3f& rij) {
    const Vec3f g = F * rij;
    return mj * (ti.dot(g) / (rho_i * rho_i) + tj.dot(g) / (rho_j * rho_j));
}

} // namespace sabo
