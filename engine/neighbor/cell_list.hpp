// Uniform cell grid over the domain (optionally periodic per axis) and the cell list built by a
// stable counting sort into CSR order: particles of cell c are order[cell_begin(c) ..
// cell_end(c)), fluid first (up to fluid_end(c)), then the other kinds, each by index.
#pragma once
#include "core/types.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <span>
#include <vector>

namespace sabo {

class VerletList;

/// The simulation box with periodic flags. Positions on periodic axes are wrapped into [lo, hi).
struct Domain {
    Vec3d lo = Vec3d::Zero();
    Vec3d hi = Vec3d::Ones();
    std::array<bool, 3> periodic{false, false, false};

    Vec3d length() const { return hi - lo; }
    /// False for positions outside a closed axis and for non-finite positions.
    bool inside(const Vec3d& x) const {
        for (int a = 0; a < 3; ++a) {
            if (!std::isfinite(x[a]))
                return false;
            if (!periodic[a] && !(x[a] >= lo[a] && x[a] < hi[a]))
                return false;
        }
        return true;
    }
    /// Wraps periodic axes into [lo, hi).
    Vec3d wrap(Vec3d x) const {
        for (int a = 0; a < 3; ++a)
            if (periodic[a]) {
                const double L = hi[a] - lo[a];
                x[a] -= L * std::floor((x[a] - lo[a]) / L);
                if (x[a] >= hi[a])
                    x[a] = lo[a];
            }
        return x;
    }
};

/// Cells of edge >= the interaction radius, so the 27 surrounding cells hold every neighbour.
class CellGrid {
public:
    CellGrid() = default;
    /// radius: interaction radius (2h). Each axis gets floor(L / max(radius, min_cell)) cells,
    /// at least one (min_cell: a neighbour list's radius and skin).
    CellGrid(const Domain& d, double radius, double min_cell = 0);

    const Domain& domain() const { return domain_; }
    double radius() const { return radius_; }
    const std::array<int, 3>& dims() const { return dims_; }
    const Vec3d& cell_size() const { return size_; }
    std::size_t cell_count() const { return std::size_t(dims_[0]) * dims_[1] * dims_[2]; }
    std::size_t linear(int ix, int iy, int iz) const {
        return (std::size_t(iz) * dims_[1] + iy) * dims_[0] + ix;
    }
    std::array<int, 3> coords(const Vec3d& x) const {
        std::array<int, 3> c;
        for (int a = 0; a < 3; ++a) {
            int i = static_cast<int>(std::floor((x[a] - domain_.lo[a]) * inv_size_[a]));
            c[a] = std::clamp(i, 0, dims_[a] - 1);
        }
        return c;
    }
    std::size_t cell_of(const Vec3d& x) const {
        auto c = coords(x);
        return linear(c[0], c[1], c[2]);
    }

private:
    Domain domain_;
    double radius_ = 1;
    std::array<int, 3> dims_{1, 1, 1};
    Vec3d size_ = Vec3d::Ones();
    Vec3d inv_size_ = Vec3d::Ones();
};

/// One of the cells around a centre cell, as the pair loops see it.
struct AdjacentCell {
    std::uint32_t b, f, e; ///< its particles are CSR slots [b, e), the fluid ones [b, f)
    Vec3d shift;           ///< periodic image shift, added to a neighbour's position
    /// (C_c - C_n - shift) rounded to float, C the cells' lower corners: a pair's separation
    /// is dx = (o_i - o_j) + d from the particles' offsets in their cells. Seen from the other
    /// cell d is exactly -d, so dx is exactly antisymmetric, and it keeps float precision (the
    /// offsets are below a cell size) in a domain of any extent.
    Vec3f d;
    std::int8_t rel[3]; ///< the cell's position relative to the centre, each -1, 0 or 1
};

/// The CSR cell list. Excluded particles (kind excluded or outside a closed axis) get no cell.
class CellList {
public:
    /// Bins positions; deterministic for any thread count (stable counting sort by cell).
    void build(const CellGrid& grid, std::span<const Vec3d> pos,
               std::span<const std::uint8_t> kind);

    const CellGrid& grid() const { return grid_; }
    /// The binned particles in cell order (CSR slots 0 .. binned()).
    std::span<const Index> order() const { return {order_.data(), binned()}; }
    std::uint32_t cell_begin(std::size_t c) const { return begin_[2 * c]; }
    /// End of cell c's fluid particles (the start of its other kinds).
    std::uint32_t fluid_end(std::size_t c) const { return begin_[2 * c + 1]; }
    std::uint32_t cell_end(std::size_t c) const { return begin_[2 * c + 2]; }
    std::size_t binned() const { return begin_.empty() ? 0 : begin_.back(); }
    std::size_t cells() const { return grid_.cell_count(); }

    /// No CSR slot: the particle is excluded or outside a closed axis.
    static constexpr std::uint32_t kNoSlot = 0xffffffffu;
    /// Particle i's CSR slot (order()[slot_of(i)] == i), or kNoSlot.
    std::uint32_t slot_of(Index i) const { return slot_of_[i]; }
    /// The cell that CSR slot a lies in (a binary search over the cells' ranges).
    std::size_t cell_of_slot(std::uint32_t a) const {
        const auto it = std::upper_bound(begin_.begin(), begin_.end(), a);
        return std::size_t(it - begin_.begin() - 1) / 2;
    }

    /// Per CSR slot: the particle's position relative to its cell's lower corner, in float,
    /// one array per axis. order() and these arrays have kPad readable slots past binned()
    /// (index 0, offset 0), so SIMD loops may load whole vectors at a range's end.
    static constexpr std::size_t kPad = 16;
    const float* offsets(int axis) const { return offset_[axis].data(); }

    /// The non-empty cells around cell c in for_each_adjacent_cell order; returns how many.
    int adjacent(std::size_t c, AdjacentCell (&out)[27]) const;
    /// Whether any of the cells around cell c (c included) holds a fluid particle: what
    /// adjacent() would tell, at a fraction of its cost.
    bool fluid_near(std::size_t c) const;

    /// Calls f(cell, shift, rel) for the 27 cells around cell (cx, cy, cz), in a fixed order;
    /// shift is what to add to a neighbour's position to get its periodic image next to the
    /// centre cell, rel (int[3]) the cell's position relative to the centre (-1, 0, 1 per axis).
    template <class F> void for_each_adjacent_cell(int cx, int cy, int cz, F&& f) const;

    /// Calls f(j, dx, r2) for every binned particle j != i within the radius of particle i, in a
    /// fixed order (cells in for_each_adjacent_cell order, particles in CSR order).
    template <class F> void for_each_neighbor(Index i, std::span<const Vec3d> pos, F&& f) const;

    /// The neighbour list the batched pair drivers use instead of the cells' candidates
    /// (case.neighbor_list = "verlet"), or null. It is kept by its owner beside the cells and
    /// read only while it is valid. Attached, the list also keeps each slot's cell (8 B a
    /// particle) for refresh().
    void attach(const VerletList* list) { verlet_ = list; }
    const VerletList* verlet() const;

    /// Recomputes every slot's offset from pos against the corner of the cell it was binned in,
    /// without binning again: the particles stay in their cells' slots, up to `drift` (m)
    /// outside the cells' boxes. Separations from the offsets stay exact; the drivers widen
    /// their test of a cell's box by drift(). (The neighbour list's cells between rebuilds:
    /// cells of radius + skin and a drift of at most half the skin still hold every pair within
    /// the radius in adjacent cells.)
    void refresh(std::span<const Vec3d> pos, double drift);
    /// Whether refresh() can run (the list is attached and the grid's coordinates fit).
    bool can_refresh() const { return !coords_.empty() && coords_.size() == binned(); }
    /// How far a particle may lie outside its cell's box (0 after build()).
    double drift() const { return drift_; }
    /// Counts build() calls: which binning the slots are of.
    std::uint64_t builds() const { return builds_; }

private:
    const VerletList* verlet_ = nullptr;
    double drift_ = 0;
    std::uint64_t builds_ = 0;
    std::vector<std::uint64_t> coords_; // per slot, its cell's coordinates (21 bits each)
    CellGrid grid_;
    std::vector<std::uint32_t> begin_; // CSR over buckets: size 2 cells + 1
    std::vector<Index> order_;
    std::vector<float> offset_[3];
    // Per particle: its bucket while the list is built (computed once, read by the count and
    // the scatter), then its CSR slot.
    std::vector<std::uint32_t> slot_of_;
    std::vector<std::uint32_t> chunk_counts_;        // per chunk, counts over its span of buckets
    std::vector<std::uint32_t> chunk_lo_, chunk_hi_; // each chunk's span [lo, hi) of buckets
    std::vector<std::size_t> chunk_base_;            // where its counts start
};

template <class F> void CellList::for_each_adjacent_cell(int cx, int cy, int cz, F&& f) const {
    const auto& d = grid_.dims();
    const auto& dom = grid_.domain();
    const Vec3d L = dom.length();
    for (int oz = -1; oz <= 1; ++oz) {
        int z = cz + oz;
        double sz = 0;
        if (z < 0 || z >= d[2]) {
            if (!dom.periodic[2])
                continue;
            sz = z < 0 ? -L[2] : L[2];
            z = (z + d[2]) % d[2];
        }
        for (int oy = -1; oy <= 1; ++oy) {
            int y = cy + oy;
            double sy = 0;
            if (y < 0 || y >= d[1]) {
                if (!dom.periodic[1])
                    continue;
                sy = y < 0 ? -L[1] : L[1];
                y = (y + d[1]) % d[1];
            }
            for (int ox = -1; ox <= 1; ++ox) {
                int x = cx + ox;
                double sx = 0;
                if (x < 0 || x >= d[0]) {
                    if (!dom.periodic[0])
                        continue;
                    sx = x < 0 ? -L[0] : L[0];
                    x = (x + d[0]) % d[0];
                }
                // The shift brings an image from the wrapped cell next to the centre cell; a
                // neighbour image at position p + shift is what the centre particle sees.
                const int rel[3] = {ox, oy, oz};
                f(grid_.linear(x, y, z), Vec3d(sx, sy, sz), rel);
            }
        }
    }
}

template <class F>
void CellList::for_each_neighbor(Index i, std::span<const Vec3d> pos, F&& f) const {
    const Vec3d xi = pos[i];
    const auto c = grid_.coords(xi);
    const double r2max = grid_.radius() * grid_.radius();
    for_each_adjacent_cell(c[0], c[1], c[2], [&](std::size_t cell, const Vec3d& shift, auto&) {
        const std::uint32_t b = cell_begin(cell), e = cell_end(cell);
        for (std::uint32_t k = b; k < e; ++k) {
            const Index j = order_[k];
            const Vec3d dx = xi - (pos[j] + shift); // r_ij = r_i - r_j
            const double r2 = dx.squaredNorm();
            if (r2 < r2max && !(j == i && r2 == 0.0))
                f(j, dx, r2);
        }
    });
}

} // namespace sabo
