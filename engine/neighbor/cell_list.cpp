// Cell list by stable counting sort: key -> per-chunk histograms -> scan -> stable scatter.
// The result (particles ordered by (cell, index)) is unique, so it does not depend on how many
// chunks or threads were used: determinism comes from the algorithm, not from the schedule.
#include "neighbor/cell_list.hpp"

#include "core/error.hpp"
#include "neighbor/verlet_list.hpp"

#include <tbb/parallel_for.h>
#include <tbb/parallel_scan.h>

#include <algorithm>
#include <cmath>

namespace sabo {

const VerletList* CellList::verlet() const {
    return verlet_ && verlet_->valid() ? verlet_ : nullptr;
}

CellGrid::CellGrid(const Domain& d, double radius, double min_cell) : domain_(d), radius_(radius) {
    const double edge = std::max(radius, min_cell);
    const Vec3d L = d.length();
    for (int a = 0; a < 3; ++a) {
        if (d.periodic[a] && L[a] < radius)
            throw Error("the domain's periodic axis " + std::string(1, "xyz"[a]) +
                        " (domain.periodic) is " + std::to_string(L[a]) +
                        " m long (domain.min/max), shorter than the interaction radius " +
                        std::to_string(radius) + " m (2h, from sph.dp and sph.coefh)");
        const double cells = std::floor(L[a] / edge * (1 + 1e-12));
        // Bucket ids are 32-bit (two per cell): a domain of more cells than that is an input
        // error (a domain far too large for dp), named before anything is allocated.
        if (!std::isfinite(cells) || cells > 1e9)
            throw Error("the domain's " + std::string(1, "xyz"[a]) + " extent, " +
                        std::to_string(L[a]) +
                        " m, spans too many cells of the interaction "
                        "radius " +
                        std::to_string(radius) + " m (check domain.min/max and sph.dp)");
        dims_[a] = std::max(1, static_cast<int>(cells));
        size_[a] = L[a] / dims_[a];
        inv_size_[a] = 1.0 / size_[a];
    }
    // About 20 B per cell (CSR offsets, histograms): 2e8 cells are 4 GB before any particle.
    if (double(dims_[0]) * dims_[1] * dims_[2] > 2e8)
        throw Error("the domain spans " + std::to_string(dims_[0]) + " x " +
                    std::to_string(dims_[1]) + " x " + std::to_string(dims_[2]) +
                    " cells of the interaction radius " + std::to_string(radius) +
                    " m, more than 2e8 (check domain.min/max and sph.dp)");
}

void CellList::build(const CellGrid& grid, std::span<const Vec3d> pos,
                     std::span<const std::uint8_t> kind) {
    grid_ = grid;
    drift_ = 0;
    ++builds_;
    const std::size_t n = pos.size();
    // Buckets: two per cell, fluid first, so kernels that need only fluid neighbours skip the
    // rest of a cell without testing it.
    const std::size_t nb = 2 * grid.cell_count();
    const auto none = static_cast<std::uint32_t>(nb);
    begin_.assign(nb + 1, 0);
    // A particle's bucket, computed once (in the first pass) into slot_of_, which the count and
    // the scatter read and the scatter then overwrites with the particle's slot.
    const Domain& dom = grid.domain();
    slot_of_.resize(n);
    auto key_of = [&](std::size_t i) -> std::uint32_t {
        if (kind[i] == static_cast<std::uint8_t>(Kind::excluded) || !dom.inside(pos[i]))
            return none;
        return static_cast<std::uint32_t>(2 * grid.cell_of(pos[i]) +
                                          (kind[i] != static_cast<std::uint8_t>(Kind::fluid)));
    };

    // Chunks are fixed ranges of particle indices; their number only trades memory and a
    // per-bucket pass for parallelism, and does not change the result. Each chunk counts only
    // the span of buckets its particles fall in: particles are re-sorted into cell order every
    // few steps, so a chunk covers a compact stretch of the grid and all histograms together
    // are about one grid's worth of counters, for any number of chunks.
    const std::size_t chunk = std::max<std::size_t>(8192, n / 64 + 1);
    const std::size_t nchunks = n == 0 ? 0 : (n + chunk - 1) / chunk;
    chunk_lo_.assign(nchunks, none);
    chunk_hi_.assign(nchunks, 0);
    tbb::parallel_for(std::size_t(0), nchunks, [&](std::size_t ch) {
        const std::size_t b = ch * chunk, e = std::min(n, b + chunk);
        std::uint32_t lo = none, hi = 0;
        for (std::size_t i = b; i < e; ++i) {
            const std::uint32_t k = key_of(i);
            slot_of_[i] = k;
            if (k != none) {
                lo = std::min(lo, k);
                hi = std::max(hi, k);
            }
        }
        chunk_lo_[ch] = lo;
        chunk_hi_[ch] = lo == none ? lo : hi + 1; // [lo, hi) of its buckets; empty if lo = none
    });
    // Particles in no particular order (set-up, or a run long after its last re-sort) give each
    // chunk a wide span: then neighbouring chunks are merged (a merged span is the union) until
    // all spans together are at most four grids' worth of counters.
    std::size_t chunk_size = chunk, nch = nchunks;
    auto total_span = [&] {
        std::size_t t = 0;
        for (std::size_t ch = 0; ch < nch; ++ch)
            t += chunk_hi_[ch] - chunk_lo_[ch];
        return t;
    };
    while (nch > 1 && total_span() > 4 * nb) {
        const std::size_t merged = (nch + 1) / 2;
        for (std::size_t ch = 0; ch < merged; ++ch) {
            std::uint32_t lo = chunk_lo_[2 * ch], hi = chunk_hi_[2 * ch];
            if (2 * ch + 1 < nch && chunk_lo_[2 * ch + 1] != none) {
                hi = lo == none ? chunk_hi_[2 * ch + 1] : std::max(hi, chunk_hi_[2 * ch + 1]);
                lo = std::min(lo, chunk_lo_[2 * ch + 1]);
            }
            chunk_lo_[ch] = lo;
            chunk_hi_[ch] = hi;
        }
        nch = merged;
        chunk_size *= 2;
    }
    chunk_lo_.resize(nch);
    chunk_hi_.resize(nch);
    chunk_base_.assign(nch + 1, 0);
    for (std::size_t ch = 0; ch < nch; ++ch)
        chunk_base_[ch + 1] = chunk_base_[ch] + (chunk_hi_[ch] - chunk_lo_[ch]);
    // Room for the spans to widen as the flow mixes (up to twice a grid's worth) without
    // reallocating inside a step.
    if (chunk_counts_.capacity() < chunk_base_[nch])
        chunk_counts_.reserve(std::max<std::size_t>(chunk_base_[nch], 2 * nb));
    chunk_counts_.assign(chunk_base_[nch], 0);
    tbb::parallel_for(std::size_t(0), nch, [&](std::size_t ch) {
        std::uint32_t* cnt = chunk_counts_.data() + chunk_base_[ch];
        const std::uint32_t lo = chunk_lo_[ch];
        const std::size_t b = ch * chunk_size, e = std::min(n, b + chunk_size);
        for (std::size_t i = b; i < e; ++i)
            if (const std::uint32_t k = slot_of_[i]; k != none)
                ++cnt[k - lo];
    });

    // Per bucket: total count, and each chunk's start offset within it (exclusive scan over
    // the chunks that touch it). Parallel over buckets; then a parallel scan over buckets gives
    // CSR begin.
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nb, 1024),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          // The chunks whose span meets this block of buckets, in order.
                          std::uint32_t touch[64];
                          std::size_t nt = 0;
                          for (std::size_t ch = 0; ch < nch; ++ch)
                              if (chunk_lo_[ch] < r.end() && chunk_hi_[ch] > r.begin())
                                  touch[nt++] = static_cast<std::uint32_t>(ch);
                          for (std::size_t c = r.begin(); c < r.end(); ++c) {
                              std::uint32_t s = 0;
                              for (std::size_t q = 0; q < nt; ++q) {
                                  const std::size_t ch = touch[q];
                                  if (c < chunk_lo_[ch] || c >= chunk_hi_[ch])
                                      continue;
                                  std::uint32_t& v =
                                      chunk_counts_[chunk_base_[ch] + (c - chunk_lo_[ch])];
                                  const std::uint32_t t = v;
                                  v = s;
                                  s += t;
                              }
                              begin_[c + 1] = s;
                          }
                      });
    tbb::parallel_scan(
        tbb::blocked_range<std::size_t>(1, nb + 1, 4096), std::uint32_t(0),
        [&](const tbb::blocked_range<std::size_t>& r, std::uint32_t sum, bool final) {
            for (std::size_t c = r.begin(); c < r.end(); ++c) {
                sum += begin_[c];
                if (final)
                    begin_[c] = sum;
            }
            return sum;
        },
        [](std::uint32_t a, std::uint32_t b) { return a + b; });

    const std::size_t binned = begin_[nb];
    order_.resize(binned + kPad);
    for (auto& o : offset_)
        o.resize(binned + kPad);
    std::fill(order_.begin() + binned, order_.end(), Index(0));
    for (auto& o : offset_)
        std::fill(o.begin() + binned, o.end(), 0.0f);
    const Vec3d lo = grid.domain().lo, size = grid.cell_size();
    // Coordinates for refresh(), packed 21 bits an axis (a grid beyond that is refreshed by
    // binning again).
    const auto& dm = grid.dims();
    const bool keep =
        verlet_ != nullptr && dm[0] < (1 << 21) && dm[1] < (1 << 21) && dm[2] < (1 << 21);
    if (!keep)
        coords_.clear();
    if (keep)
        coords_.resize(binned);
    tbb::parallel_for(std::size_t(0), nch, [&](std::size_t ch) {
        std::uint32_t* off = chunk_counts_.data() + chunk_base_[ch];
        const std::uint32_t klo = chunk_lo_[ch];
        const std::size_t b = ch * chunk_size, e = std::min(n, b + chunk_size);
        for (std::size_t i = b; i < e; ++i) {
            const std::uint32_t k = slot_of_[i];
            if (k == none) {
                slot_of_[i] = kNoSlot;
                continue;
            }
            const std::uint32_t slot = begin_[k] + off[k - klo]++;
            order_[slot] = static_cast<Index>(i);
            slot_of_[i] = slot;
            // The cell's coordinates as key_of found them (cell_of is linear(coords)), without
            // the three integer divisions of unpacking k.
            const auto ic = grid.coords(pos[i]);
            for (int a = 0; a < 3; ++a)
                offset_[a][slot] =
                    static_cast<float>(pos[i][a] - (lo[a] + double(ic[a]) * size[a]));
            if (keep)
                coords_[slot] =
                    std::uint64_t(ic[0]) | std::uint64_t(ic[1]) << 21 | std::uint64_t(ic[2]) << 42;
        }
    });
}

void CellList::refresh(std::span<const Vec3d> pos, double drift) {
    if (coords_.size() != binned())
        throw Error("CellList::refresh: the cells were binned without their coordinates");
    const Vec3d lo = grid_.domain().lo, size = grid_.cell_size();
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, binned(), 8192),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          for (std::size_t s = r.begin(); s < r.end(); ++s) {
                              const Vec3d& x = pos[order_[s]];
                              const std::uint64_t c = coords_[s];
                              const double ic[3] = {double(c & 0x1fffff),
                                                    double((c >> 21) & 0x1fffff), double(c >> 42)};
                              // The same formula as build()'s, for the same cell.
                              for (int a = 0; a < 3; ++a)
                                  offset_[a][s] =
                                      static_cast<float>(x[a] - (lo[a] + ic[a] * size[a]));
                          }
                      });
    drift_ = drift;
}

int CellList::adjacent(std::size_t c, AdjacentCell (&out)[27]) const {
    const auto& dims = grid_.dims();
    const Vec3d size = grid_.cell_size();
    const long ic[3] = {long(c % dims[0]), long((c / dims[0]) % dims[1]),
                        long(c / (std::size_t(dims[0]) * dims[1]))};
    int na = 0;
    for_each_adjacent_cell(
        int(ic[0]), int(ic[1]), int(ic[2]),
        [&](std::size_t cell, const Vec3d& shift, const int(&rel)[3]) {
            if (cell_begin(cell) == cell_end(cell))
                return;
            // The adjacent cell's coordinates from the centre's, wrapped as
            // for_each_adjacent_cell wraps them: no integer division per cell (27 times three
            // divisions were most of this function, called for every cell by every pair pass).
            long in[3];
            for (int x = 0; x < 3; ++x) {
                in[x] = ic[x] + rel[x];
                in[x] += in[x] < 0 ? dims[x] : in[x] >= dims[x] ? -long(dims[x]) : 0;
            }
            AdjacentCell& a = out[na++];
            a.b = cell_begin(cell);
            a.f = fluid_end(cell);
            a.e = cell_end(cell);
            a.shift = shift;
            for (int x = 0; x < 3; ++x) {
                a.d[x] = static_cast<float>(double(ic[x] - in[x]) * size[x] - shift[x]);
                a.rel[x] = static_cast<std::int8_t>(rel[x]);
            }
        });
    return na;
}

bool CellList::fluid_near(std::size_t c) const {
    const auto& dims = grid_.dims();
    bool near = false;
    for_each_adjacent_cell(int(c % dims[0]), int((c / dims[0]) % dims[1]),
                           int(c / (std::size_t(dims[0]) * dims[1])),
                           [&](std::size_t cell, const Vec3d&, const int(&)[3]) {
                               near |= fluid_end(cell) > cell_begin(cell);
                           });
    return near;
}

} // namespace sabo
