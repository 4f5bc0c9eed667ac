// The modified dynamic boundary condition (mDBC, English et al. 2022; PHYSICS.md §2): a wall
// particle b takes its density from a ghost node g, b mirrored across the wall's surface into
// the fluid. At g the fluid's density and its gradient come from a first-order corrected
// interpolation over the fluid neighbours (Liu & Liu 2006): with u_j = x_j - x_g, the Taylor
// expansion rho_j = rho_g + u_j . grad rho_g, multiplied by V_j W_gj and by V_j grad_g W_gj and
// summed over the neighbours (V_j = m / rho_j, so V_j rho_j = m), gives the 4 x 4 system
//
//   [ sum V W          sum V W u^T          ] [ rho_g      ]   [ sum m W      ]
//   [ sum V grad W     sum V grad W (x) u   ] [ grad rho_g ] = [ sum m grad W ]
//
// and then rho_b = rho_g + (x_b - x_g) . grad rho_g. Where the matrix is near singular (a ghost
// with few fluid neighbours: a free surface, a thin film), the Shepard value
// sum m W / sum V W stands in for rho_g and the gradient is dropped; with no fluid neighbour at
// all the wall takes rho0. The wall's density is never below rho0 (the DBC clamp). With the
// penetration control (mdbc_wall_velocity) a wall moves towards fluid that approaches it.
//
// Header-only, so that the unit tests evaluate exactly what the boundary module does.
#pragma once
#include "core/types.hpp"
#include "neighbor/kernel.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cstdint>
#include <span>

namespace sabo {

/// The sums of one ghost node, in double (the 4 x 4 solve needs more than float's digits when
/// the ghost sees a truncated support).
struct MdbcSums {
    Eigen::Matrix4d a = Eigen::Matrix4d::Zero();
    Eigen::Vector4d b = Eigen::Vector4d::Zero();
    int neighbours = 0;

    /// One fluid neighbour j: dx = x_g - x_j, w = W(|dx|), f = F(|dx|) (grad_g W = f dx),
    /// volume V_j = m / rho_j, mass m.
    void add(const Vec3d& dx, double w, double f, double volume, double mass) {
        const Vec3d u = -dx; // x_j - x_g
        const Vec3d g = f * dx;
        a(0, 0) += volume * w;
        for (int k = 0; k < 3; ++k) {
            a(0, k + 1) += volume * w * u[k];
            a(k + 1, 0) += volume * g[k];
            for (int l = 0; l < 3; ++l)
                a(k + 1, l + 1) += volume * g[k] * u[l];
        }
        b[0] += mass * w;
        for (int k = 0; k < 3; ++k)
            b[k + 1] += mass * g[k];
        ++neighbours;
    }
};

/// How a wall particle's density was found.
enum class MdbcHow : std::uint8_t { corrected, shepard, none };

struct MdbcDensity {
    double rho = 0;
    MdbcHow how = MdbcHow::none;
};

/// The default bound on |det A| below which the corrected value gives way to Shepard's: with a
/// full support A is the identity (det 1); DualSPHysics uses the same 1e-3.
inline constexpr double kMdbcDetMin = 1e-3;

/// rho_b from a ghost's sums; to_wall = x_b - x_g.
inline MdbcDensity mdbc_density(const MdbcSums& s, const Vec3d& to_wall, double rho0,
                                double det_min = kMdbcDetMin) {
    MdbcDensity d;
    if (s.neighbours == 0 || !(s.a(0, 0) > 0)) {
        d.rho = rho0;
        return d;
    }
    const double det = s.a.determinant();
    if (std::abs(det) >= det_min) {
        const Eigen::Vector4d y = s.a.inverse() * s.b;
        d.rho = y[0] + to_wall.dot(y.tail<3>());
        d.how = MdbcHow::corrected;
    } else {
        d.rho = s.b[0] / s.a(0, 0);
        d.how = MdbcHow::shepard;
    }
    d.rho = std::max(d.rho, rho0);
    return d;
}

/// The penetration control's wall velocity: with u the fluid's velocity at the ghost and the
/// ghost's offset from the wall (into the fluid), fluid approaching the wall (u . n < 0, n the
/// unit offset) sees the wall move towards it at the mirrored normal speed, -(u . n) n, so that
/// the pair's relative normal velocity doubles in the continuity and artificial-viscosity
/// terms: the fluid's density, and with it the repulsion, build up twice as fast as against a
/// wall at rest (the normal part of mDBC's no-slip mirror v_b = 2 v_wall - v_g). Fluid moving
/// along or away from the wall sees it at rest.
inline Vec3d mdbc_wall_velocity(const Vec3d& u, const Vec3d& to_ghost) {
    const double len = to_ghost.norm();
    if (!(len > 0))
        return Vec3d::Zero();
    const Vec3d n = to_ghost / len;
    const double un = u.dot(n);
    return un < 0 ? Vec3d(-un * n) : Vec3d::Zero();
}

class CellList;

struct MdbcParams {
    WendlandC2 kernel;
    double mass = 0, rho0 = 1000;
    double eos_B = 0, eos_gamma = 7; ///< the EOS of sph.eos (eos_pressure)
    double det_min = kMdbcDetMin;
    bool penetration = true; ///< the walls' velocity from the approach (mdbc_wall_velocity)
};

/// The boundary.mdbc node's loop: for every wall particle (kind boundary) its ghost's sums over
/// the fluid in the cells around the ghost (with the pair loops' float separations: the
/// ghost's offset in its cell against the particles'), its density, its pressure from the EOS
/// and a zero density rate. Each particle writes only its own values and sums its neighbours in
/// the cell list's order: the same bits for any thread count. Returns how many densities were
/// corrected and how many took Shepard's value.
std::array<std::uint64_t, 2> mdbc_walls(const CellList& cl, std::span<const Vec3d> pos,
                                        std::span<const std::uint8_t> kind,
                                        std::span<const Vec3f> ghost, std::span<float> rho,
                                        std::span<float> pressure, std::span<float> drho,
                                        std::span<Vec3f> vel, const MdbcParams& prm);

} // namespace sabo
