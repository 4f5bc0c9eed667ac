// The blocks' set-up (blocks.cpp calls these from its module hooks): the [[structure]] and
// [[load]] entries of the case, the geometry checks before any particle, the block particles on
// the dp lattice, the cut by walls, the surface particles (the only ones that make contacts)
// and the overlap checks.
#pragma once
#include "blocks/block_system.hpp"
#include "blocks/body_motion.hpp"
#include "blocks/contact_table.hpp"
#include "io/config.hpp"

#include <array>
#include <optional>
#include <vector>

namespace sabo::blocks {

/// The block particles' own fields, as the set-up fills them.
struct SetupFields {
    FieldId block_id = 0; ///< i32, the particle's body
    FieldId slot = 0;     ///< i32, its place in the bodies' slot ranges
};

/// One [[structure]] entry (the k-th); `sys` holds those read before it (names must differ).
Structure read_structure(const Simulation& sim, Section& t, int k, const BlockSystem& sys);
/// A structure's own `load` key (none: nullopt).
std::optional<LoadSpec> read_structure_load(Section& t, int structure);
/// One [[load]] entry.
LoadSpec read_load(Section& t, const BlockSystem& sys);

/// Particles per axis of a structure: floor(L / dp), like a fluid fill.
std::array<long, 3> lattice(const Structure& S, double dp);

/// Before any particle: each structure has at least one particle per block along every axis,
/// no two structures' boxes overlap, and a structure not cut by the walls has no particle in
/// wall material (one that is cut keeps some).
void check_geometry(Simulation& sim, const BlockSystem& sys);

/// The block particles of every structure, each block's in consecutive slots; the bodies
/// with their slot ranges and largest face (sys.bodies, sys.wrench).
void create_particles(Simulation& sim, BlockSystem& sys, const SetupFields& f);

/// Structures with cut_by_walls lose their particles in wall material or closer than dp to a
/// wall particle; the slots are renumbered consecutive per body, in their old order.
void cut_by_walls(Simulation& sim, BlockSystem& sys, const SetupFields& f);

/// Per slot: is the particle on its block's surface (a lattice neighbour missing)? Only those
/// can touch another body: they get a row of the contact tables (ct.surface, ct.row).
void find_surface(const ParticleStore& st, const BlockSystem& sys, const SetupFields& f,
                  ContactTables& ct);

/// Block particles closer than dp to a wall particle or to a particle of another block at
/// t = 0 mean overlapping geometry (the contact would explode): an error naming both.
void check_overlaps(const Simulation& sim, const BlockSystem& sys, const SetupFields& f);

/// Removes the fluid particles where the blocks are (closer than dp/2 to a structure's box);
/// returns how many.
std::size_t remove_fluid_inside(Simulation& sim, const BlockSystem& sys);

} // namespace sabo::blocks
