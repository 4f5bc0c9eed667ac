// The rigid motion of the blocks (blocks.sum and blocks.integrate, and the DEM sub-cycle's
// sub-steps): the bodies' initial mass properties and frame, the wrench per body summed over its
// particles, the external loads, the Newton-Euler predictor/corrector of the bodies (rigid.hpp)
// and the exact rigid motion of their particles; and the time-step limits that come from the
// bodies' motion.
#pragma once
#include "blocks/block_system.hpp"
#include "blocks/contact_table.hpp"

#include <array>
#include <optional>
#include <span>
#include <vector>

namespace sabo::blocks {

/// An external force on blocks: a [[load]] entry, or a structure's `load` (on each of its
/// blocks at their centres). F(t) = force + rate (t - start) from t = start, applied at a point
/// fixed in the block (default its centre), so an off-centre load also gives a torque.
struct LoadSpec {
    int structure = 0;
    std::optional<std::array<long, 3>> cell; ///< one block of the split grid, else all
    Vec3d force = Vec3d::Zero(), rate = Vec3d::Zero();
    double start = 0;
    std::optional<Vec3d> point; ///< world point at t = 0
};

/// A load resolved onto one body.
struct Load {
    int body = 0;
    Vec3d force = Vec3d::Zero(), rate = Vec3d::Zero();
    double start = 0;
    Vec3d offset = Vec3d::Zero(); ///< point of application, body frame

    Vec3d at(double t) const {
        return t >= start ? Vec3d(force + rate * (t - start)) : Vec3d(Vec3d::Zero());
    }
};

/// The loads on each body, once the bodies have their centre and frame.
std::vector<Load> resolve_loads(const std::vector<LoadSpec>& specs, const BlockSystem& sys);

/// The bodies' mass, principal frame and initial state from their particles (index: slot ->
/// store index); each block particle's arm (x - R) and body-frame offset, and its velocity.
void set_up_bodies(BlockSystem& sys, std::span<const Index> index, std::span<const Vec3d> pos,
                   std::span<Vec3d> offset, std::span<Vec3d> arm, std::span<Vec3f> vel);

/// blocks.sum: each body's force and torque about its centre, summed over its particles in
/// slot order (fixed, so the sums do not depend on the thread count), then the other sources
/// in registration order. ff: the fluid force per particle; ct.force, ct.wall: the contact
/// force per slot. set_wall: F_wall from these contacts (the sub-cycle sets its own mean).
void sum_wrench(const std::vector<Body>& bodies, std::vector<BodyWrench>& wrench,
                std::span<const Index> index, std::span<const Vec3f> ff, std::span<const Vec3d> arm,
                const ContactTables& ct, const std::vector<const SourceWrench*>& sources,
                bool set_wall);

/// Newton-Euler of the bodies with gravity and the external loads.
class BodyIntegrator {
public:
    Vec3d gravity = Vec3d::Zero();
    std::vector<Load> loads;
    /// Per body, the loads' force and torque at the latest rates (checkpointed with the module).
    std::vector<Vec3d> load_force, load_torque;

    /// One predictor (half of h from the state at its start, saved as the _n values) or
    /// corrector (h from the _n values) of every body, with the wrench F, T (without gravity
    /// and loads) and the loads at t_rates.
    void advance(std::vector<Body>& bodies, const std::vector<BodyWrench>& wrench, bool pred,
                 double h, double t_rates);
};

/// After a corrector: the maxima over the run of each body's displacement, speed,
/// acceleration and rotation.
void update_maxima(std::vector<Body>& bodies);

/// The block particles where their bodies put them (x = R + Q d, wrapped into the domain) with
/// the rigid velocity. A block is never dropped piecemeal like an escaping fluid particle:
/// one that leaves the domain stops the run (an error naming it and the time t).
void place_particles(const BlockSystem& sys, const std::vector<Body>& bodies,
                     std::span<const Index> index, std::span<const Vec3d> offset,
                     std::span<Vec3d> pos, std::span<Vec3f> vel, std::span<Vec3d> arm,
                     const Domain& domain, double t);

/// With the sub-cycle, the step limit that keeps the contact candidates valid: no block point
/// travels more than `travel` dp in a step (v dt + a dt^2 / 2, with the latest acceleration,
/// at least gravity's, and the spin's centripetal one), divided by C_CFL.
double travel_dt(const BlockSystem& sys, const std::vector<Body>& bodies, const Vec3d& gravity,
                 double travel, double cfl);

/// The contact limit of the first step, before any contact was seen: a block of mass M meeting
/// a wall with its largest face at its initial speed (at least the speed of a fall through dp).
double initial_contact_dt(const BlockSystem& sys, const std::vector<Body>& bodies,
                          const Vec3d& gravity);

} // namespace sabo::blocks
