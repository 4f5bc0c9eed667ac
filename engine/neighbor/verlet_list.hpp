// Neighbour lists with a skin (case.neighbor_list = "verlet"). Each particle keeps the list of
// the particles that were within the interaction radius plus a skin of it when the list was
// built; the pair drivers (neighbor/pair_loop.hpp) then test only those, from the particles'
// current positions, instead of every candidate of 27 cells. The list stays valid while no
// particle has moved more than half the skin since it was built: a pair closer than the radius
// now was then closer than radius + skin, so it is in the list.
//
// A row holds the fluid neighbours (part 0) and, for a fluid particle only, the other kinds
// (part 1), in the order the cell search met them at the build. The order depends on where the
// particles were at the build, so the results depend on when the list was built: that is a
// function of the positions alone (rebuilt when a particle has moved more than half the skin,
// its kind or its binning changed, or the store was re-sorted), the same for any thread count;
// a checkpoint keeps the positions of the last build, and a resumed run rebuilds the same list
// from them.
#pragma once
#include "core/types.hpp"
#include "neighbor/cell_list.hpp"

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

namespace sabo {

class StateWriter;
class StateReader;

class VerletList {
public:
    VerletList();
    ~VerletList();
    /// One particle's neighbours: j[0, n0) are fluid, then n1 others; sh (with a periodic
    /// axis, else null) the image each was found as, shift_code(s) of the shift s added to the
    /// neighbour's position. Readable up to kPad entries past the row's end (index 0), so SIMD
    /// loops may load whole vectors.
    struct Row {
        const Index* j = nullptr;
        const std::uint8_t* sh = nullptr;
        std::uint32_t n0 = 0, n1 = 0;
    };
    static constexpr std::size_t kPad = 16;
    /// What a row's build saw of a particle: not binned, or its kind.
    static constexpr std::uint8_t kUnbinned = 0xfe;

    /// radius: the interaction radius; skin: the extra reach of the list, in m. The cells must
    /// be at least radius + skin across.
    void configure(double radius, double skin);
    double radius() const { return radius_; }
    double skin() const { return skin_; }

    /// In cells.bin, before binning: if the list is still valid for pos and kind and the cells
    /// are those of its build, refreshes the cells' offsets instead of binning them again
    /// (CellList::refresh, with the largest move since the build as the drift) and returns
    /// true. generation: the store's (a re-sort renumbers the particles).
    bool refresh_cells(CellList& cl, std::span<const Vec3d> pos, std::span<const std::uint8_t> kind,
                       std::uint64_t generation);
    /// After the cells are binned from pos and kind: rebuilds the list if it is no longer
    /// valid for them (returns true) and keeps pos for the drivers.
    bool update(const CellList& cl, std::span<const Vec3d> pos, std::span<const std::uint8_t> kind,
                std::uint64_t generation);
    /// The particles were renumbered (a re-sort): the next update rebuilds.
    void invalidate() { valid_ = false; }
    /// Whether the next update for pos and kind will rebuild the list (the engine re-sorts
    /// the store just before such a rebuild: the re-sort then costs no rebuild of its own).
    bool due(const Domain& dom, std::span<const Vec3d> pos, std::span<const std::uint8_t> kind,
             std::uint64_t generation) const {
        return !current(pos, generation) || check(dom, pos, kind).stale;
    }

    bool valid() const { return valid_; }
    /// Rows: one per particle of the store at the build.
    std::size_t size() const { return rows_.size(); }
    const Row& row(Index i) const { return rows_[i]; }
    /// The image code of a shift s (-L, 0 or L per axis).
    static std::uint8_t shift_code(const Vec3d& s) {
        auto c = [](double v) { return v < 0 ? 0 : v > 0 ? 2 : 1; };
        return static_cast<std::uint8_t>(c(s[0]) + 3 * c(s[1]) + 9 * c(s[2]));
    }
    /// The shift of a code, for a domain of lengths L.
    static Vec3d shift_of(std::uint8_t code, const Vec3d& L) {
        return Vec3d(double(code % 3) - 1, double((code / 3) % 3) - 1, double(code / 9) - 1)
            .cwiseProduct(L);
    }
    /// Whether particle i's row holds part 1 (it was a fluid particle at the build).
    bool has_others(Index i) const { return code_[i] == static_cast<std::uint8_t>(Kind::fluid); }
    /// The positions of the last update (the current ones, inside a step).
    std::span<const Vec3d> positions() const { return pos_; }
    /// The positions the drivers read until the next update (a resumed run's store).
    void bind(std::span<const Vec3d> pos) { pos_ = pos; }

    /// Statistics for run.json.
    std::uint64_t rebuilds() const { return rebuilds_; }
    /// Half-steps whose cells were refreshed instead of binned (refresh_cells).
    std::uint64_t refreshes() const { return refreshes_; }
    std::uint64_t entry_count() const { return entries_; }
    std::size_t bytes() const;

    /// The list's state for a checkpoint: the positions and kinds of its last build, and
    /// whether cl is still binned as at the build.
    void save(StateWriter& w, const CellList& cl) const;
    /// Reads it back; build(cl, ...) must then run on a cell list binned from
    /// build_positions() and build_kinds(), and restored(cl) after it, before the next step.
    bool load(const StateReader& r);
    /// After a resumed run's build: the cells count as the build's if the checkpoint's did.
    void restored(const CellList& cl) {
        bin_id_ = loaded_cells_of_build_ ? cl.builds() : kNoBinning;
    }
    std::span<const Vec3d> build_positions() const { return xb_; }
    /// The kinds of the last build, for binning (kUnbinned read as excluded).
    std::vector<std::uint8_t> build_kinds() const;
    /// Builds the rows from a cell list binned from pos and kind (the update's build; also a
    /// resumed run's, from the saved positions).
    void build(const CellList& cl, std::span<const Vec3d> pos, std::span<const std::uint8_t> kind,
               std::uint64_t generation);

private:
    struct Check {
        bool stale = false;
        double moved2 = 0; ///< the largest squared move since the build
    };
    Check check(const Domain& dom, std::span<const Vec3d> pos,
                std::span<const std::uint8_t> kind) const;
    bool current(std::span<const Vec3d> pos, std::uint64_t generation) const;
    static constexpr std::uint64_t kNoBinning = ~std::uint64_t(0);

    double radius_ = 0, skin_ = 0;
    bool valid_ = false;
    std::uint64_t generation_ = 0, rebuilds_ = 0, refreshes_ = 0;
    std::uint64_t bin_id_ = kNoBinning; ///< CellList::builds() of the cells the list was built on
    bool loaded_cells_of_build_ = false;
    std::vector<Row> rows_;
    std::vector<std::uint64_t> at_; ///< at a build: each row's offset in its buffer
    /// The rows' entries: per thread of the last build, one buffer its rows were appended to,
    /// kept with its capacity for the next build.
    struct Buffers;
    std::unique_ptr<Buffers> buffers_;
    std::uint64_t entries_ = 0;
    std::vector<Vec3d> xb_;          ///< positions at the build
    std::vector<std::uint8_t> code_; ///< kind at the build, kUnbinned for unbinned
    std::span<const Vec3d> pos_;
};

} // namespace sabo
