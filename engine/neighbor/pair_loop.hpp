// The gather pair-loop driver: parallel over cells; for each particle i of a cell, the kernel's
// pair() sees every neighbour j in a fixed order and writes only i's state. No atomics, no races,
// and the same result for any thread count.
//
// A pair kernel is a small struct:
//   struct K { struct Acc {...};
//              bool active(Index i) const;     // skip i entirely?
//              bool fluid_only(Index i) const; // fluid neighbours only?
//              void begin(Index i, Acc&) const;
//              void pair(Index i, Index j, const Vec3d& dx, double r2, Acc&) const;
//              void end(Index i, const Acc&) const;
//              double radius2() const; };      // optional: a shorter reach
// pair() gets dx = r_i - r_j. A kernel with radius2() sees only neighbours closer than its square
// root (at most the cell list's radius), and cells beyond it are skipped (a contact search at
// sqrt(3) dp visits a fraction of the 27 cells sized for the SPH kernel).
#pragma once
#include "neighbor/cell_list.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>

namespace sabo {

template <class Kernel>
void gather(const CellList& cl, std::span<const Vec3d> pos, const Kernel& k) {
    const auto& grid = cl.grid();
    const auto& dims = grid.dims();
    const Vec3d lo = grid.domain().lo;
    const Vec3d size = grid.cell_size();
    // Cell boxes are widened by a hair so that rounding in the binning can never hide a neighbour.
    const Vec3d pad = 1e-9 * size;
    const auto order = cl.order();
    double r2max = grid.radius() * grid.radius();
    if constexpr (requires { k.radius2(); })
        r2max = std::min(r2max, k.radius2());
    auto body = [&](const tbb::blocked_range<std::size_t>& r) {
        struct Adj {
            std::uint32_t b, f, e; // cell's particles [b, e), its fluid ones [b, f)
            Vec3d shift, box_lo, box_hi;
        };
        Adj adj[27];
        for (std::size_t c = r.begin(); c < r.end(); ++c) {
            if (cl.cell_begin(c) == cl.cell_end(c))
                continue;
            const int cx = static_cast<int>(c % dims[0]);
            const int cy = static_cast<int>((c / dims[0]) % dims[1]);
            const int cz = static_cast<int>(c / (std::size_t(dims[0]) * dims[1]));
            int na = 0;
            cl.for_each_adjacent_cell(cx, cy, cz, [&](std::size_t cell, const Vec3d& shift) {
                if (cl.cell_begin(cell) == cl.cell_end(cell))
                    return;
                const Vec3d idx(double(cell % dims[0]), double((cell / dims[0]) % dims[1]),
                                double(cell / (std::size_t(dims[0]) * dims[1])));
                const Vec3d blo = lo + idx.cwiseProduct(size) - pad;
                adj[na++] = {cl.cell_begin(cell), cl.fluid_end(cell), cl.cell_end(cell), shift, blo,
                             blo + size + 2 * pad};
            });
            for (std::uint32_t a = cl.cell_begin(c); a < cl.cell_end(c); ++a) {
                const Index i = order[a];
                if (!k.active(i))
                    continue;
                const bool fluid_only = k.fluid_only(i);
                typename Kernel::Acc acc;
                k.begin(i, acc);
                const Vec3d xi = pos[i];
                for (int n = 0; n < na; ++n) {
                    const Vec3d xs = xi - adj[n].shift;
                    // Skip a cell whose box lies beyond the radius: about a third of the 27.
                    const Vec3d out =
                        (adj[n].box_lo - xs).cwiseMax(xs - adj[n].box_hi).cwiseMax(0.0);
                    if (out.squaredNorm() >= r2max)
                        continue;
                    const std::uint32_t e = fluid_only ? adj[n].f : adj[n].e;
                    const Vec3d& shift = adj[n].shift;
                    if (shift.isZero(0.0)) {
                        for (std::uint32_t b = adj[n].b; b < e; ++b) {
                            const Index j = order[b];
                            const Vec3d dx = xi - pos[j];
                            const double r2 = dx.squaredNorm();
                            if (r2 < r2max && j != i)
                                k.pair(i, j, dx, r2, acc);
                        }
                    } else {
                        // (x_i - x_j) - shift, not (x_i - shift) - x_j: seen from j the same
                        // operands give exactly -dx, so pair terms stay antisymmetric to the
                        // last bit across periodic boundaries too.
                        for (std::uint32_t b = adj[n].b; b < e; ++b) {
                            const Index j = order[b];
                            const Vec3d dx = (xi - pos[j]) - shift;
                            const double r2 = dx.squaredNorm();
                            if (r2 < r2max && j != i)
                                k.pair(i, j, dx, r2, acc);
                        }
                    }
                }
                k.end(i, acc);
            }
        }
    };
    // 16 cells per task on large grids; small grids (a thin channel has a dozen cells) split down
    // to one cell per task so that every thread gets work.
    const std::size_t grain = std::clamp<std::size_t>(cl.cells() / 256, 1, 16);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cl.cells(), grain), body);
}

} // namespace sabo
