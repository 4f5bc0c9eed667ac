// The neighbour lists with a skin (neighbor/verlet_list.hpp) through gather_batched: the same
// neighbours as brute force, also after the particles have moved less than half the skin
// without a rebuild, and then the cells' own drivers on cells that were refreshed instead of
// binned again; a rebuild when one moves further, changes kind or the store is renumbered; the SIMD
// and the scalar test of a row agree bit for bit; the separations are exactly antisymmetric; a
// particle that sees all kinds but whose row holds only fluid takes the cell search.
#include "neighbor/cell_list.hpp"
#include "neighbor/pair_loop.hpp"
#include "neighbor/verlet_list.hpp"
#include "neighbor_points.hpp"

#include <doctest/doctest.h>

#include <array>
#include <atomic>
#include <map>
#include <random>
#include <set>

using namespace sabo;

namespace {

/// (j, dx, dy, dz, r2) as a kernel saw them, per particle.
using Entry = std::tuple<Index, float, float, float, float>;
using Seen = std::vector<std::vector<Entry>>;

struct Collect {
    Seen* out;
    const std::vector<std::uint8_t>* kind;
    float r2;
    bool all = false; ///< every particle sees every kind (else non-fluid ones see fluid only)
    std::atomic<long>* bad;
    using Acc = std::vector<Entry>;
    bool active(Index) const { return true; }
    bool fluid_only(Index i) const { return !all && (*kind)[i] != 0; }
    float radius2() const { return r2; }
    void begin(Index, Acc& a) const { a.clear(); }
    void batch(Index i, Acc& a, const NeighborBatch::Part& p, int part) const {
        *bad += p.n % NeighborBatch::kLanes != 0;
        for (int k = 0; k < p.n; ++k) {
            if (p.j[k] == i) { // padding
                *bad += p.r2[k] != 0.0f;
                continue;
            }
            *bad += ((*kind)[p.j[k]] == 0) != (part == 0);
            a.push_back({p.j[k], p.dx[k], p.dy[k], p.dz[k], p.r2[k]});
        }
    }
    void end(Index i, const Acc& a) const { (*out)[i] = a; }
};

/// The per-pair form (gather, exact separations from the positions), as Collect records.
struct PairCollect {
    Seen* out;
    const std::vector<std::uint8_t>* kind;
    double r2;
    using Acc = std::vector<Entry>;
    bool active(Index) const { return true; }
    bool fluid_only(Index i) const { return (*kind)[i] != 0; }
    double radius2() const { return r2; }
    void begin(Index, Acc& a) const { a.clear(); }
    void pair(Index, Index j, const Vec3d& dx, double q, Acc& a) const {
        a.push_back({j, float(dx[0]), float(dx[1]), float(dx[2]), float(q)});
    }
    void end(Index i, const Acc& a) const { (*out)[i] = a; }
};

struct Setup {
    Domain d;
    double radius = 0.09, skin = 0.018;
    std::vector<Vec3d> x;
    std::vector<std::uint8_t> kind;
};

Setup make_setup(std::array<bool, 3> periodic = {false, false, false}, double xhi = 0.5) {
    Setup s;
    s.d.lo = Vec3d(-0.3, 0.0, 0.1);
    s.d.hi = Vec3d(xhi, 0.4, 0.7);
    s.d.periodic = periodic;
    const CellGrid g(s.d, s.radius, s.radius + s.skin);
    for (const Vec3d& p : test::make_points(s.d, g, 11))
        s.x.push_back(p);
    s.kind.assign(s.x.size(), 0);
    for (std::size_t i = 0; i < s.x.size(); i += 4)
        s.kind[i] = static_cast<std::uint8_t>(Kind::boundary);
    return s;
}

/// Compares the listed neighbours of every particle with brute force over every periodic image
/// at positions x: each image within the radius found once (those within 1e-5 of the radius
/// may go either way: both tests round), nothing else, at a separation within 1e-6 of the radius
/// of the double one; and exactly antisymmetric (j sees i at -dx, to the bit).
void compare(const Setup& s, const std::vector<Vec3d>& x, const Seen& listed, bool all) {
    const Vec3d L = s.d.length();
    long missed = 0, extra = 0, not_antisymmetric = 0;
    std::size_t pairs = 0;
    std::vector<std::multiset<Entry>> sets(x.size());
    for (Index i = 0; i < x.size(); ++i)
        sets[i] = std::multiset<Entry>(listed[i].begin(), listed[i].end());
    std::vector<Vec3d> shifts; // the images a periodic axis makes
    for (int c = 0; c < 27; ++c) {
        const int sh[3] = {c % 3 - 1, (c / 3) % 3 - 1, c / 9 - 1};
        bool ok = true;
        for (int a = 0; a < 3; ++a)
            ok &= s.d.periodic[a] || sh[a] == 0;
        if (ok)
            shifts.push_back(Vec3d(sh[0] * L[0], sh[1] * L[1], sh[2] * L[2]));
    }
    for (Index i = 0; i < x.size(); ++i) {
        pairs += listed[i].size();
        for (const auto& [j, dx, dy, dz, r2] : listed[i])
            if (all || s.kind[j] == 0 || s.kind[i] == 0)
                not_antisymmetric += sets[j].count(Entry{i, -dx, -dy, -dz, r2}) == 0;
        if (i % test::kReferenceStride != 0)
            continue; // the brute force for every 5th particle in a sanitizer build
        // Brute force: (j, separation, required) of every image in reach.
        std::vector<std::tuple<Index, Vec3d, bool>> want;
        for (Index j = 0; j < x.size(); ++j) {
            if (j == i || (!all && s.kind[i] != 0 && s.kind[j] != 0))
                continue;
            for (const Vec3d& shift : shifts) {
                const Vec3d d = x[i] - (x[j] + shift);
                const double q = d.norm() / s.radius;
                if (q < 1 + 1e-5)
                    want.push_back({j, d, q < 1 - 1e-5});
            }
        }
        std::vector<bool> used(want.size(), false);
        for (const auto& [j, dx, dy, dz, r2] : listed[i]) {
            bool found = false;
            for (std::size_t w = 0; w < want.size() && !found; ++w) {
                const auto& [wj, d, req] = want[w];
                if (used[w] || wj != j)
                    continue;
                if (std::abs(dx - d[0]) < 1e-6 * s.radius &&
                    std::abs(dy - d[1]) < 1e-6 * s.radius && std::abs(dz - d[2]) < 1e-6 * s.radius)
                    used[w] = found = true;
            }
            extra += !found;
        }
        for (std::size_t w = 0; w < want.size(); ++w)
            missed += std::get<2>(want[w]) && !used[w];
    }
    CHECK(missed == 0);
    CHECK(extra == 0);
    CHECK(not_antisymmetric == 0);
    CHECK(pairs > x.size() * 10);
}

/// gather_batched through the list, SIMD and scalar (which must agree bit for bit).
Seen listed(const CellList& cl, const Setup& s, bool all) {
    Seen simd(s.x.size()), scalar(s.x.size());
    std::atomic<long> bad{0};
    const float r2 = float(s.radius * s.radius);
    gather_batched(cl, Collect{&simd, &s.kind, r2, all, &bad});
    gather_batched<Collect, false>(cl, Collect{&scalar, &s.kind, r2, all, &bad});
    CHECK(bad == 0);
    long differ = 0;
    for (std::size_t i = 0; i < simd.size(); ++i)
        differ += simd[i] != scalar[i];
    CHECK(differ == 0);
    return simd;
}

void check_list(Setup s) {
    const CellGrid g(s.d, s.radius, s.radius + s.skin);
    VerletList vl;
    vl.configure(s.radius, s.skin);
    CellList cl;
    cl.attach(&vl);
    cl.build(g, s.x, s.kind);
    CHECK(cl.verlet() == nullptr); // not built yet: the drivers search the cells
    CHECK(vl.update(cl, s.x, s.kind, 1));
    REQUIRE(cl.verlet() == &vl);
    CHECK(vl.rebuilds() == 1);
    compare(s, s.x, listed(cl, s, false), false);
    // Every particle seeing every kind: the boundary particles' rows hold fluid only, so they
    // take the cell search (the same neighbours).
    compare(s, s.x, listed(cl, s, true), true);

    // Every particle moved by less than half the skin (each in a random direction; some
    // across cell faces): no rebuild, and still every neighbour within the radius.
    std::mt19937_64 rng(5);
    std::normal_distribution<double> n01;
    std::uniform_real_distribution<double> u(0.0, 0.49 * s.skin);
    std::vector<Vec3d> moved = s.x;
    auto within = [&](const Vec3d& q) { // inside, and not wrapped across a periodic axis
        return ((q - s.d.lo).array() >= 0).all() && ((s.d.hi - q).array() > 0).all();
    };
    for (Vec3d& p : moved) {
        const Vec3d dir = Vec3d(n01(rng), n01(rng), n01(rng)).normalized();
        const Vec3d q = p + u(rng) * dir;
        if (within(q))
            p = q;
    }
    // The cells are not binned again: their offsets follow the particles (refresh_cells),
    // which now lie up to the largest move outside the cells they were binned in.
    CHECK(vl.refresh_cells(cl, moved, s.kind, 1));
    CHECK(cl.drift() > 0.3 * s.skin);
    CHECK(cl.drift() <= 0.5 * s.skin);
    Setup at = s;
    at.x = moved;
    compare(at, moved, listed(cl, at, false), false);
    // The cells' own drivers on the refreshed cells: every pair within the radius found (their
    // test of a cell's box widened by the drift), at the current separations.
    cl.attach(nullptr);
    compare(at, moved, listed(cl, at, false), false);
    Seen exact(moved.size());
    gather(cl, std::span<const Vec3d>(moved), PairCollect{&exact, &s.kind, s.radius * s.radius});
    compare(at, moved, exact, false);
    cl.attach(&vl);
    // Binned again, the still-valid list is kept; the cells are then no longer those of its
    // build, so they are binned at every half-step until the next rebuild.
    cl.build(g, moved, s.kind);
    CHECK_FALSE(vl.update(cl, moved, s.kind, 1));
    CHECK_FALSE(vl.refresh_cells(cl, moved, s.kind, 1));

    // One particle further than half the skin: rebuilt.
    Index far = 0;
    while (!within(moved[far] + Vec3d(0.6 * s.skin, 0, 0)))
        ++far;
    moved[far] += Vec3d(0.6 * s.skin, 0, 0);
    cl.build(g, moved, s.kind);
    CHECK(vl.update(cl, moved, s.kind, 1));
    CHECK(vl.rebuilds() == 2);
    // A kind that changed, and a renumbered store (another generation): rebuilt.
    std::vector<std::uint8_t> kind = s.kind;
    kind[1] = static_cast<std::uint8_t>(Kind::excluded);
    cl.build(g, moved, kind);
    CHECK(vl.update(cl, moved, kind, 1));
    cl.build(g, moved, s.kind);
    CHECK(vl.update(cl, moved, s.kind, 1));
    CHECK_FALSE(vl.update(cl, moved, s.kind, 1));
    CHECK(vl.update(cl, moved, s.kind, 2));
    vl.invalidate();
    CHECK(cl.verlet() == nullptr);
}

} // namespace

TEST_CASE(
    "verlet list: the cells' neighbours, valid while particles move less than half the skin") {
    check_list(make_setup());
    // Periodic axes: entries found as images carry their shift.
    check_list(make_setup({true, false, true}));
    // Two cells across a periodic axis (both neighbours of a cell are the same cell), and one.
    check_list(make_setup({true, true, false}, -0.3 + 0.22));
    check_list(make_setup({true, false, false}, -0.3 + 0.15));
}

TEST_CASE("verlet list: the cells must reach the radius and the skin") {
    Setup s = make_setup();
    VerletList vl;
    vl.configure(s.radius, s.skin);
    CellList cl;
    cl.build(CellGrid(s.d, s.radius), s.x, s.kind); // cells of the radius alone
    CHECK_THROWS(vl.update(cl, s.x, s.kind, 1));
}
