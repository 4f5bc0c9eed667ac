// The WCSPH core (PHYSICS.md §1): Wendland C2 kernel, continuity with δ-SPH density diffusion,
// Tait equation of state, momentum with Monaghan artificial viscosity, gravity; fluid fills.
#pragma once
#include "module/module.hpp"
#include "neighbor/kernel.hpp"
#include "neighbor/pair_loop.hpp"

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

/// The sums of the fluid force pass for particle i.
struct SphPairTerms {
    Vec3f accel = Vec3f::Zero(); ///< without gravity
    float drho = 0;              ///< continuity + diffusion
    float cv = 0;                ///< max |h v_ij.r_ij / (r^2 + eta^2)|
};

/// The float constants of the pair terms, derived once from SphParams and the kernel. The
/// fluid's force node and the blocks' coupling node both evaluate pairs from these, so the
/// same operands give the same bits on both sides.
struct SphConst {
    float mass, h, eta2, inv_h, f_coef;
    float alpha_c0, beta;
    float delta_coef; ///< 2 delta h c0 (0 without diffusion)
    float gx, gy, gz; ///< -g_h rho0 / B: x = g . r_ij of the hydrostatic density difference
    float s1, s2, s3, s4, rho0; ///< binomial series of rho0 [(1 + x)^(1/gamma) - 1]
    SphConst() = default;
    SphConst(const SphParams& p, const WendlandC2& w)
        : mass(float(p.mass)), h(float(p.h)), eta2(float(p.eta2())), inv_h(float(w.inv_h)),
          f_coef(float(w.f_coef)), alpha_c0(float(p.alpha_h * p.c0)), beta(float(p.beta_h)),
          delta_coef(p.diffusion == SphParams::Diffusion::none ? 0.0f
                                                               : float(2 * p.delta * p.h * p.c0)),
          rho0(float(p.rho0)) {
        // Zero for Molteni's diffusion (no hydrostatic term) and for a user of the momentum terms
        // only (B = 0).
        const bool fourtakas = p.diffusion == SphParams::Diffusion::fourtakas;
        const double k = fourtakas && p.B > 0 ? p.rho0 / p.B : 0.0;
        gx = float(-p.g_hydro.x() * k);
        gy = float(-p.g_hydro.y() * k);
        gz = float(-p.g_hydro.z() * k);
        const double a = 1.0 / p.gamma;
        s1 = float(a);
        s2 = float(a * (a - 1) / 2);
        s3 = float(a * (a - 1) * (a - 2) / 6);
        s4 = float(a * (a - 1) * (a - 2) * (a - 3) / 24);
    }
};

/// F of the Wendland C2 kernel (grad_i W_ij = F r_ij) from r^2, in float.
inline float sph_grad_factor(const SphConst& c, float r2) {
    return wendland_grad_factor_r2(c.f_coef, c.inv_h, r2);
}

/// a . b in a fixed order, so every pair loop rounds it alike.
inline float sph_dot(float ax, float ay, float az, float bx, float by, float bz) {
    return (ax * bx + ay * by) + az * bz;
}

/// Pressure + Monaghan artificial viscosity of a pair: the acceleration of i from j is
/// -factor r_ij (r_ij = x_i - x_j). Every operand enters symmetrically (p_i + p_j, rho_i rho_j,
/// mu from (v_i - v_j).r_ij), so the factor is the same to the last bit seen from i or from j:
/// the pair's forces are exactly opposite. The fluid-solid coupling of the blocks relies on it.
inline float sph_momentum_factor(const SphConst& c, float F, float mu, float dot, float rhoi,
                                 float rhoj, float pi, float pj) {
    // Monaghan: (-alpha c0 mu + beta mu^2) / rho_bar, rho_bar = (rho_i + rho_j) / 2, approaching.
    const float av = (c.beta * mu - c.alpha_c0) * mu * (2.0f / (rhoi + rhoj));
    const float visc = dot < 0 ? av : 0.0f;
    const float pterm = (pi + pj) / (rhoi * rhoj);
    return c.mass * (pterm + visc) * F;
}

/// Lane-wise partial sums of one particle's pair terms (NeighborBatch::kLanes of each),
/// reduced in a fixed order: the result depends on the neighbour list only.
struct SphLanes {
    static constexpr int L = NeighborBatch::kLanes;
    alignas(32) float ax[L], ay[L], az[L], drho[L], cv[L];
    void clear() {
        for (int l = 0; l < L; ++l)
            ax[l] = ay[l] = az[l] = drho[l] = cv[l] = 0.0f;
    }
    static float sum(const float (&v)[L]) { return lane_sum(v); }
    SphPairTerms reduce() const {
        SphPairTerms t;
        t.accel = Vec3f(sum(ax), sum(ay), sum(az));
        t.drho = sum(drho);
        float m = cv[0];
        for (int l = 1; l < L; ++l)
            m = std::max(m, cv[l]);
        t.cv = m;
        return t;
    }
};

/// Particle i as the pair terms see it.
struct SphSelf {
    float vx, vy, vz, rho, p;
};
/// The neighbours' state, indexed by particle: velocity (3 floats each), density, pressure.
struct SphNeighbours {
    const float* vel;
    const float* rho;
    const float* p;
};

/// The pair terms of particle i over one part of its NeighborBatch (gather form; the symmetric
/// pair force follows from evaluating it from both sides). kMomentum: i is fluid (pressure and
/// viscosity; boundary-like particles only need continuity). kDiffusion: the neighbours are
/// fluid (delta-SPH). The inner loop runs over kLanes neighbours at once; the compiler turns it
/// into one SIMD instruction per operation.
template <bool kMomentum, bool kDiffusion>
inline void sph_batch(const SphConst& c, const SphSelf& si, const NeighborBatch::Part& part,
                      const SphNeighbours& nb, SphLanes& acc) {
    constexpr int L = NeighborBatch::kLanes;
    for (int k0 = 0; k0 < part.n; k0 += L) {
#pragma GCC ivdep
        for (int l = 0; l < L; ++l) {
            const int k = k0 + l;
            const Index j = part.j[k];
            const float dx = part.dx[k], dy = part.dy[k], dz = part.dz[k], r2 = part.r2[k];
            const float rhoj = nb.rho[j];
            const float F = sph_grad_factor(c, r2);
            const float dot = sph_dot(si.vx - nb.vel[3 * j], si.vy - nb.vel[3 * j + 1],
                                      si.vz - nb.vel[3 * j + 2], dx, dy, dz);
            const float inv_rr2 = 1.0f / (r2 + c.eta2);
            const float mu = c.h * dot * inv_rr2;
            const float inv_rhoj = 1.0f / rhoj;
            acc.drho[l] += c.mass * si.rho * inv_rhoj * dot * F;
            acc.cv[l] = std::max(acc.cv[l], std::abs(mu));
            if constexpr (kMomentum) {
                const float f = sph_momentum_factor(c, F, mu, dot, si.rho, rhoj, si.p, nb.p[j]);
                acc.ax[l] -= f * dx;
                acc.ay[l] -= f * dy;
                acc.az[l] -= f * dz;
            }
            if constexpr (kDiffusion) {
                // Fourtakas: rho^H_ij = rho0 [(1 + x)^(1/gamma) - 1], x = rho0 (-g_h . r_ij) / B,
                // by its binomial series to x^4: within a support |x| is at most about
                // 2 gamma |g| h / c0^2 ~ 1e-2, so the truncation (~x^5) is below float
                // round-off and the pair loop avoids a pow() per pair. Molteni: zero (the
                // g coefficients are zero then).
                const float x = sph_dot(c.gx, c.gy, c.gz, dx, dy, dz);
                const float drho_h = c.rho0 * (x * (c.s1 + x * (c.s2 + x * (c.s3 + x * c.s4))));
                acc.drho[l] += c.delta_coef * ((si.rho - rhoj) + drho_h) * (F * r2) * inv_rr2 *
                               (c.mass * inv_rhoj);
            }
        }
    }
}

/// The pair terms of one pair (i from j, dx = x_i - x_j in float), as the force node computes
/// them: for tests and for checks of a single interaction.
inline SphPairTerms sph_pair(const SphConst& c, const Vec3f& dx, const Vec3f& vi, const Vec3f& vj,
                             float rhoi, float rhoj, float pi, float pj, bool i_fluid,
                             bool j_fluid) {
    NeighborBatch::Part part;
    part.n = NeighborBatch::kLanes;
    const float v[6] = {vi.x(), vi.y(), vi.z(), vj.x(), vj.y(), vj.z()};
    const float rho[2] = {rhoi, rhoj}, p[2] = {pi, pj};
    for (int k = 0; k < part.n; ++k) { // j = 1 first, then padding (j = 0 = i, zero separation)
        part.j[k] = k == 0 ? 1 : 0;
        part.dx[k] = k == 0 ? dx.x() : 0.0f;
        part.dy[k] = k == 0 ? dx.y() : 0.0f;
        part.dz[k] = k == 0 ? dx.z() : 0.0f;
        part.r2[k] = k == 0 ? sph_dot(dx.x(), dx.y(), dx.z(), dx.x(), dx.y(), dx.z()) : 0.0f;
    }
    const SphSelf si{vi.x(), vi.y(), vi.z(), rhoi, pi};
    const SphNeighbours nb{v, rho, p};
    SphLanes acc;
    acc.clear();
    if (i_fluid && j_fluid)
        sph_batch<true, true>(c, si, part, nb, acc);
    else if (i_fluid)
        sph_batch<true, false>(c, si, part, nb, acc);
    else
        sph_batch<false, false>(c, si, part, nb, acc);
    return acc.reduce();
}

/// The pressure + artificial-viscosity term on a solid particle k (block or wall) from a fluid
/// neighbour j, dx = x_k - x_j (the float separation of the pair loops): exactly minus what
/// sph_batch adds to j's acceleration, to the last bit (the force on k is m_k = rho0 dp^3 times
/// it).
inline Vec3f sph_solid_term(const SphConst& c, const Vec3f& dx, float r2, const Vec3f& vk,
                            const Vec3f& vj, float rhok, float rhoj, float pk, float pj) {
    const float F = sph_grad_factor(c, r2);
    const float dot =
        sph_dot(vk.x() - vj.x(), vk.y() - vj.y(), vk.z() - vj.z(), dx.x(), dx.y(), dx.z());
    const float inv_rr2 = 1.0f / (r2 + c.eta2);
    const float mu = c.h * dot * inv_rr2;
    return -sph_momentum_factor(c, F, mu, dot, rhok, rhoj, pk, pj) * dx;
}

/// Tait equation of state.
inline float tait_pressure(const SphParams& p, float rho) {
    return static_cast<float>(p.B * (std::pow(double(rho) / p.rho0, p.gamma) - 1.0));
}

/// The equation of state as the sph.eos node evaluates it: gamma = 7 by float powers, any other
/// exponent by tait_pressure. B, rho0 and gamma are the run's parameters "eos_B", "rho0" and
/// "eos_gamma" (a module that sets a density, as mDBC walls do, gives them the same pressure).
inline float eos_pressure(double B, double rho0, double gamma, float rho) {
    if (gamma == 7.0) {
        const float x = static_cast<float>(rho * (1.0 / rho0));
        const float x2 = x * x, x3 = x2 * x;
        return static_cast<float>(B) * (x3 * x3 * x - 1.0f);
    }
    return static_cast<float>(B * (std::pow(double(rho) / rho0, gamma) - 1.0));
}

} // namespace sabo
