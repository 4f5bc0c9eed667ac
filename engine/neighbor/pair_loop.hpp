// The gather pair-loop drivers: parallel over cells; for each particle i of a cell, the kernel
// sees every neighbour j in a fixed order and writes only i's state. No atomics, no races, and
// the same result for any thread count.
//
// gather(cl, pos, k) calls a per-pair kernel:
//   struct K { struct Acc {...};
//              bool active(Index i) const;     // skip i entirely?
//              bool fluid_only(Index i) const; // fluid neighbours only?
//              void begin(Index i, Acc&) const;
//              void pair(Index i, Index j, const Vec3d& dx, double r2, Acc&) const;
//              void end(Index i, const Acc&) const;
//              double radius2() const;         // optional: a shorter reach
//              static constexpr bool kCellOffsets = true; };  // optional, see below
// pair() gets dx = r_i - r_j. A kernel with radius2() sees only neighbours closer than its square
// root (at most the cell list's radius), and cells beyond it are skipped (a contact search at
// sqrt(3) dp visits a fraction of the 27 cells sized for the SPH kernel). By default dx is the
// double difference of the positions (DEM contacts need it: their overlaps are 1e-5 dp). With
// kCellOffsets, dx is the float separation from the particles' offsets in their cells, widened
// to double, bit for bit what gather_batched hands its kernels: a node that must mirror another
// node's SPH pair terms exactly (the fluid force on a block) uses it. gather's positions must be
// the ones the cell list was binned from (with AVX2 its candidates are pre-tested in float from
// the list's offsets, then exactly from the positions).
//
// gather_batched(cl, k) is the SIMD driver of the SPH pair loops. It tests the candidates of a
// cell eight at a time (AVX2; a scalar loop without it) and hands the kernel the neighbours
// packed into a NeighborBatch: fluid neighbours in part 0, the other kinds in part 1, each a
// multiple of eight entries (the padding is j = i with zero separation, which adds exactly zero
// to every SPH term), so the kernel's own loop runs over whole vectors:
//   struct K { struct Acc {...};
//              bool active(Index i) const; bool fluid_only(Index i) const;
//              void begin(Index i, Acc&) const;
//              void batch(Index i, Acc&, const NeighborBatch::Part&, int part) const;
//              void end(Index i, const Acc&) const;
//              float radius2() const; };        // the cut-off, r2 < radius2 in float
// batch() may be called several times for one i and part (a long list is handed over in
// pieces); the pieces, their order and their padding depend only on the particles, not on the
// threads. With a neighbour list attached to the cells (CellList::verlet(), case.neighbor_list =
// "verlet") the batches come from the particles' rows instead, with separations from the
// positions: a node that runs a batched pass then reads position (sph.forces, hbp.strain_rate
// and blocks.fluid declare it).
#pragma once
#include "neighbor/cell_list.hpp"
#include "neighbor/verlet_list.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <bit>
#include <concepts>
#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#if defined(__AVX2__)
#include <immintrin.h>
#endif

namespace sabo {

/// The neighbours of one particle, compacted from its candidate cells (see gather_batched).
struct NeighborBatch {
    static constexpr int kLanes = 8;
    static constexpr int kCap = 512; ///< entries per part before they are handed over
    struct Part {
        int n = 0; ///< a multiple of kLanes when a kernel sees it
        alignas(32) Index j[kCap + kLanes];
        alignas(32) float dx[kCap + kLanes];
        alignas(32) float dy[kCap + kLanes];
        alignas(32) float dz[kCap + kLanes];
        alignas(32) float r2[kCap + kLanes];
    };
    Part part[2];
};

/// The sum of a kernel's lane-wise partial sums, in a fixed order.
inline float lane_sum(const float (&v)[NeighborBatch::kLanes]) {
    return ((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7]));
}

namespace pair_loop_detail {

/// Squared distance from a particle (offset o in its cell) to an adjacent cell's box, a little
/// short of it (1e-5 of a cell) so that rounding can never skip a cell that holds a neighbour.
inline float box_distance2(const float o[3], const AdjacentCell& a, const Vec3d& size) {
    float out2 = 0;
    for (int x = 0; x < 3; ++x) {
        const float s = static_cast<float>(size[x]);
        float d = a.rel[x] < 0 ? o[x] : a.rel[x] > 0 ? s - o[x] : 0.0f;
        d = std::max(0.0f, d - 1e-5f * s);
        out2 += d * d;
    }
    return out2;
}

/// The square of the box distance beyond which an adjacent cell holds no particle within
/// sqrt(r2) of a particle: r2 itself, or, after CellList::refresh, widened by how far the
/// particles may lie outside their cells' boxes.
inline float cull2(const CellList& cl, float r2) {
    if (cl.drift() == 0)
        return r2;
    const double r = std::sqrt(double(r2)) + cl.drift();
    return static_cast<float>(r * r * (1 + 1e-6));
}

/// Parallel over cells: 16 per task on large grids; small grids (a thin channel has a dozen
/// cells) split down to one cell per task so that every thread gets work.
template <class Body> void for_cells(const CellList& cl, Body&& body) {
    const std::size_t grain = std::clamp<std::size_t>(cl.cells() / 256, 1, 16);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cl.cells(), grain),
                      [&](const tbb::blocked_range<std::size_t>& r) { body(r); });
}

/// A kernel with start(i, acc, fluid_only) and idle(i, acc) in place of active and fluid_only.
template <class Kernel>
concept kStartForm = requires(const Kernel& k, Index i, typename Kernel::Acc& a, bool& f) {
    { k.start(i, a, f) } -> std::convertible_to<bool>;
    k.idle(i, a);
};

/// A kernel that may name the only particles it can find active (subset(): a list in any
/// order, or nullopt for all): the drivers then visit those instead of every cell
/// (blocks.contacts and blocks.fluid see the block particles, a few thousand among the
/// valley's 310,000).
template <class Kernel>
concept kSubset = requires(const Kernel& k) {
    { k.subset() } -> std::convertible_to<std::optional<std::span<const Index>>>;
};

/// One particle i (CSR slot a, in cell c) as both walks visit it: the kernel's begin,
/// body(scratch, i, a, fluid_only, adj, na, acc) when i has a search to do, its end. Idle walls:
/// with no fluid in any cell around c, a particle that sees only fluid neighbours has none, so
/// its pass is its begin and end alone, the same bits as the empty candidate search it skips
/// (the valley's terrain far from the flow). na and fluid_near (-1: not yet known) are c's
/// adjacent list and whether fluid is near it, found only when a particle needs them and kept
/// by the caller for the next particle of the same cell.
template <class Kernel, class Scratch, class Body>
inline void visit_particle(const CellList& cl, const Kernel& k, Body& body, Scratch& scratch,
                           Index i, std::uint32_t a, std::size_t c, AdjacentCell (&adj)[27],
                           int& na, int& fluid_near) {
    typename Kernel::Acc acc;
    bool fluid_only;
    if constexpr (kStartForm<Kernel>) {
        // start() asks whether i is active and what it sees in one call; idle() is its begin
        // and end with no neighbours (the fused passes' form).
        if (!k.start(i, acc, fluid_only))
            return;
        if (fluid_only && fluid_near < 0)
            fluid_near = cl.fluid_near(c) ? 1 : 0;
        if (fluid_only && fluid_near == 0) {
            k.idle(i, acc);
            return;
        }
        k.begin(i, acc);
    } else {
        if (!k.active(i))
            return;
        k.begin(i, acc);
        fluid_only = k.fluid_only(i);
        if (fluid_only && fluid_near < 0)
            fluid_near = cl.fluid_near(c) ? 1 : 0;
    }
    if (!fluid_only || fluid_near == 1) {
        if (na < 0)
            na = cl.adjacent(c, adj);
        body(scratch, i, a, fluid_only, adj, na, acc);
    }
    k.end(i, acc);
}

/// for_active_particles over a kernel's subset: visit_particle for each, as the walk over the
/// cells makes it, so the same bits (each i writes only its own state). Consecutive particles
/// of one cell share its list of adjacent cells.
template <class Scratch, class Kernel, class Body>
void for_subset(const CellList& cl, const Kernel& k, std::span<const Index> subset, Body&& body) {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, subset.size(), 64),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          Scratch scratch;
                          AdjacentCell adj[27];
                          std::size_t cell = std::size_t(-1);
                          int na = -1, fluid_near = -1;
                          for (std::size_t q = r.begin(); q < r.end(); ++q) {
                              const Index i = subset[q];
                              const std::uint32_t a = cl.slot_of(i);
                              // Inactive ones first, before the search for their cell.
                              if (a == CellList::kNoSlot || !k.active(i))
                                  continue;
                              if (const std::size_t c = cl.cell_of_slot(a); c != cell) {
                                  cell = c;
                                  na = fluid_near = -1;
                              }
                              visit_particle(cl, k, body, scratch, i, a, cell, adj, na, fluid_near);
                          }
                      });
}

/// The skeleton of both drivers: parallel over cells, visit_particle for each particle of a
/// cell (or for_subset, for a kernel that names its particles). Scratch is per task (the batched
/// driver's NeighborBatch).
template <class Scratch, class Kernel, class Body>
void for_active_particles(const CellList& cl, const Kernel& k, Body&& body) {
    if constexpr (kSubset<Kernel>) {
        static_assert(!kStartForm<Kernel>, "a subset kernel has active() and fluid_only()");
        if (const std::optional<std::span<const Index>> subset = k.subset()) {
            for_subset<Scratch>(cl, k, *subset, body);
            return;
        }
    }
    const Index* order = cl.order().data();
    for_cells(cl, [&](const tbb::blocked_range<std::size_t>& r) {
        Scratch scratch;
        AdjacentCell adj[27];
        for (std::size_t c = r.begin(); c < r.end(); ++c) {
            if (cl.cell_begin(c) == cl.cell_end(c))
                continue;
            int na = -1, fluid_near = -1;
            for (std::uint32_t a = cl.cell_begin(c); a < cl.cell_end(c); ++a)
                visit_particle(cl, k, body, scratch, order[a], a, c, adj, na, fluid_near);
        }
    });
}

/// The float separation of slot s from particle i (offset o): exactly what both drivers use.
inline void offset_dx(const float o[3], const float* const off[3], std::uint32_t s, const Vec3f& d,
                      float& dx, float& dy, float& dz, float& r2) {
    dx = (o[0] - off[0][s]) + d[0];
    dy = (o[1] - off[1][s]) + d[1];
    dz = (o[2] - off[2][s]) + d[2];
    r2 = (dx * dx + dy * dy) + dz * dz;
}

#if defined(__AVX2__)
/// For each 8-bit mask, the lanes to keep, packed to the front (one byte per lane index).
struct LeftPack {
    std::uint64_t idx[256];
    constexpr LeftPack() : idx{} {
        for (int m = 0; m < 256; ++m) {
            std::uint64_t v = 0;
            int n = 0;
            for (int l = 0; l < 8; ++l)
                if (m & (1 << l))
                    v |= std::uint64_t(l) << (8 * n++);
            idx[m] = v;
        }
    }
};
inline constexpr LeftPack kLeftPack{};

/// Appends the lanes of (j, x, y, z, r2) that `keep` selects to part at n, packed to the front
/// (the lanes past them are written too and overwritten later); returns the new count. No
/// branch on an empty mask: about half the candidate vectors hold no neighbour, in no pattern a
/// predictor learns, and the stores cost less than the mispredictions.
inline int append_kept(NeighborBatch::Part& part, int n, __m256 keep, __m256i j, __m256 x,
                       __m256 y, __m256 z, __m256 r2) {
    const unsigned mask = static_cast<unsigned>(_mm256_movemask_ps(keep));
    const __m256i perm = _mm256_cvtepu8_epi32(
        _mm_loadl_epi64(reinterpret_cast<const __m128i*>(&kLeftPack.idx[mask])));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(part.j + n),
                        _mm256_permutevar8x32_epi32(j, perm));
    _mm256_storeu_ps(part.dx + n, _mm256_permutevar8x32_ps(x, perm));
    _mm256_storeu_ps(part.dy + n, _mm256_permutevar8x32_ps(y, perm));
    _mm256_storeu_ps(part.dz + n, _mm256_permutevar8x32_ps(z, perm));
    _mm256_storeu_ps(part.r2 + n, _mm256_permutevar8x32_ps(r2, perm));
    return n + std::popcount(mask);
}
#endif

#if defined(__AVX2__)
inline constexpr bool kSimdDefault = true;
#else
inline constexpr bool kSimdDefault = false;
#endif

/// Appends the neighbours of particle i among slots [b, e) of one adjacent cell to `part`,
/// handing full parts to flush(part). kSimd: eight candidates at a time (AVX2); otherwise one
/// at a time. Both give the same entries, bit for bit, in the same order and the same pieces.
template <bool kSimd, class Flush>
inline void collect(NeighborBatch::Part& part, std::uint32_t b, std::uint32_t e, Index i,
                    const float o[3], const Vec3f& d, float r2max, const Index* order,
                    const float* const off[3], Flush&& flush) {
#if defined(__AVX2__)
    if constexpr (kSimd) {
        constexpr int L = NeighborBatch::kLanes;
        const __m256 ox = _mm256_set1_ps(o[0]), oy = _mm256_set1_ps(o[1]),
                     oz = _mm256_set1_ps(o[2]);
        const __m256 dxv = _mm256_set1_ps(d[0]), dyv = _mm256_set1_ps(d[1]),
                     dzv = _mm256_set1_ps(d[2]);
        const __m256 rmax = _mm256_set1_ps(r2max);
        const __m256i self = _mm256_set1_epi32(static_cast<int>(i));
        const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        // The count in a register: the stores into part.j (unsigned) may alias part.n, so
        // the compiler would reload it from memory after every store, a chain through the loop.
        int n = part.n;
        for (std::uint32_t s = b; s < e; s += L) {
            if (n > NeighborBatch::kCap - L) {
                part.n = n;
                flush(part);
                n = part.n;
            }
            // Same operations, in the same order, as offset_dx.
            const __m256 x = _mm256_add_ps(_mm256_sub_ps(ox, _mm256_loadu_ps(off[0] + s)), dxv);
            const __m256 y = _mm256_add_ps(_mm256_sub_ps(oy, _mm256_loadu_ps(off[1] + s)), dyv);
            const __m256 z = _mm256_add_ps(_mm256_sub_ps(oz, _mm256_loadu_ps(off[2] + s)), dzv);
            const __m256 r2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(x, x), _mm256_mul_ps(y, y)),
                                            _mm256_mul_ps(z, z));
            const __m256i j = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(order + s));
            const __m256i in_range = _mm256_cmpgt_epi32(_mm256_set1_epi32(int(e - s)), lane);
            const __m256i not_self =
                _mm256_xor_si256(_mm256_cmpeq_epi32(j, self), _mm256_set1_epi32(-1));
            const __m256 keep =
                _mm256_and_ps(_mm256_cmp_ps(r2, rmax, _CMP_LT_OQ),
                              _mm256_castsi256_ps(_mm256_and_si256(in_range, not_self)));
            n = append_kept(part, n, keep, j, x, y, z, r2);
        }
        part.n = n;
        return;
    }
#else
    static_assert(!kSimd, "the SIMD candidate test needs AVX2");
#endif
    int n = part.n;
    for (std::uint32_t s = b; s < e; ++s) {
        // A full part is handed over where the SIMD loop hands it over (before a group of
        // kLanes candidates, once it holds more than kCap - kLanes): the same pieces, so the
        // same lane sums, in builds with and without AVX2 when a part outgrows one piece.
        if ((s - b) % NeighborBatch::kLanes == 0 &&
            n > NeighborBatch::kCap - NeighborBatch::kLanes) {
            part.n = n;
            flush(part);
            n = part.n;
        }
        float x, y, z, r2;
        offset_dx(o, off, s, d, x, y, z, r2);
        const Index j = order[s];
        part.j[n] = j;
        part.dx[n] = x;
        part.dy[n] = y;
        part.dz[n] = z;
        part.r2[n] = r2;
        n += int((r2 < r2max) & (j != i)); // branch-free compaction
    }
    part.n = n;
}

/// Pads a part to a multiple of the lane count with entries that add nothing: j = i, zero
/// separation.
inline void pad(NeighborBatch::Part& part, Index i) {
    while (part.n % NeighborBatch::kLanes) {
        const int n = part.n++;
        part.j[n] = i;
        part.dx[n] = part.dy[n] = part.dz[n] = part.r2[n] = 0.0f;
    }
}

/// Appends the entries ent[0, n) of a neighbour list row that lie within r2max of x_i to
/// `part`, as collect does from the cells: dx = (x_i - x_j) - shift in double, rounded to float
/// (seen from j the same operands give exactly -dx), r2 from the float components; full parts
/// handed to flush(part) at the same points (before a group of kLanes entries, once the part
/// holds more than kCap - kLanes). sh: the entries' image codes (VerletList::Row::sh) in a
/// domain of lengths L, or null. kSimd: eight at a time (AVX2, the positions loaded per particle; a
/// periodic row takes the scalar loop); both forms give the same entries, bit for bit.
template <bool kSimd, class Flush>
inline void collect_listed(NeighborBatch::Part& part, const Index* ent, const std::uint8_t* sh,
                           std::uint32_t n, const Vec3d& xi, const Vec3d* pos, const Vec3d& L,
                           float r2max, Flush&& flush) {
#if defined(__AVX2__)
    if constexpr (kSimd)
        if (!sh) {
            constexpr int W = NeighborBatch::kLanes; // (L is the domain)
            static_assert(sizeof(Vec3d) == 3 * sizeof(double), "positions are packed triples");
            const double* base = pos[0].data();
            const __m256d xx = _mm256_set1_pd(xi[0]), xy = _mm256_set1_pd(xi[1]),
                          xz = _mm256_set1_pd(xi[2]);
            const __m256 rmax = _mm256_set1_ps(r2max);
            const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
            // x_i - x_j of four neighbours in double, then float, one vector per component.
            // The positions are loaded one particle at a time (x and y as a pair, z alone) and
            // transposed: hardware gathers were slower than these loads on the machines sabo
            // is measured on (AMD EPYC), and no load reads past a particle's own triple.
            auto four = [&](const Index* jj, __m128& x, __m128& y, __m128& z) {
                const double* p0 = base + 3 * std::size_t(jj[0]);
                const double* p1 = base + 3 * std::size_t(jj[1]);
                const double* p2 = base + 3 * std::size_t(jj[2]);
                const double* p3 = base + 3 * std::size_t(jj[3]);
                const __m256d t0 = _mm256_set_m128d(_mm_loadu_pd(p2), _mm_loadu_pd(p0));
                const __m256d t1 = _mm256_set_m128d(_mm_loadu_pd(p3), _mm_loadu_pd(p1));
                const __m256d zz = _mm256_set_m128d(_mm_loadh_pd(_mm_load_sd(p2 + 2), p3 + 2),
                                                    _mm_loadh_pd(_mm_load_sd(p0 + 2), p1 + 2));
                x = _mm256_cvtpd_ps(_mm256_sub_pd(xx, _mm256_unpacklo_pd(t0, t1)));
                y = _mm256_cvtpd_ps(_mm256_sub_pd(xy, _mm256_unpackhi_pd(t0, t1)));
                z = _mm256_cvtpd_ps(_mm256_sub_pd(xz, zz));
            };
            int m = part.n; // in a register, as in collect
            for (std::uint32_t s = 0; s < n; s += W) {
                if (m > NeighborBatch::kCap - W) {
                    part.n = m;
                    flush(part);
                    m = part.n;
                }
                const __m256i j = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(ent + s));
                // Lanes past the row's end read the row's padding (index 0, a valid particle)
                // and are dropped by in_range.
                __m128 xl, yl, zl, xh, yh, zh;
                four(ent + s, xl, yl, zl);
                four(ent + s + 4, xh, yh, zh);
                const __m256 x = _mm256_set_m128(xh, xl);
                const __m256 y = _mm256_set_m128(yh, yl);
                const __m256 z = _mm256_set_m128(zh, zl);
                const __m256 r2 = _mm256_add_ps(
                    _mm256_add_ps(_mm256_mul_ps(x, x), _mm256_mul_ps(y, y)), _mm256_mul_ps(z, z));
                const __m256i in_range = _mm256_cmpgt_epi32(_mm256_set1_epi32(int(n - s)), lane);
                const __m256 keep = _mm256_and_ps(_mm256_cmp_ps(r2, rmax, _CMP_LT_OQ),
                                                  _mm256_castsi256_ps(in_range));
                m = append_kept(part, m, keep, j, x, y, z, r2);
            }
            part.n = m;
            return;
        }
#else
    static_assert(!kSimd, "the SIMD list test needs AVX2");
#endif
    auto loop = [&](auto separation) {
        int m = part.n;
        for (std::uint32_t s = 0; s < n; ++s) {
            if (s % NeighborBatch::kLanes == 0 && m > NeighborBatch::kCap - NeighborBatch::kLanes) {
                part.n = m;
                flush(part);
                m = part.n;
            }
            const Index j = ent[s];
            const Vec3d d = separation(s, j);
            const float x = static_cast<float>(d[0]);
            const float y = static_cast<float>(d[1]);
            const float z = static_cast<float>(d[2]);
            const float r2 = (x * x + y * y) + z * z;
            part.j[m] = j;
            part.dx[m] = x;
            part.dy[m] = y;
            part.dz[m] = z;
            part.r2[m] = r2;
            m += int(r2 < r2max);
        }
        part.n = m;
    };
    if (sh)
        loop([&](std::uint32_t s, Index j) {
            return Vec3d((xi - pos[j]) - VerletList::shift_of(sh[s], L));
        });
    else
        loop([&](std::uint32_t, Index j) { return Vec3d(xi - pos[j]); });
}

/// The batched drivers' walk with a neighbour list (CellList::verlet()): every binned particle
/// (or a subset kernel's), each visited as visit_particle visits it, its neighbours from its
/// row by list_body(scratch, i, fluid_only, row, acc). A particle whose row holds no fluid and
/// that sees fluid only is idle.
template <class Scratch, class Kernel, class ListBody>
void for_listed_particles(const CellList& cl, const VerletList& vl, const Kernel& k,
                          ListBody& list_body) {
    auto visit = [&](Scratch& sc, Index i) {
        if (cl.slot_of(i) == CellList::kNoSlot)
            return; // not binned: the cell walk never meets it
        typename Kernel::Acc acc;
        bool fluid_only;
        if constexpr (kStartForm<Kernel>) {
            if (!k.start(i, acc, fluid_only))
                return;
        } else {
            if (!k.active(i))
                return;
            fluid_only = k.fluid_only(i);
        }
        const VerletList::Row& row = vl.row(i);
        if (fluid_only && row.n0 == 0) {
            if constexpr (kStartForm<Kernel>) {
                k.idle(i, acc);
            } else {
                k.begin(i, acc);
                k.end(i, acc);
            }
            return;
        }
        k.begin(i, acc);
        list_body(sc, i, fluid_only, row, acc);
        k.end(i, acc);
    };
    if constexpr (kSubset<Kernel>) {
        if (const std::optional<std::span<const Index>> subset = k.subset()) {
            tbb::parallel_for(tbb::blocked_range<std::size_t>(0, subset->size(), 64),
                              [&](const tbb::blocked_range<std::size_t>& r) {
                                  Scratch sc;
                                  for (std::size_t q = r.begin(); q < r.end(); ++q)
                                      visit(sc, (*subset)[q]);
                              });
            return;
        }
    }
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, vl.size(), 256),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          Scratch sc;
                          for (std::size_t i = r.begin(); i < r.end(); ++i)
                              visit(sc, static_cast<Index>(i));
                      });
}

} // namespace pair_loop_detail

template <class Kernel, bool kSimd = pair_loop_detail::kSimdDefault>
void gather_batched(const CellList& cl, const Kernel& k) {
    using namespace pair_loop_detail;
    const float r2max =
        std::min(static_cast<float>(cl.grid().radius() * cl.grid().radius()), k.radius2());
    const Vec3d size = cl.grid().cell_size();
    const Index* order = cl.order().data();
    const float* const off[3] = {cl.offsets(0), cl.offsets(1), cl.offsets(2)};
    struct Scratch {
        NeighborBatch nb;
        std::vector<Index> cand;           ///< with a list: candidates found in the cells
        std::vector<std::uint8_t> cand_sh; ///< and their image codes (a periodic axis)
    };
    const float cull = cull2(cl, r2max);
    auto body = [&](Scratch& sc, Index i, std::uint32_t a, bool fluid_only, const AdjacentCell* adj,
                    int na, typename Kernel::Acc& acc) {
        NeighborBatch& nb = sc.nb;
        const float o[3] = {off[0][a], off[1][a], off[2][a]};
        auto flusher = [&](int p) {
            return [&, p](NeighborBatch::Part& part) {
                pad(part, i);
                k.batch(i, acc, part, p);
                part.n = 0;
            };
        };
        auto flush0 = flusher(0), flush1 = flusher(1);
        nb.part[0].n = nb.part[1].n = 0;
        for (int n = 0; n < na; ++n) {
            if (box_distance2(o, adj[n], size) >= cull)
                continue;
            collect<kSimd>(nb.part[0], adj[n].b, adj[n].f, i, o, adj[n].d, r2max, order, off,
                           flush0);
            if (!fluid_only)
                collect<kSimd>(nb.part[1], adj[n].f, adj[n].e, i, o, adj[n].d, r2max, order, off,
                               flush1);
        }
        if (nb.part[0].n)
            flush0(nb.part[0]);
        if (nb.part[1].n)
            flush1(nb.part[1]);
    };
    if (const VerletList* vl = cl.verlet()) {
        const Vec3d* pos = vl->positions().data();
        const Vec3d L = cl.grid().domain().length();
        const auto& per = cl.grid().domain().periodic;
        const bool periodic = per[0] || per[1] || per[2];
        auto listed = [&](Scratch& sc, Index i, bool fluid_only, const VerletList::Row& row,
                          typename Kernel::Acc& acc) {
            NeighborBatch& nb = sc.nb;
            auto flusher = [&](int p) {
                return [&, p](NeighborBatch::Part& part) {
                    pad(part, i);
                    k.batch(i, acc, part, p);
                    part.n = 0;
                };
            };
            auto flush0 = flusher(0), flush1 = flusher(1);
            const Vec3d xi = pos[i];
            nb.part[0].n = 0;
            collect_listed<kSimd>(nb.part[0], row.j, row.sh, row.n0, xi, pos, L, r2max, flush0);
            if (nb.part[0].n)
                flush0(nb.part[0]);
            if (!fluid_only) {
                const Index* others = row.j + row.n0;
                const std::uint8_t* others_sh = row.sh ? row.sh + row.n0 : nullptr;
                std::uint32_t n1 = row.n1;
                if (!vl->has_others(i)) {
                    // Its row holds fluid only (it was not fluid at the build): the other kinds'
                    // candidates from the cells, a little beyond the radius, then the same test
                    // from the positions as a row's, so that every separation a pass sees is
                    // x_i - x_j of the positions (exactly antisymmetric).
                    sc.cand.clear();
                    sc.cand_sh.clear();
                    auto keep = [&](NeighborBatch::Part& p) {
                        sc.cand.insert(sc.cand.end(), p.j, p.j + p.n);
                        p.n = 0;
                    };
                    const std::uint32_t a = cl.slot_of(i);
                    AdjacentCell adj[27];
                    const int na = cl.adjacent(cl.cell_of_slot(a), adj);
                    const float o[3] = {off[0][a], off[1][a], off[2][a]};
                    const float wide = r2max * (1 + 1e-4f), wide_cull = cull2(cl, wide);
                    nb.part[0].n = 0;
                    for (int q = 0; q < na; ++q)
                        if (box_distance2(o, adj[q], size) < wide_cull) {
                            collect<kSimd>(nb.part[0], adj[q].f, adj[q].e, i, o, adj[q].d, wide,
                                           order, off, keep);
                            keep(nb.part[0]);
                            if (periodic) // the image each was found as
                                sc.cand_sh.resize(sc.cand.size(),
                                                  VerletList::shift_code(adj[q].shift));
                        }
                    n1 = static_cast<std::uint32_t>(sc.cand.size());
                    sc.cand.resize(n1 + NeighborBatch::kLanes, Index(0)); // whole vectors
                    others = sc.cand.data();
                    others_sh = periodic ? sc.cand_sh.data() : nullptr;
                }
                nb.part[1].n = 0;
                collect_listed<kSimd>(nb.part[1], others, others_sh, n1, xi, pos, L, r2max, flush1);
                if (nb.part[1].n)
                    flush1(nb.part[1]);
            }
        };
        for_listed_particles<Scratch>(cl, *vl, k, listed);
        return;
    }
    for_active_particles<Scratch>(cl, k, body);
}

namespace pair_loop_detail {
/// A per-pair kernel (the interface of gather) seen through gather_batched.
template <class Kernel> struct PairsOfBatch {
    const Kernel& k;
    float r2;
    using Acc = typename Kernel::Acc;
    bool active(Index i) const { return k.active(i); }
    bool fluid_only(Index i) const { return k.fluid_only(i); }
    float radius2() const { return r2; }
    std::optional<std::span<const Index>> subset() const requires kSubset<Kernel> {
        return k.subset();
    }
    void begin(Index i, Acc& a) const { k.begin(i, a); }
    void batch(Index i, Acc& a, const NeighborBatch::Part& p, int) const {
        for (int n = 0; n < p.n; ++n)
            if (p.j[n] != i) // padding (a neighbour is never i itself)
                k.pair(i, p.j[n], Vec3d(p.dx[n], p.dy[n], p.dz[n]), double(p.r2[n]), a);
    }
    void end(Index i, const Acc& a) const { k.end(i, a); }
};
} // namespace pair_loop_detail

/// A per-pair kernel of gather's kCellOffsets kind on gather_batched's SIMD candidate test: the
/// same pairs with the same float separations, fluid neighbours first, then the other kinds.
template <class Kernel> void gather_pairs(const CellList& cl, const Kernel& k) {
    static_assert(
        requires { requires Kernel::kCellOffsets; },
        "gather_pairs hands over float separations: a kCellOffsets kernel");
    float r2 = static_cast<float>(cl.grid().radius() * cl.grid().radius());
    if constexpr (requires { k.radius2(); })
        r2 = std::min(r2, static_cast<float>(k.radius2()));
    gather_batched(cl, pair_loop_detail::PairsOfBatch<Kernel>{k, r2});
}

template <class Kernel>
void gather(const CellList& cl, std::span<const Vec3d> pos, const Kernel& k) {
    using namespace pair_loop_detail;
    constexpr bool offsets = requires {
        requires Kernel::kCellOffsets;
    };
    const Vec3d size = cl.grid().cell_size();
    const auto order = cl.order();
    const float* const off[3] = {cl.offsets(0), cl.offsets(1), cl.offsets(2)};
    double r2max = cl.grid().radius() * cl.grid().radius();
    if constexpr (requires { k.radius2(); })
        r2max = std::min(r2max, double(k.radius2()));
    const float r2maxf = static_cast<float>(r2max); // the cut-off of gather_batched
    const double cull = cl.drift() == 0 ? r2max
                                        : (std::sqrt(r2max) + cl.drift()) *
                                              (std::sqrt(r2max) + cl.drift()) * (1 + 1e-6);
    struct Scratch {};
    // The double test of a candidate j: (x_i - x_j) - shift, not (x_i - shift) - x_j: seen from
    // j the same operands give exactly -dx, so pair terms stay antisymmetric to the last bit
    // across periodic boundaries too.
    auto exact = [&](Index i, const Vec3d& xi, Index j, const Vec3d& shift,
                     typename Kernel::Acc& acc) {
        const Vec3d dx = (xi - pos[j]) - shift;
        const double r2 = dx.squaredNorm();
        if (r2 < r2max)
            k.pair(i, j, dx, r2, acc);
    };
    auto body = [&](Scratch&, Index i, std::uint32_t a, bool fluid_only, const AdjacentCell* adj,
                    int na, typename Kernel::Acc& acc) {
        const Vec3d xi = pos[i];
        const float o[3] = {off[0][a], off[1][a], off[2][a]};
        for (int n = 0; n < na; ++n) {
            // Skip a cell whose box lies beyond the radius: about a third of the 27.
            if (box_distance2(o, adj[n], size) >= cull)
                continue;
            const std::uint32_t e = fluid_only ? adj[n].f : adj[n].e;
            const Vec3d& shift = adj[n].shift;
            for (std::uint32_t b = adj[n].b; b < e; ++b) {
                const Index j = order[b];
                if (j == i)
                    continue;
                if constexpr (offsets) {
                    float x, y, z, r2f;
                    offset_dx(o, off, b, adj[n].d, x, y, z, r2f);
                    if (r2f < r2maxf)
                        k.pair(i, j, Vec3d(x, y, z), double(r2f), acc);
                } else {
                    exact(i, xi, j, shift, acc);
                }
            }
        }
    };
#if defined(__AVX2__)
    if constexpr (!offsets) {
        // The double test behind a float one: eight candidates at a time from the cells' float
        // offsets against a radius a little longer than the kernel's (by 1e-4 of a cell, far
        // above the offsets' rounding), and the exact test above only for those that pass, in
        // the same order: the same pairs, bit for bit, at a fraction of the cost when the
        // radius is short (the contact search at sqrt(3) dp tests about 30 cells' particles
        // for each neighbour it finds).
        const double rpre = std::sqrt(r2max) + 1e-4 * size.maxCoeff();
        const float r2pre = static_cast<float>(rpre * rpre);
        auto filtered = [&](Scratch&, Index i, std::uint32_t a, bool fluid_only,
                            const AdjacentCell* adj, int na, typename Kernel::Acc& acc) {
            const Vec3d xi = pos[i];
            const float o[3] = {off[0][a], off[1][a], off[2][a]};
            const __m256 ox = _mm256_set1_ps(o[0]), oy = _mm256_set1_ps(o[1]),
                         oz = _mm256_set1_ps(o[2]);
            const __m256 rmax = _mm256_set1_ps(r2pre);
            const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
            for (int n = 0; n < na; ++n) {
                if (box_distance2(o, adj[n], size) >= cull)
                    continue;
                const std::uint32_t e = fluid_only ? adj[n].f : adj[n].e;
                const Vec3d& shift = adj[n].shift;
                const __m256 dxv = _mm256_set1_ps(adj[n].d[0]), dyv = _mm256_set1_ps(adj[n].d[1]),
                             dzv = _mm256_set1_ps(adj[n].d[2]);
                for (std::uint32_t s = adj[n].b; s < e; s += 8) {
                    const __m256 x =
                        _mm256_add_ps(_mm256_sub_ps(ox, _mm256_loadu_ps(off[0] + s)), dxv);
                    const __m256 y =
                        _mm256_add_ps(_mm256_sub_ps(oy, _mm256_loadu_ps(off[1] + s)), dyv);
                    const __m256 z =
                        _mm256_add_ps(_mm256_sub_ps(oz, _mm256_loadu_ps(off[2] + s)), dzv);
                    const __m256 r2 =
                        _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(x, x), _mm256_mul_ps(y, y)),
                                      _mm256_mul_ps(z, z));
                    const __m256i in_range =
                        _mm256_cmpgt_epi32(_mm256_set1_epi32(int(e - s)), lane);
                    unsigned mask = static_cast<unsigned>(_mm256_movemask_ps(_mm256_and_ps(
                        _mm256_cmp_ps(r2, rmax, _CMP_LT_OQ), _mm256_castsi256_ps(in_range))));
                    while (mask) {
                        const std::uint32_t b = s + std::uint32_t(std::countr_zero(mask));
                        mask &= mask - 1;
                        if (const Index j = order[b]; j != i)
                            exact(i, xi, j, shift, acc);
                    }
                }
            }
        };
        for_active_particles<Scratch>(cl, k, filtered);
        return;
    }
#endif
    for_active_particles<Scratch>(cl, k, body);
}

} // namespace sabo
