// The HBP pair terms on the batched SIMD pair driver (gather_batched, neighbor/pair_loop.hpp):
// the velocity gradient of hbp.strain_rate, with the implicit system's geometric factors, and
// the viscous acceleration of hbp.forces. As in sph_batch (sph/sph.hpp), the inner loop runs
// over NeighborBatch::kLanes neighbours at once and the compiler turns it into one SIMD
// instruction per operation; each lane sums its own neighbours and the lanes are reduced in a
// fixed order, so a particle's sums depend on its neighbour list only, not on the threads.
// The padding entries of a part (j = i, zero separation) add exactly zero to every term.
// Header-only, so that the unit tests evaluate exactly what the module does.
#pragma once
#include "hbp/rheology.hpp"
#include "neighbor/kernel.hpp"
#include "neighbor/pair_loop.hpp"

#include <cstdint>

namespace sabo {

/// The float constants of the HBP pair terms.
struct HbpConst {
    float mass = 1;            ///< particle mass
    float eta2 = 0;            ///< the Morris regularisation eps^2 = 0.01 h^2
    float inv_h = 1, f_coef = 0; ///< of the Wendland C2 gradient factor
    HbpConst() = default;
    HbpConst(double mass_, double h, const WendlandC2& w)
        : mass(float(mass_)), eta2(float(0.01 * h * h)), inv_h(float(w.inv_h)),
          f_coef(float(w.f_coef)) {}
};

/// F of grad_i W_ij = F r_ij from r^2: bit for bit WendlandC2::grad_factor<float> of sqrt(r^2),
/// which blocks.fluid uses for the reaction.
inline float hbp_grad_factor(const HbpConst& c, float r2) {
    return wendland_grad_factor_r2(c.f_coef, c.inv_h, r2);
}

/// The velocity gradient's lane sums, and the no-slip walls' sums of the implicit solve.
struct StrainLanes {
    static constexpr int L = NeighborBatch::kLanes;
    alignas(32) float G[9][L];   ///< (grad v)_rc, row-major
    alignas(32) float wg[L];     ///< sum_w g_iw / rho_w
    alignas(32) float wgv[3][L]; ///< sum_w g_iw v_w / rho_w
    void clear() {
        for (int l = 0; l < L; ++l) {
            for (auto& g : G)
                g[l] = 0.0f;
            wg[l] = wgv[0][l] = wgv[1][l] = wgv[2][l] = 0.0f;
        }
    }
    Mat3f grad() const {
        Mat3f m;
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c)
                m(r, c) = lane_sum(G[3 * r + c]);
        return m;
    }
    float wall_g() const { return lane_sum(wg); }
    Vec3f wall_gv() const { return {lane_sum(wgv[0]), lane_sum(wgv[1]), lane_sum(wgv[2])}; }
};

/// Fluid particle i as the HBP pair terms see it.
struct HbpSelf {
    float vx, vy, vz, rho, eta, p;
    const float* stress = nullptr; ///< its 6 deviatoric stress components (stress form)
};

/// The neighbours' state, indexed by particle.
struct HbpNeighbours {
    const float* vel;             ///< 3 floats each
    const float* rho;
    const float* eta = nullptr;   ///< hbp.forces
    const float* p = nullptr;     ///< hbp.forces with the Coulomb base
    const float* stress = nullptr; ///< 6 floats each (stress form)
    const std::uint8_t* kind = nullptr; ///< wall parts with kRoute or kSkip
};

/// Which wall kinds a wall part's lanes route apart (see strain_batch and force_batch).
struct WallKinds {
    std::uint8_t skip = 0xff;  ///< adds nothing (a free-slip wall); 0xff: none
    std::uint8_t block = 0xff; ///< a rigid block: always no-slip, outside the basal treatment
};

/// The velocity-gradient terms of fluid particle i over one part of its NeighborBatch:
/// G += (V_j F) (v_j~ - v_i) r_ij^T, V_j = m / rho_j, with v_j~ = v_j for fluid neighbours
/// (kWall false, part 0) and the no-slip ghost velocity 2 v_j - v_i for walls (kWall, part 1).
/// kRows (the implicit solve): for a fluid part, each entry's geometric factor
/// g = -m F r^2 / (r^2 + eps^2) goes to g_out[k] (k as in the part; the same r^2 from both
/// sides gives g_ij = g_ji to the bit); for a wall part, sum_w g / rho_w and sum_w g v_w / rho_w
/// go to the lanes; col_out[k] = compact[j] (the neighbour's row) for a fluid part. kSkip: wall
/// lanes of kind wk.skip add nothing.
template <bool kWall, bool kRows, bool kSkip = false>
inline void strain_batch(const HbpConst& c, const HbpSelf& si, const NeighborBatch::Part& part,
                         const HbpNeighbours& nb, WallKinds wk, StrainLanes& acc,
                         float* g_out = nullptr, const std::uint32_t* compact = nullptr,
                         std::uint32_t* col_out = nullptr) {
    constexpr int L = NeighborBatch::kLanes;
    for (int k0 = 0; k0 < part.n; k0 += L) {
#pragma GCC ivdep
        for (int l = 0; l < L; ++l) {
            const int k = k0 + l;
            const Index j = part.j[k];
            const float dx = part.dx[k], dy = part.dy[k], dz = part.dz[k], r2 = part.r2[k];
            const float F = hbp_grad_factor(c, r2);
            const float vjx = nb.vel[3 * j], vjy = nb.vel[3 * j + 1], vjz = nb.vel[3 * j + 2];
            float ux, uy, uz; // v_j~ - v_i
            if constexpr (kWall) {
                ux = (2.0f * vjx - si.vx) - si.vx;
                uy = (2.0f * vjy - si.vy) - si.vy;
                uz = (2.0f * vjz - si.vz) - si.vz;
            } else {
                ux = vjx - si.vx;
                uy = vjy - si.vy;
                uz = vjz - si.vz;
            }
            float VjF = c.mass / nb.rho[j] * F;
            bool keep = true;
            if constexpr (kSkip)
                keep = nb.kind[j] != wk.skip;
            VjF = keep ? VjF : 0.0f;
            const float a0 = VjF * ux, a1 = VjF * uy, a2 = VjF * uz;
            acc.G[0][l] += a0 * dx;
            acc.G[1][l] += a0 * dy;
            acc.G[2][l] += a0 * dz;
            acc.G[3][l] += a1 * dx;
            acc.G[4][l] += a1 * dy;
            acc.G[5][l] += a1 * dz;
            acc.G[6][l] += a2 * dx;
            acc.G[7][l] += a2 * dy;
            acc.G[8][l] += a2 * dz;
            if constexpr (kRows) {
                const float g = -c.mass * F * r2 / (r2 + c.eta2);
                if constexpr (kWall) {
                    const float gw = keep ? g / nb.rho[j] : 0.0f;
                    acc.wg[l] += gw;
                    acc.wgv[0][l] += gw * vjx;
                    acc.wgv[1][l] += gw * vjy;
                    acc.wgv[2][l] += gw * vjz;
                } else {
                    g_out[k] = g;
                    col_out[k] = compact[j];
                }
            }
        }
    }
}

/// The viscous acceleration's lane sums: from fluid neighbours and blocks (visc), from boundary
/// walls (wall, kept apart for the Coulomb base) and the walls' pressure force (wn).
struct ForceLanes {
    static constexpr int L = NeighborBatch::kLanes;
    alignas(32) float visc[3][L], wall[3][L], wn[3][L];
    void clear() {
        for (int l = 0; l < L; ++l)
            for (int d = 0; d < 3; ++d)
                visc[d][l] = wall[d][l] = wn[d][l] = 0.0f;
    }
    static Vec3f sum(const float (&v)[3][L]) {
        return {lane_sum(v[0]), lane_sum(v[1]), lane_sum(v[2])};
    }
};

/// The viscous acceleration of fluid particle i over one part of its NeighborBatch.
/// Fluid neighbours (kWall false): the Morris term m (eta_i + eta_j) / (rho_i rho_j) F r^2 /
/// (r^2 + eps^2) v_ij, or with kStress the stress divergence m (tau_i / rho_i^2 + tau_j /
/// rho_j^2) . F r_ij. Walls (kWall): the Morris term with eta_i on both sides and the ghost
/// velocity (also in the stress form: the no-slip traction comes from the ghost velocity), each
/// pair term to the bit what blocks.fluid subtracts as its reaction. kRoute (the Coulomb base):
/// boundary walls go to `wall`, with their pressure force from compressed pairs to `wn`; blocks
/// (kind wk.block) to `visc`. Without kRoute every wall term goes to `visc`. kSkip as in
/// strain_batch.
template <bool kWall, bool kStress, bool kRoute, bool kSkip = false>
inline void force_batch(const HbpConst& c, const HbpSelf& si, const NeighborBatch::Part& part,
                        const HbpNeighbours& nb, WallKinds wk, ForceLanes& acc) {
    constexpr int L = NeighborBatch::kLanes;
    for (int k0 = 0; k0 < part.n; k0 += L) {
#pragma GCC ivdep
        for (int l = 0; l < L; ++l) {
            const int k = k0 + l;
            const Index j = part.j[k];
            const float dx = part.dx[k], dy = part.dy[k], dz = part.dz[k], r2 = part.r2[k];
            const float F = hbp_grad_factor(c, r2);
            const float rhoj = nb.rho[j];
            const float vjx = nb.vel[3 * j], vjy = nb.vel[3 * j + 1], vjz = nb.vel[3 * j + 2];
            float fx, fy, fz;
            if constexpr (kWall) {
                const float s =
                    morris_factor(c.mass, si.eta, si.eta, si.rho, rhoj, F, r2, c.eta2);
                fx = s * (si.vx - (2.0f * vjx - si.vx));
                fy = s * (si.vy - (2.0f * vjy - si.vy));
                fz = s * (si.vz - (2.0f * vjz - si.vz));
            } else if constexpr (kStress) {
                const float* ti = si.stress;
                const float* tj = nb.stress + 6 * j;
                const float gx = F * dx, gy = F * dy, gz = F * dz;
                const float ri2 = si.rho * si.rho, rj2 = rhoj * rhoj;
                // Sym6::dot, component by component, in its order.
                fx = c.mass * ((ti[0] * gx + ti[3] * gy + ti[4] * gz) / ri2 +
                               (tj[0] * gx + tj[3] * gy + tj[4] * gz) / rj2);
                fy = c.mass * ((ti[3] * gx + ti[1] * gy + ti[5] * gz) / ri2 +
                               (tj[3] * gx + tj[1] * gy + tj[5] * gz) / rj2);
                fz = c.mass * ((ti[4] * gx + ti[5] * gy + ti[2] * gz) / ri2 +
                               (tj[4] * gx + tj[5] * gy + tj[2] * gz) / rj2);
            } else {
                const float s = morris_factor(c.mass, si.eta, nb.eta[j], si.rho, rhoj, F, r2, c.eta2);
                fx = s * (si.vx - vjx);
                fy = s * (si.vy - vjy);
                fz = s * (si.vz - vjz);
            }
            if constexpr (kSkip) {
                const bool keep = nb.kind[j] != wk.skip;
                fx = keep ? fx : 0.0f;
                fy = keep ? fy : 0.0f;
                fz = keep ? fz : 0.0f;
            }
            if constexpr (kWall && kRoute) {
                const bool block = nb.kind[j] == wk.block;
                acc.visc[0][l] += block ? fx : 0.0f;
                acc.visc[1][l] += block ? fy : 0.0f;
                acc.visc[2][l] += block ? fz : 0.0f;
                acc.wall[0][l] += block ? 0.0f : fx;
                acc.wall[1][l] += block ? 0.0f : fy;
                acc.wall[2][l] += block ? 0.0f : fz;
                // The wall's pressure force on i, from compressed pairs only: tension gives no
                // friction.
                const float pp = si.p + nb.p[j];
                bool press = !block && pp > 0;
                if constexpr (kSkip)
                    press = press && nb.kind[j] != wk.skip;
                const float w = press ? c.mass * pp / (si.rho * rhoj) * F : 0.0f;
                acc.wn[0][l] -= w * dx;
                acc.wn[1][l] -= w * dy;
                acc.wn[2][l] -= w * dz;
            } else {
                acc.visc[0][l] += fx;
                acc.visc[1][l] += fy;
                acc.visc[2][l] += fz;
            }
        }
    }
}

} // namespace sabo
