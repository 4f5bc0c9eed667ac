// The WCSPH core (PHYSICS.md §1): Wendland C2 kernel, continuity with δ-SPH density diffusion,
// Tait equation of state, momentum with Monaghan artificial viscosity, gravity; fluid fills.
#pragma once
#include "module/module.hpp"
#include "neighbor/kernel.hpp"

namespace sabo {

/// Parameters of the SPH pair interaction, shared by the force kernel and its tests.
struct SphParams {
    double dp = 0.01, h = 0.01, rho0 = 1000, c0 = 10, gamma = 7, B = 0;
    double mass = 1;
    double alpha_h = 0.1, beta_h = 0;
    double delta = 0.1;
    enum class Diffusion { none, molteni, fourtakas } diffusion = Diffusion::fourtakas;
    Vec3d gravity{0, 0, -9.81};
    /// The part of gravity that a hydrostatic pressure can balance: gravity without its
    /// components along periodic axes (there it is a driving body force, as in a periodic
    /// channel). Used by the hydrostatic initial density and by the Fourtakas correction.
    Vec3d g_hydro{0, 0, -9.81};
    double eta2() const { return 0.01 * h * h; }
};

/// The per-pair formulas of the fluid force pass for particle i (gather form). Also used by
/// unit tests to evaluate single pairs.
struct SphPairTerms {
    Vec3f accel = Vec3f::Zero(); ///< without gravity
    float drho = 0;              ///< continuity + diffusion
    float cv = 0;                ///< max |h v_ij.r_ij / (r^2 + eta^2)|
};

/// Pressure + Monaghan artificial viscosity of a pair: the acceleration of i from j is
/// -factor r_ij (r_ij = x_i - x_j). Every operand enters symmetrically (p_i + p_j, rho_i rho_j,
/// mu from (v_i - v_j).r_ij), so the factor is the same to the last bit seen from i or from j:
/// the pair's forces are exactly opposite. The fluid-solid coupling of the blocks relies on it.
inline float sph_momentum_factor(const SphParams& p, float F, float mu, float dot, float rhoi,
                                 float rhoj, float pi, float pj) {
    float visc = 0;
    if (dot < 0) // Monaghan: (-alpha c0 mu + beta mu^2) / rho_bar, rho_bar = (rho_i + rho_j) / 2
        visc = (static_cast<float>(p.beta_h) * mu - static_cast<float>(p.alpha_h * p.c0)) * mu *
               (2.0f / (rhoi + rhoj));
    const float pterm = (pi + pj) / (rhoi * rhoj);
    return static_cast<float>(p.mass) * (pterm + visc) * F;
}

/// The geometric terms of a pair as sph_pair computes them: F (grad_i W_ij = F r_ij), the
/// velocity projection dot = v_ij . r_ij and mu = h dot / (r^2 + eta^2).
struct SphPairGeometry {
    float F, dot, mu, inv_rr2;
};
inline SphPairGeometry sph_pair_geometry(const SphParams& p, const WendlandC2& w, const Vec3f& dxf,
                                         float r2f, const Vec3f& vi, const Vec3f& vj) {
    SphPairGeometry g;
    g.F = w.grad_factor(std::sqrt(r2f));
    g.dot = (vi - vj).dot(dxf);
    g.inv_rr2 = 1.0f / (r2f + static_cast<float>(p.eta2()));
    g.mu = static_cast<float>(p.h) * g.dot * g.inv_rr2;
    return g;
}

/// The pressure + artificial-viscosity term on a solid particle k (block or wall) from a fluid
/// neighbour j, dx = x_k - x_j: exactly minus what sph_pair adds to j's acceleration, to the
/// last bit (the force on k is m_k = rho0 dp^3 times it).
inline Vec3f sph_solid_term(const SphParams& p, const WendlandC2& w, const Vec3d& dx, double r2,
                            const Vec3f& vk, const Vec3f& vj, float rhok, float rhoj, float pk,
                            float pj) {
    const Vec3f dxf = dx.cast<float>();
    const auto g = sph_pair_geometry(p, w, dxf, static_cast<float>(r2), vk, vj);
    return -sph_momentum_factor(p, g.F, g.mu, g.dot, rhok, rhoj, pk, pj) * dxf;
}

/// Adds the contribution of neighbour j to particle i (gather form; the symmetric pair force
/// follows from evaluating it from both sides). Inline so that the accumulator stays in
/// registers inside the pair loop. j_fluid selects the delta-SPH term (fluid-fluid pairs only).
inline void sph_pair(const SphParams& p, const WendlandC2& w, const Vec3d& dx, double r2,
                     const Vec3f& vi, const Vec3f& vj, float rhoi, float rhoj, float pi, float pj,
                     bool i_fluid, bool j_fluid, SphPairTerms& o) {
    const float r2f = static_cast<float>(r2);
    const Vec3f dxf = dx.cast<float>();
    const auto [F, dot, mu, inv_rr2] = sph_pair_geometry(p, w, dxf, r2f, vi, vj);
    const float m = static_cast<float>(p.mass);
    const float inv_rhoj = 1.0f / rhoj;
    o.drho += m * rhoi * inv_rhoj * dot * F;
    o.cv = std::max(o.cv, std::abs(mu));
    if (!i_fluid)
        return; // boundary-like particles only need continuity
    o.accel -= sph_momentum_factor(p, F, mu, dot, rhoi, rhoj, pi, pj) * dxf;
    if (j_fluid && p.diffusion != SphParams::Diffusion::none) {
        float drho_h = 0;
        if (p.diffusion == SphParams::Diffusion::fourtakas) {
            // rho^H_ij = rho0 [(1 + x)^(1/gamma) - 1], x = rho0 (-g_h . r_ij) / B (= rho0 |g|
            // (z_i - z_j) / B for g along -z), by its binomial series to x^4: within a support
            // |x| is at most about 2 gamma |g| h / c0^2 ~ 1e-2, so the truncation (~x^5) is
            // below float round-off and the pair loop avoids a pow() per pair.
            const float x = static_cast<float>(-p.g_hydro.dot(dx) * p.rho0 / p.B);
            const float a = static_cast<float>(1.0 / p.gamma);
            const float series =
                x * (a + x * (a * (a - 1) / 2 + x * (a * (a - 1) * (a - 2) / 6 +
                                                     x * (a * (a - 1) * (a - 2) * (a - 3) / 24))));
            drho_h = static_cast<float>(p.rho0) * series;
        }
        const float coef = static_cast<float>(2.0 * p.delta * p.h * p.c0);
        o.drho += coef * ((rhoi - rhoj) + drho_h) * (F * r2f) * inv_rr2 * (m * inv_rhoj);
    }
}

/// Tait equation of state.
inline float tait_pressure(const SphParams& p, float rho) {
    return static_cast<float>(p.B * (std::pow(double(rho) / p.rho0, p.gamma) - 1.0));
}

} // namespace sabo
