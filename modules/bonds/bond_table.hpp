// The bonds' table and what is told of it (the bonds module, bonds.cpp): a bond between two
// particles of neighbouring blocks (or a block and the foundation), its committed state, and the
// tallies and files made from the table between steps: counts per structure, the interfaces
// between pairs of blocks, the earliest break, bonds.h5 / bonds.xdmf. Free functions of the
// table, so that tests can call them without a simulation.
#pragma once
#include "blocks/block_system.hpp"
#include "bonds/bond_law.hpp"

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

namespace sabo::bonds {

/// One bond between particle k of block a and particle l of block b (b = -1: the foundation,
/// l a wall particle). Geometry is kept in each block's frame; it never changes.
struct Bond {
    int a = 0, b = -1;
    int structure = 0;
    Vec3d da = Vec3d::Zero();    ///< k in a's body frame
    Vec3d db = Vec3d::Zero();    ///< l in b's body frame, or l's world position for the foundation
    Vec3d shift = Vec3d::Zero(); ///< periodic image: dx = x_k - (x_l + shift)
    Vec3d n0 = Vec3d::UnitZ();   ///< rest direction l -> k in a's body frame (world: foundation)
    double d0 = 0;               ///< rest length
    double mstar = 0;            ///< reduced mass of the two bodies / bonds between them
    ParticleId id_k = 0, id_l = 0;
};

/// Committed state of a bond.
struct BondState {
    Vec3d xi_p = Vec3d::Zero(); ///< plastic offset, a's body frame (world for the foundation)
    double up = 0;
    BreakMode broken = BreakMode::none;
    std::uint8_t unused[7] = {}; ///< what would be padding, zero: checkpoints write the bytes
    double break_time = 0;
    Vec3d break_position = Vec3d::Zero();
};
static_assert(sizeof(BondState) == 2 * sizeof(Vec3d) + 3 * sizeof(double),
              "BondState has implicit padding: checkpoints would not be reproducible");

/// The bonds of one structure by state.
struct Counts {
    int structure = 0;
    std::size_t total = 0, intact = 0, yielded = 0, broken = 0;
    double first_break = -1;
};
/// Per bonded structure (bonded[s]), in structure order.
std::vector<Counts> counts(const std::vector<Bond>& bonds, const std::vector<BondState>& states,
                           const std::vector<char>& bonded);

/// The bonds between one pair of blocks (b = -1: block a and the foundation). An interface
/// whose bonds are all broken is separated: its blocks are no longer held together.
struct Interface {
    int structure = 0, a = 0, b = -1;
    std::size_t total = 0, broken = 0, tension = 0, shear = 0;
    double first_break = -1, last_break = -1; ///< the last: when it separated
    Vec3d shift = Vec3d::Zero();              ///< b's periodic image next to a
    bool separated() const { return broken == total; }
};
/// Interfaces ordered by (structure, a, b).
std::vector<Interface> interfaces(const std::vector<Bond>& bonds,
                                  const std::vector<BondState>& states);
/// How far the blocks of an interface have moved against each other since t = 0 (m): b's
/// centre seen from a's body frame, against the same at t = 0 (zero for any rigid motion of
/// the pair); for the foundation, a's displacement.
double offset(const std::vector<Body>& bodies, const Interface& f);
/// "block 3", or "the foundation" for -1.
std::string partner(int b);
/// (time, bond) of the earliest break (lowest bond index among equal times).
std::pair<double, std::size_t> first_break(const std::vector<BondState>& states);
/// dir/bonds.h5: every broken bond, ordered by break time, at time t; and dir/bonds.xdmf to show
/// them in ParaView as points (when there is one).
void write_breaks(const std::filesystem::path& dir, double t, const std::vector<Bond>& bonds,
                  const std::vector<BondState>& states);

} // namespace sabo::bonds
