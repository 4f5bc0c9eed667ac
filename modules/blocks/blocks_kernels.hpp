// The blocks module's pair kernels (blocks.cpp wires them into its nodes), on the neighbour
// drivers of neighbor/pair_loop.hpp:
// - FluidKernel (blocks.fluid): the fluid's force on each block particle (and, with
//   [blocks] wall_force, on each wall particle), pressure + artificial viscosity (+ the HBP
//   no-slip wall term), each pair exactly minus what sph.forces / hbp.forces give the fluid
//   particle;
// - FluidViscousKernel (blocks.fluid_viscous, implicit viscosity): the viscous part of it with
//   the fluid's solved velocity;
// - ContactKernel (blocks.contacts): the contact candidates of each surface particle.
// They see the module only as a FluidSetup, or the body table and contact tables, so a test
// can run them on a cell list of its own.
#pragma once
#include "blocks/block_system.hpp"
#include "blocks/contact_table.hpp"
#include "hbp/rheology.hpp"
#include "sph/sph.hpp"

#include <optional>
#include <span>
#include <string>
#include <vector>

namespace sabo::blocks {

/// What the fluid kernels need of the module's set-up.
struct FluidSetup {
    SphConst sph;              ///< the pair constants of sph.forces (pressure + viscosity terms)
    WendlandC2 kernel;         ///< for the viscous term's gradient factor
    double mass = 0;           ///< fluid particle mass rho0 dp^3
    double eta2 = 0;           ///< hbp's regularisation eps^2 of the Morris term
    bool viscous_walls = true; ///< hbp's no-slip walls: boundary particles feel the viscous term
    bool wall_force = false;   ///< [blocks] wall_force: wall particles get the force too
    float support2 = 0;        ///< the cut-off test of sph.forces and hbp.forces: (2h)^2 in float

    FluidSetup() = default;
    FluidSetup(const SphParams& p, double eta2_, bool viscous_walls_, bool wall_force_)
        : sph(p, WendlandC2(p.h)), kernel(p.h), mass(p.mass), eta2(eta2_),
          viscous_walls(viscous_walls_), wall_force(wall_force_),
          support2(static_cast<float>(kernel.support() * kernel.support())) {}
};

/// What the fluid kernels share: the solid particles they visit (the block particles, and
/// with wall_force the wall particles too) and their fluid neighbours.
struct SolidSide {
    const FluidSetup& s;
    std::span<const std::uint8_t> kind;
    std::span<const Index> slots; ///< blocks.slots: the block particles
    /// The block particles alone, unless the walls' force is wanted too.
    std::optional<std::span<const Index>> subset() const {
        if (s.wall_force)
            return std::nullopt;
        return slots;
    }
    bool active(Index i) const { return kind[i] == kBlock || (s.wall_force && kind[i] == kWall); }
    bool fluid_only(Index) const { return true; }
};

struct FluidKernel : SolidSide {
    std::span<const Vec3f> vel;
    std::span<const float> rho, pres;
    std::span<const float> eta; ///< the fluid's viscosity; empty: no viscous term here
    std::span<Vec3f> force;
    using Acc = Vec3f;
    /// dx and r2 bit for bit as sph.forces sees the pair (from the other side).
    static constexpr bool kCellOffsets = true;
    void begin(Index, Acc& a) const { a.setZero(); }
    void pair(Index k, Index j, const Vec3d& dx, double r2, Acc& a) const {
        const float r2f = static_cast<float>(r2); // exact: the pair loop's float r2
        // The same cut-off test as the fluid side's nodes, so no pair counts on one side.
        if (!(r2f < s.support2))
            return;
        // Exactly minus sph.forces' pressure + AV term on j from k.
        a += sph_solid_term(s.sph, dx.cast<float>(), r2f, vel[k], vel[j], rho[k], rho[j], pres[k],
                            pres[j]);
        if (!eta.empty() && (kind[k] == kBlock || s.viscous_walls)) {
            // Exactly minus hbp.forces' no-slip wall term on j (Morris form with j's
            // viscosity on both sides and the ghost velocity of k).
            const float Fw = s.kernel.grad_factor(std::sqrt(r2f));
            a -= morris_wall_term(static_cast<float>(s.mass), eta[j], rho[j], rho[k], Fw, r2f,
                                  static_cast<float>(s.eta2), vel[j], vel[k]);
        }
    }
    /// The force is m_k = rho0 dp^3 (the fluid particle mass, PHYSICS.md §4) times the sum.
    void end(Index k, const Acc& a) const { force[k] = static_cast<float>(s.mass) * a; }
};

/// blocks.fluid_viscous (implicit viscosity): minus the no-slip wall term that the implicit
/// solve gave fluid particle j from k, with j's solved velocity (viscous_velocity), added to
/// the pressure force blocks.fluid left in fluid_force.
struct FluidViscousKernel : SolidSide {
    std::span<const Vec3f> vel, vvel;
    std::span<const float> rho, eta;
    std::span<Vec3f> force;
    using Acc = Vec3f;
    static constexpr bool kCellOffsets = true;
    void begin(Index, Acc& a) const { a.setZero(); }
    void pair(Index k, Index j, const Vec3d&, double r2, Acc& a) const {
        const float r2f = static_cast<float>(r2);
        if (!(r2f < s.support2) || !(kind[k] == kBlock || s.viscous_walls))
            return;
        const float Fw = s.kernel.grad_factor(std::sqrt(r2f));
        a -= morris_wall_term(static_cast<float>(s.mass), eta[j], rho[j], rho[k], Fw, r2f,
                              static_cast<float>(s.eta2), vvel[j], vel[k]);
    }
    void end(Index k, const Acc& a) const { force[k] += static_cast<float>(s.mass) * a; }
};

/// blocks.contacts: every wall or other-block particle within sqrt(3) dp of a surface block
/// particle becomes a candidate (with its geometry and relative velocity at the bodies' state);
/// without the sub-cycle only the engaged ones (touching, or closing in) are kept.
struct ContactKernel {
    const std::vector<Body>& bodies;
    ContactTables& ct;
    std::span<const std::uint8_t> kind;
    std::span<const ParticleId> id;
    std::span<const std::int32_t> bid, slot;
    std::span<const Vec3d> arm;
    std::span<const Vec3f> normal;
    std::span<const Vec3d> pos;
    double dp;
    bool subcycle;                ///< keep every pair in reach, with what a sub-step needs
    std::span<const Index> slots; ///< blocks.slots: the block particles
    double r2max = 3.0 * dp * dp * (1 + 1e-9);
    struct Acc {};
    /// Only block particles make contacts.
    std::optional<std::span<const Index>> subset() const { return slots; }
    bool active(Index i) const { return kind[i] == kBlock && ct.surface[slot[i]]; }
    double radius2() const { return r2max; }
    bool fluid_only(Index) const { return false; }
    void begin(Index i, Acc&) const { ct.ncand[slot[i]] = 0; }
    void pair(Index k, Index l, const Vec3d& dx, double r2, Acc&) const {
        if (r2 >= r2max || kind[l] == kFluid || (kind[l] != kWall && kind[l] != kBlock))
            return;
        const int A = bid[k];
        const Body& a = bodies[A];
        const Vec3d vk = a.V + a.omega.cross(arm[k]);
        Candidate cd;
        cd.partner_id = id[l];
        if (kind[l] == kWall) {
            cd.body = -1;
            cd.g = wall_contact(dx, normal[l].cast<double>(), dp);
            cd.v = vk;
        } else {
            const int B = bid[l];
            if (B == A)
                return;
            cd.body = B;
            cd.g = block_contact(dx, ct.frames[std::min(A, B)], dp);
            const Body& b = bodies[B];
            cd.v = vk - (b.V + b.omega.cross(arm[l]));
        }
        // The sub-cycle keeps every pair within reach: it may touch within the step.
        cd.active = cd.engaged();
        if (!cd.active && !subcycle)
            return;
        if (subcycle) {
            cd.partner = l;
            const Vec3d xl = cd.body < 0 ? pos[l] : Vec3d(bodies[cd.body].R + arm[l]);
            if (cd.body >= 0)
                cd.partner_slot = static_cast<std::uint32_t>(slot[l]);
            cd.shift = dx - ((a.R + arm[k]) - xl);
        }
        const std::uint32_t s = slot[k];
        if (ct.ncand[s] >= kMaxContacts)
            throw Error("blocks: particle " + std::to_string(id[k]) + " has more than " +
                        std::to_string(kMaxContacts) + " contacts (overlapping structures?)");
        ct.cand[ct.at(s, ct.ncand[s]++)] = cd;
    }
    void end(Index, const Acc&) const {}
};

} // namespace sabo::blocks
