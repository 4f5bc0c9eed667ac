// The blocks' contact forces (blocks.contacts without the sub-cycle, each sub-step of the DEM
// sub-cycle with it): from the candidates of the contact tables, the Hertz force with its
// tangential spring per touching pair (contact.hpp), each particle's sum, and the contact time
// limit.
#pragma once
#include "blocks/block_system.hpp"
#include "blocks/contact_table.hpp"

#include <span>
#include <vector>

namespace sabo::blocks {

/// What one evaluation reads and writes: the configuration (laws, structures), the body table
/// and the contact tables as the node opened them, and the block particles' order.
struct ContactPass {
    const BlockSystem& sys;
    const std::vector<Body>& bodies; ///< struct:blocks.bodies
    ContactTables& ct;               ///< struct:blocks.contacts
    std::span<const Index> index;    ///< struct:blocks.slots: slot -> store index
    std::span<const ParticleId> id;
    std::span<const std::int32_t> bid;
    double cfl;
};

/// Contact forces of the candidates that are active (into ct.force, ct.wall): the tangential
/// springs start from ct.springs and advance h_force for the force; with keep_springs the
/// springs advanced h_keep are stored back. Each contact gets its pair of bodies' reduced mass
/// divided by the pair's touching weight (ct.neff), so that a face of many contacts restitutes
/// like one contact. Returns the contact time limit (divided by the CFL factor).
DtLimit evaluate_contacts(const ContactPass& p, double h_force, double h_keep, bool keep_springs);

} // namespace sabo::blocks
