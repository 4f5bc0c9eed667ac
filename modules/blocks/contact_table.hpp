// The blocks' contact tables (struct:blocks.contacts): per surface particle of a block, the
// candidate contacts the neighbour pass found (blocks.contacts), the tangential springs kept from
// step to step, and the contact force each particle got. Rows are by slot (a block particle's
// place in the body table's slot ranges), and only surface slots own a row: an interior particle
// cannot touch another body.
#pragma once
#include "blocks/contact.hpp"
#include "core/types.hpp"
#include "io/checkpoint.hpp"
#include "runtime/simulation.hpp"

#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

namespace sabo::blocks {

inline constexpr auto kFluid = static_cast<std::uint8_t>(Kind::fluid);
inline constexpr auto kWall = static_cast<std::uint8_t>(Kind::boundary);
inline constexpr auto kBlock = static_cast<std::uint8_t>(Kind::block);

/// Per particle: up to 4 face patches on each of 3 faces at a corner, plus edge and corner
/// neighbours with small weights; the sub-cycle keeps every partner within sqrt(3) dp (a
/// particle in a corner against walls and two other blocks has up to 36). An overflow is an
/// error naming the particle.
inline constexpr int kMaxContacts = 48;

/// A candidate contact of one block particle (slot), found by the neighbour pass.
struct Candidate {
    ParticleId partner_id;
    int body; ///< partner's block, -1 for a wall
    ContactGeometry g;
    Vec3d v; ///< v_k - v_l
    // For the DEM sub-cycle, which re-evaluates the pair at each sub-step's body state:
    Index partner = 0; ///< store index of l (a wall particle's position is fixed)
    std::uint32_t partner_slot = 0;
    Vec3d shift = Vec3d::Zero(); ///< periodic image: dx = x_k - x_l + shift
    bool active = true;          ///< engaged(), as last evaluated
    /// The bytes after `active` as a member, zero: a checkpoint writes the struct's bytes, and
    /// implicit padding would carry whatever the memory held (the same run's checkpoints then
    /// differed in them).
    std::uint8_t unused[7] = {};

    /// Touching, or about to (within kApproach dp and closing): the latter only limit dt.
    bool engaged() const { return g.touching() || (g.near() && v.dot(g.n) < 0); }
};

/// Tangential spring of one contact pair, kept between steps.
struct Spring {
    ParticleId partner_id;
    std::uint32_t unused = 0; ///< the bytes before xi as a member, zero (see Candidate::unused)
    Vec3d xi;
};
// No implicit padding in what a checkpoint writes byte for byte.
static_assert(sizeof(Spring) == sizeof(ParticleId) + sizeof(std::uint32_t) + sizeof(Vec3d));
static_assert(sizeof(Candidate) == 2 * sizeof(std::uint32_t) + sizeof(ContactGeometry) +
                                       2 * sizeof(Vec3d) + 2 * sizeof(std::uint32_t) +
                                       sizeof(bool) + 7);

struct ContactTables {
    // Set up once (find_surface, blocks_setup.hpp): which slots own a row.
    std::vector<char> surface;     ///< per slot: on its block's surface
    std::vector<std::int32_t> row; ///< per slot: its row of cand and springs, -1 inside a block
    std::uint32_t nrows = 0;
    // Rows of kMaxContacts entries per surface slot, of which n*[slot] are used.
    std::vector<Candidate> cand;
    std::vector<int> ncand;
    std::vector<Spring> springs; ///< tangential springs, rows as cand
    std::vector<int> nsprings;
    // Per slot.
    std::vector<Vec3d> force, wall; ///< contact force, its part from walls
    std::vector<DtLimit> slot_limit; ///< the smallest hertz_time_key of the slot's contacts
    /// Per body, its rotation since t = 0 (the lattice axes of the contact geometry).
    std::vector<Eigen::Matrix3d> frames;
    /// Per pair of bodies (and body and walls), the touching weight (evaluate_contacts).
    std::vector<double> neff;
    /// With the DEM sub-cycle the candidates are kept from search to search (blocks.contacts
    /// searches again when they may no longer cover the pairs in reach): per slot, where its
    /// point was at the last search; the store's generation then (a re-sort renumbers the
    /// partners); whether there was one.
    std::vector<Vec3d> found_at;
    std::uint64_t found_generation = 0;
    bool found = false;

    /// Entry q of surface slot s's row.
    std::size_t at(std::uint32_t s, int q) const {
        return std::size_t(row[s]) * kMaxContacts + std::size_t(q);
    }
    /// Index of bodies A, B (B = -1: the walls) in neff, of nb bodies: canonical (lower id
    /// first), so that both sides of a pair read the same count.
    static std::size_t pair(std::size_t nb, int A, int B) {
        if (B < 0)
            return std::size_t(A) * (nb + 1) + nb;
        return std::size_t(std::min(A, B)) * (nb + 1) + std::size_t(std::max(A, B));
    }
    /// Empty tables for nslots slots of nb bodies (after surface and row are set).
    void allocate(std::uint32_t nslots, std::size_t nb) {
        neff.assign(nb * (nb + 1), 0.0);
        springs.assign(std::size_t(nrows) * kMaxContacts, Spring{});
        nsprings.assign(nslots, 0);
        cand.assign(std::size_t(nrows) * kMaxContacts, Candidate{});
        ncand.assign(nslots, 0);
        force.assign(nslots, Vec3d::Zero());
        wall.assign(nslots, Vec3d::Zero());
        slot_limit.assign(nslots, DtLimit{});
    }

    /// A table of rows (cand or springs) in a checkpoint: only the used entries, with the
    /// counts (the whole table would be mostly unused entries).
    template <class T>
    void put_packed(StateWriter& w, const std::string& key, const std::vector<T>& table,
                    const std::vector<int>& count) const {
        std::vector<T> used;
        for (std::size_t s = 0; s < count.size(); ++s)
            for (int q = 0; q < count[s]; ++q)
                used.push_back(table[at(std::uint32_t(s), q)]);
        w.put(key, used);
        w.put(key + ".count", count);
        w.put(key + ".rows", table.size());
    }
    template <class T>
    void get_packed(const StateReader& r, const std::string& key, std::vector<T>& table,
                    std::vector<int>& count) const {
        std::vector<T> used;
        std::size_t rows = 0;
        r.get(key, used);
        r.get(key + ".count", count);
        r.get(key + ".rows", rows);
        table.assign(rows, T{});
        std::size_t k = 0;
        for (std::size_t s = 0; s < count.size(); ++s) {
            if (count[s] < 0 || count[s] > kMaxContacts ||
                k + std::size_t(count[s]) > used.size() ||
                (count[s] > 0 && (s >= row.size() || row[s] < 0 ||
                                  (std::size_t(row[s]) + 1) * kMaxContacts > rows)))
                r.fail(key, "does not match its counts");
            for (int q = 0; q < count[s]; ++q)
                table[at(std::uint32_t(s), q)] = used[k++];
        }
    }
};

/// The smaller limit, the lower particle id on a tie (so the limiting particle does not depend
/// on the order of evaluation).
inline void take(DtLimit& lim, double dt, std::uint64_t id) {
    if (dt < lim.dt || (dt == lim.dt && id < lim.id))
        lim = {dt, id};
}

} // namespace sabo::blocks
