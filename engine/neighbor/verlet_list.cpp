#include "neighbor/verlet_list.hpp"

#include "core/error.hpp"
#include "io/checkpoint.hpp"
#include "neighbor/pair_loop.hpp"

#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <memory>

namespace sabo {

struct VerletList::Buffers {
    struct Buffer {
        std::vector<Index> j;
        std::vector<std::uint8_t> sh;
    };
    tbb::enumerable_thread_specific<Buffer> per_thread;
};

VerletList::VerletList() : buffers_(std::make_unique<Buffers>()) {}
VerletList::~VerletList() = default;

void VerletList::configure(double radius, double skin) {
    if (!(radius > 0) || !(skin > 0))
        throw Error("the neighbour list needs a radius and a skin above zero");
    radius_ = radius;
    skin_ = skin;
    valid_ = false;
}

std::size_t VerletList::bytes() const {
    std::size_t b = 0;
    for (const auto& buf : buffers_->per_thread)
        b += buf.j.capacity() * sizeof(Index) + buf.sh.capacity();
    return b + rows_.capacity() * sizeof(Row) + at_.capacity() * sizeof(std::uint64_t) +
           xb_.capacity() * sizeof(Vec3d) + code_.capacity();
}

namespace {
/// What the list's build sees of particle i: kUnbinned where the cells do not bin it (excluded,
/// or outside a closed axis: CellList's own test), otherwise its kind.
inline std::uint8_t code_of(const Domain& dom, std::span<const Vec3d> pos,
                            std::span<const std::uint8_t> kind, std::size_t i) {
    return kind[i] == static_cast<std::uint8_t>(Kind::excluded) || !dom.inside(pos[i])
               ? VerletList::kUnbinned
               : kind[i];
}
} // namespace

VerletList::Check VerletList::check(const Domain& dom, std::span<const Vec3d> pos,
                                    std::span<const std::uint8_t> kind) const {
    // A pair within the radius now was within radius + skin at the build while neither moved
    // more than half the skin. The largest move is also how far a particle may now lie outside
    // the cell it was binned in at the build (the max of exact values: no order to depend on).
    const double half2 = 0.25 * skin_ * skin_;
    const Check c = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, pos.size(), 8192), Check{},
        [&](const tbb::blocked_range<std::size_t>& r, Check c) {
            for (std::size_t i = r.begin(); i < r.end(); ++i) {
                c.stale |= code_of(dom, pos, kind, i) != code_[i];
                c.moved2 = std::max(c.moved2, (pos[i] - xb_[i]).squaredNorm());
            }
            return c;
        },
        [](Check a, const Check& b) {
            a.stale |= b.stale;
            a.moved2 = std::max(a.moved2, b.moved2);
            return a;
        });
    return {c.stale || c.moved2 > half2, c.moved2};
}

bool VerletList::current(std::span<const Vec3d> pos, std::uint64_t generation) const {
    return valid_ && generation == generation_ && pos.size() == xb_.size();
}

bool VerletList::refresh_cells(CellList& cl, std::span<const Vec3d> pos,
                               std::span<const std::uint8_t> kind, std::uint64_t generation) {
    if (!current(pos, generation) || cl.builds() != bin_id_ || !cl.can_refresh())
        return false;
    const Check c = check(cl.grid().domain(), pos, kind);
    if (c.stale)
        return false;
    cl.refresh(pos, std::sqrt(c.moved2));
    pos_ = pos;
    ++refreshes_;
    return true;
}

bool VerletList::update(const CellList& cl, std::span<const Vec3d> pos,
                        std::span<const std::uint8_t> kind, std::uint64_t generation) {
    pos_ = pos;
    // Still valid: kept, but the cells were binned after the list's build, so they are
    // binned again at each half-step until the next rebuild (refresh_cells declines).
    if (current(pos, generation) && !check(cl.grid().domain(), pos, kind).stale)
        return false;
    build(cl, pos, kind, generation);
    ++rebuilds_;
    bin_id_ = cl.builds();
    return true;
}

void VerletList::build(const CellList& cl, std::span<const Vec3d> pos,
                       std::span<const std::uint8_t> kind, std::uint64_t generation) {
    using namespace pair_loop_detail;
    for (int a = 0; a < 3; ++a) // 27 cells hold every particle within radius + skin
        if (cl.grid().dims()[a] > 1 && cl.grid().cell_size()[a] < (radius_ + skin_) * (1 - 1e-12))
            throw Error("the neighbour list's cells are smaller than its radius and skin");
    const std::size_t n = pos.size();
    rows_.assign(n, Row{});
    xb_.assign(pos.begin(), pos.end());
    code_.resize(n);
    const Domain& dom = cl.grid().domain();
    tbb::parallel_for(std::size_t(0), n,
                      [&](std::size_t i) { code_[i] = code_of(dom, pos, kind, i); });
    // The reach of the list, a little longer than radius + skin so that the float test at the
    // build (from the cells' offsets) can never drop a pair that the drivers' test (from the
    // positions) later finds within the radius.
    const double reach = (radius_ + skin_) * (1 + 1e-5);
    const float r2 = static_cast<float>(reach * reach);
    const Vec3d size = cl.grid().cell_size();
    const Index* order = cl.order().data();
    const float* const off[3] = {cl.offsets(0), cl.offsets(1), cl.offsets(2)};
    const auto fluid = static_cast<std::uint8_t>(Kind::fluid);
    const auto& per = cl.grid().domain().periodic;
    const bool periodic = per[0] || per[1] || per[2];

    // One search: each thread appends the rows it builds to a buffer of its own (at_[i] is
    // the offset of row i in it, owner[i] the buffer), kept with its capacity from build to
    // build; the rows then point into the buffers. Where a row lies depends on the schedule,
    // what it holds does not.
    using Buffer = Buffers::Buffer;
    for (Buffer& b : buffers_->per_thread) {
        b.j.clear();
        b.sh.clear();
    }
    at_.assign(n, 0);
    std::vector<Buffer*> owner(n, nullptr);
    for_cells(cl, [&](const tbb::blocked_range<std::size_t>& r) {
        Buffer& buf = buffers_->per_thread.local();
        auto part = std::make_unique<NeighborBatch::Part>();
        AdjacentCell adj[27];
        for (std::size_t c = r.begin(); c < r.end(); ++c) {
            if (cl.cell_begin(c) == cl.cell_end(c))
                continue;
            const bool fluid_near = cl.fluid_near(c);
            int na = -1;
            for (std::uint32_t a = cl.cell_begin(c); a < cl.cell_end(c); ++a) {
                const Index i = order[a];
                const bool others = kind[i] == fluid;
                if (!fluid_near && !others)
                    continue; // no fluid within reach: an empty row
                if (na < 0)
                    na = cl.adjacent(c, adj);
                Row& row = rows_[i];
                owner[i] = &buf;
                at_[i] = buf.j.size();
                auto flush = [&](NeighborBatch::Part& p) {
                    buf.j.insert(buf.j.end(), p.j, p.j + p.n);
                    p.n = 0;
                };
                const float o[3] = {off[0][a], off[1][a], off[2][a]};
                for (int which = 0; which < (others ? 2 : 1); ++which) {
                    part->n = 0;
                    for (int q = 0; q < na; ++q) {
                        if (box_distance2(o, adj[q], size) >= r2)
                            continue;
                        const std::uint32_t b = which == 0 ? adj[q].b : adj[q].f;
                        const std::uint32_t e = which == 0 ? adj[q].f : adj[q].e;
                        collect<kSimdDefault>(*part, b, e, i, o, adj[q].d, r2, order, off, flush);
                        if (periodic) { // the entries this cell gave, found as its image
                            flush(*part);
                            buf.sh.resize(buf.j.size(), VerletList::shift_code(adj[q].shift));
                        }
                    }
                    flush(*part); // part 1 follows part 0
                    const auto got = static_cast<std::uint32_t>(buf.j.size() - at_[i]);
                    if (which == 0)
                        row.n0 = got;
                    else
                        row.n1 = got - row.n0;
                }
            }
        }
    });
    entries_ = 0;
    for (Buffer& b : buffers_->per_thread) {
        entries_ += b.j.size();
        b.j.resize(b.j.size() + kPad, Index(0)); // whole vectors at a row's end
        if (periodic)
            b.sh.resize(b.j.size(), std::uint8_t(13)); // 13: no shift
    }
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 8192),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          for (std::size_t i = r.begin(); i < r.end(); ++i)
                              if (const Buffer* b = owner[i]) {
                                  rows_[i].j = b->j.data() + at_[i];
                                  rows_[i].sh = periodic ? b->sh.data() + at_[i] : nullptr;
                              }
                      });
    valid_ = true;
    generation_ = generation;
}

void VerletList::save(StateWriter& w, const CellList& cl) const {
    w.put("valid", std::uint8_t(valid_));
    w.put("rebuilds", rebuilds_);
    w.put("refreshes", refreshes_);
    // Whether the cells are still those of the build (refreshed, not binned again since).
    w.put("cells_of_build", std::uint8_t(valid_ && cl.builds() == bin_id_));
    if (valid_) {
        w.put("build_position", xb_);
        w.put("build_kind", code_);
    }
}

bool VerletList::load(const StateReader& r) {
    valid_ = false;
    rebuilds_ = refreshes_ = 0;
    std::uint8_t valid = 0;
    if (r.has("valid")) { // absent: the checkpoint's run searched the cells
        r.get("valid", valid);
        r.get("rebuilds", rebuilds_);
        r.get("refreshes", refreshes_);
    }
    if (!valid)
        return false;
    std::uint8_t of_build = 0;
    r.get("cells_of_build", of_build);
    loaded_cells_of_build_ = of_build != 0;
    r.get("build_position", xb_);
    r.get("build_kind", code_);
    if (xb_.size() != code_.size())
        r.fail("build_kind", "does not match build_position");
    return true;
}

std::vector<std::uint8_t> VerletList::build_kinds() const {
    std::vector<std::uint8_t> k(code_);
    for (auto& c : k)
        if (c == kUnbinned)
            c = static_cast<std::uint8_t>(Kind::excluded);
    return k;
}

} // namespace sabo
