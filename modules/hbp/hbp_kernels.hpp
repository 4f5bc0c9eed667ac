// The HBP module's pair kernels (hbp.cpp wires them into its nodes): hbp.strain_rate's (the
// velocity gradient, |gd|, eta, and with implicit viscosity the viscous system's rows) and
// hbp.forces' (the Morris or stress-divergence viscous term, the Coulomb base), on the batched
// SIMD driver (neighbor/pair_loop.hpp) with the pair terms of hbp_batch.hpp. They see the
// module's set-up only as a KernelSetup, so a test can run them on a cell list of its own.
#pragma once
#include "hbp/hbp_batch.hpp"
#include "hbp/rheology.hpp"
#include "hbp/viscous_solver.hpp"
#include "neighbor/pair_loop.hpp"

#include <algorithm>
#include <span>
#include <vector>

namespace sabo::hbp {

inline constexpr auto kFluid = static_cast<std::uint8_t>(Kind::fluid);

enum class Basal { noslip, freeslip, coulomb };
enum class Form { morris, stress };

/// What the kernels need of the module's set-up.
struct KernelSetup {
    HbpConst consts;
    Rheology r;
    /// Free slip without blocks: only fluid neighbours (walls would add nothing).
    bool fluid_only = false;
    Basal basal = Basal::noslip;
    double mu_base = 0; ///< the Coulomb base's friction coefficient
};

/// The neighbour state the pair terms need (hbp_batch.hpp).
inline HbpNeighbours neighbours(std::span<const std::uint8_t> kind, std::span<const Vec3f> vel,
                                std::span<const float> rho) {
    return {
        .vel = reinterpret_cast<const float*>(vel.data()), .rho = rho.data(), .kind = kind.data()};
}
/// Walls (boundary and block particles) show the fluid the no-slip ghost velocity
/// 2 v_wall - v_i. The basal treatment applies to boundary particles only (free slip drops
/// them); rigid blocks are always no-slip, so that their viscous force has an exact reaction
/// (blocks.fluid).
inline WallKinds wall_kinds(Basal basal) {
    WallKinds w;
    if (basal == Basal::freeslip)
        w.skip = static_cast<std::uint8_t>(Kind::boundary);
    w.block = static_cast<std::uint8_t>(Kind::block);
    return w;
}

/// A viscous-system row while it is built: the neighbours' compact indices and the
/// geometric factors g = -m F r^2 / (r^2 + eps^2).
struct RowBuffer {
    std::vector<std::uint32_t> col;
    std::vector<float> g;
    std::size_t n = 0;
    /// Room for `more` entries after the n already there.
    void reserve_more(std::size_t more) {
        if (col.size() < n + more) {
            col.resize(2 * (n + more));
            g.resize(2 * (n + more));
        }
    }
};

/// hbp.strain_rate on the batched driver: the velocity gradient (strain_batch), |gd| and eta;
/// with Implicit also the viscous system's row of i and its walls' ghost terms.
template <bool Implicit> struct StrainKernel {
    const KernelSetup& m;
    std::span<const std::uint8_t> kind;
    std::span<const Vec3f> vel;
    std::span<const float> rho, pres;
    std::span<float> eta, gd;
    std::span<Sym6> stress; ///< empty for the Morris form
    float support2;
    ViscousSystem* sys = nullptr; ///< the rows to fill (implicit)
    HbpNeighbours nb;
    WallKinds wk;
    struct Acc {
        StrainLanes lanes;
        RowBuffer* row = nullptr;
    };
    bool active(Index i) const { return kind[i] == kFluid; }
    /// Free slip drops wall neighbours, which is the same as giving them the ghost velocity
    /// v_i (no contribution to the gradient).
    bool fluid_only(Index) const { return m.fluid_only; }
    float radius2() const { return support2; }
    void begin(Index, Acc& a) const {
        a.lanes.clear();
        if constexpr (Implicit) {
            static thread_local RowBuffer row;
            row.n = 0;
            a.row = &row;
        }
    }
    void batch(Index i, Acc& a, const NeighborBatch::Part& part, int which) const {
        const Vec3f& v = vel[i];
        const HbpSelf si{v.x(), v.y(), v.z(), rho[i], 0.0f, 0.0f};
        if (which == 1) {
            if (wk.skip != 0xff)
                strain_batch<true, Implicit, true>(m.consts, si, part, nb, wk, a.lanes);
            else
                strain_batch<true, Implicit>(m.consts, si, part, nb, wk, a.lanes);
            return;
        }
        if constexpr (Implicit) {
            RowBuffer& row = *a.row;
            row.reserve_more(part.n);
            strain_batch<false, true>(m.consts, si, part, nb, wk, a.lanes, row.g.data() + row.n,
                                      sys->compact.data(), row.col.data() + row.n);
            int n = part.n; // the padding (j = i) ends the part
            while (n > 0 && part.j[n - 1] == i)
                --n;
            row.n += static_cast<std::size_t>(n);
        } else {
            strain_batch<false, false>(m.consts, si, part, nb, wk, a.lanes);
        }
    }
    void end(Index i, const Acc& a) const {
        const Mat3f G = a.lanes.grad();
        const float g = shear_rate(G);
        const double tau_y = m.r.yield_stress(pres.empty() ? 0.0 : double(pres[i]));
        const float e = static_cast<float>(m.r.viscosity(g, tau_y));
        gd[i] = g;
        eta[i] = e;
        if (!stress.empty())
            stress[i] = Sym6::from((2.0f * e) * deviatoric_strain_rate(G));
        if constexpr (Implicit) {
            // A wall's ghost term 2 k_iw (v_w - v_i) with k_iw = g_iw 2 eta_i / (rho_i rho_w).
            const std::uint32_t r = sys->compact[i];
            const double w = 4.0 * double(e) / double(rho[i]);
            sys->kdiag[r] = w * double(a.lanes.wall_g());
            sys->wall_rhs[r] = w * a.lanes.wall_gv().template cast<double>();
            const auto n = static_cast<std::uint32_t>(a.row->n);
            std::uint64_t at = 0;
            if (sys->place(r, n, at)) {
                std::copy_n(a.row->col.data(), n, sys->col.data() + at);
                std::copy_n(a.row->g.data(), n, sys->coef.data() + at);
            }
        }
    }
};

/// hbp.forces on the batched driver (force_batch): the viscous acceleration of fluid
/// particle i; with the Coulomb base the boundary walls' traction is capped at mu_base times
/// their normal force.
template <Form F> struct ForceKernel {
    const KernelSetup& m;
    std::span<const std::uint8_t> kind;
    std::span<const Vec3f> vel;
    std::span<const float> rho, pres, eta;
    std::span<const Sym6> stress;
    std::span<Vec3f> accel;
    float support2;
    HbpNeighbours nb;
    WallKinds wk;
    using Acc = ForceLanes;
    bool active(Index i) const { return kind[i] == kFluid; }
    bool fluid_only(Index) const { return m.fluid_only; }
    float radius2() const { return support2; }
    void begin(Index, Acc& a) const { a.clear(); }
    void batch(Index i, Acc& a, const NeighborBatch::Part& part, int which) const {
        const Vec3f& v = vel[i];
        const HbpSelf si{v.x(),
                         v.y(),
                         v.z(),
                         rho[i],
                         eta[i],
                         pres.empty() ? 0.0f : pres[i],
                         stress.empty() ? nullptr : stress[i].c};
        constexpr bool kStress = F == Form::stress;
        const HbpConst& c = m.consts;
        if (which == 0)
            force_batch<false, kStress, false>(c, si, part, nb, wk, a);
        else if (m.basal == Basal::coulomb)
            force_batch<true, kStress, true>(c, si, part, nb, wk, a);
        else if (wk.skip != 0xff)
            force_batch<true, kStress, false, true>(c, si, part, nb, wk, a);
        else
            force_batch<true, kStress, false>(c, si, part, nb, wk, a);
    }
    void end(Index i, const Acc& a) const {
        const Vec3f visc = ForceLanes::sum(a.visc);
        Vec3f wall = ForceLanes::sum(a.wall);
        if (m.basal == Basal::coulomb) {
            // Coulomb base: the tangential wall traction is at most mu_base times the
            // normal one; the fluid slips over the base beyond that.
            const Vec3f wn = ForceLanes::sum(a.wn);
            const float pn = wn.norm();
            if (pn > 0) {
                const Vec3f nrm = wn / pn;
                const Vec3f normal = nrm.dot(wall) * nrm;
                const Vec3f tang = wall - normal;
                const float t = tang.norm();
                const float lim = static_cast<float>(m.mu_base) * pn;
                wall = normal + (t > lim ? Vec3f(tang * (lim / t)) : tang);
            } else {
                wall.setZero(); // no contact pressure, no friction
            }
        }
        accel[i] += visc + wall;
    }
};

} // namespace sabo::hbp
