// The cell list finds exactly the brute-force neighbour sets, with and without periodic axes,
// including particles on cell faces and on domain edges, and its order is thread-independent.
#include "neighbor/cell_list.hpp"
#include "neighbor/pair_loop.hpp"
#include "neighbor_points.hpp"

#include <doctest/doctest.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <numeric>
#include <optional>
#include <random>
#include <set>
#include <utility>

using namespace sabo;

namespace {

using test::make_points;

/// Every periodic image of j within the radius of i, as (j, r2) pairs.
std::multiset<std::pair<Index, double>> brute_force(const Domain& d, const std::vector<Vec3d>& x,
                                                    Index i, double radius) {
    std::multiset<std::pair<Index, double>> out;
    test::for_each_image(d, x, i, [&](Index j, double r2) {
        if (r2 < radius * radius && !(j == i && r2 == 0))
            out.insert({j, r2});
    });
    return out;
}

/// Records the pairs a kernel is handed, in order, within its radius.
struct Sequence {
    std::vector<std::vector<std::pair<Index, double>>>* out;
    double r2max;
    using Acc = std::vector<std::pair<Index, double>>;
    bool active(Index) const { return true; }
    bool fluid_only(Index) const { return false; }
    double radius2() const { return r2max; }
    void begin(Index, Acc& a) const { a.clear(); }
    void pair(Index, Index j, const Vec3d&, double r2, Acc& a) const { a.push_back({j, r2}); }
    void end(Index i, const Acc& a) const { (*out)[i] = a; }
};
struct SubsetSequence : Sequence {
    const std::vector<Index>* list;
    std::optional<std::span<const Index>> subset() const { return *list; }
};
struct OffsetSequence : Sequence {
    static constexpr bool kCellOffsets = true;
};
struct OffsetSubset : OffsetSequence {
    const std::vector<Index>* list;
    std::optional<std::span<const Index>> subset() const { return *list; }
};

void check_against_brute_force(const Domain& d, double radius) {
    CellGrid g(d, radius);
    auto x = make_points(d, g, 42);
    std::vector<std::uint8_t> kind(x.size(), 0);
    for (std::size_t i = 0; i < x.size(); i += 3)
        kind[i] = static_cast<std::uint8_t>(Kind::boundary);
    CellList cl;
    cl.build(g, x, kind);
    REQUIRE(cl.binned() == x.size());
    // Per-element conditions are counted (one CHECK each at the end: a million CHECKs cost
    // most of this test's time under the sanitizers).
    long unordered = 0, wrong_kind = 0, wrong_r2 = 0, wrong_image = 0, wrong_dist = 0;
    // CSR order is stable: within a cell, fluid first, then the other kinds, each by index.
    for (std::size_t c = 0; c < cl.cells(); ++c) {
        for (auto k = cl.cell_begin(c) + 1; k < cl.fluid_end(c); ++k)
            unordered += !(cl.order()[k - 1] < cl.order()[k]);
        for (auto k = cl.fluid_end(c) + 1; k < cl.cell_end(c); ++k)
            unordered += !(cl.order()[k - 1] < cl.order()[k]);
        for (auto k = cl.cell_begin(c); k < cl.cell_end(c); ++k)
            wrong_kind += (kind[cl.order()[k]] == 0) != (k < cl.fluid_end(c));
    }
    CHECK(unordered == 0);
    CHECK(wrong_kind == 0);
    // slot_of inverts order(), and cell_of_slot finds the cell a slot lies in.
    long wrong_slot = 0;
    for (Index i = 0; i < x.size(); ++i) {
        const std::uint32_t a = cl.slot_of(i);
        wrong_slot += a == CellList::kNoSlot || cl.order()[a] != i ||
                      cl.cell_of_slot(a) != g.cell_of(x[i]);
    }
    CHECK(wrong_slot == 0);
    std::size_t pairs = 0;
    for (Index i = 0; i < x.size(); ++i) {
        std::multiset<std::pair<Index, double>> found;
        cl.for_each_neighbor(i, x, [&](Index j, const Vec3d& dx, double r2) {
            wrong_r2 += dx.squaredNorm() != r2;
            found.insert({j, r2});
        });
        pairs += found.size();
        if (i % test::kReferenceStride)
            continue;
        const auto expect = brute_force(d, x, i, radius);
        // The same images; distances agree to round-off of the shifted difference.
        REQUIRE(found.size() == expect.size());
        auto a = found.begin();
        for (auto b = expect.begin(); b != expect.end(); ++a, ++b) {
            wrong_image += a->first != b->first;
            // doctest::Approx(b).epsilon(1e-12), counted
            wrong_dist += !(std::abs(a->second - b->second) <
                            1e-12 * (1 + std::max(std::abs(a->second), std::abs(b->second))));
        }
    }
    CHECK(wrong_r2 == 0);
    CHECK(wrong_image == 0);
    CHECK(wrong_dist == 0);
    CHECK(pairs > 0);

    // The parallel gather driver (with its cell-box pruning) sees the same images.
    struct Collect {
        std::vector<std::multiset<std::pair<Index, double>>>* out;
        using Acc = std::multiset<std::pair<Index, double>>;
        bool active(Index) const { return true; }
        bool fluid_only(Index) const { return false; }
        void begin(Index, Acc& a) const { a.clear(); }
        void pair(Index, Index j, const Vec3d&, double r2, Acc& a) const { a.insert({j, r2}); }
        void end(Index i, const Acc& a) const { (*out)[i] = a; }
    };
    std::vector<std::multiset<std::pair<Index, double>>> got(x.size());
    gather(cl, std::span<const Vec3d>(x), Collect{&got});
    long gather_wrong = 0;
    for (Index i = 0; i < x.size(); i += 7) {
        const auto expect = brute_force(d, x, i, radius);
        REQUIRE(got[i].size() == expect.size());
        auto a = got[i].begin();
        for (auto b = expect.begin(); b != expect.end(); ++a, ++b)
            gather_wrong += a->first != b->first;
    }
    CHECK(gather_wrong == 0);
    // A kernel that asks for fluid neighbours only sees exactly the fluid subset.
    struct FluidOnly : Collect {
        bool fluid_only(Index) const { return true; }
    };
    std::vector<std::multiset<std::pair<Index, double>>> fluid(x.size());
    gather(cl, std::span<const Vec3d>(x), FluidOnly{{&fluid}});
    long fluid_wrong = 0;
    for (Index i = 0; i < x.size(); i += 7) {
        std::size_t n = 0;
        for (const auto& [j, r2] : brute_force(d, x, i, radius))
            n += kind[j] == 0;
        fluid_wrong += fluid[i].size() != n;
        for (const auto& [j, r2] : fluid[i])
            fluid_wrong += kind[j] != 0;
    }
    CHECK(fluid_wrong == 0);

    // A shorter reach: gather's float pre-test must hand over exactly the pairs, in exactly
    // the order, of the plain double test (for_each_neighbor's cell and slot order, cut at the
    // kernel's radius).
    const double short2 = 0.3 * radius * radius;
    std::vector<std::vector<std::pair<Index, double>>> seq(x.size());
    gather(cl, std::span<const Vec3d>(x), Sequence{&seq, short2});
    long seq_wrong = 0, seq_pairs = 0;
    for (Index i = 0; i < x.size(); i += 5) {
        std::vector<Index> expect;
        cl.for_each_neighbor(i, x, [&](Index j, const Vec3d& dx, double) {
            // gather's separation, (x_i - x_j) - shift, rounds differently from
            // for_each_neighbor's x_i - (x_j + shift) across a periodic boundary: cut on the
            // one gather uses.
            const Vec3d shift = (x[i] - x[j]) - dx;
            if (((x[i] - x[j]) - shift).squaredNorm() < short2)
                expect.push_back(j);
        });
        seq_pairs += seq[i].size();
        seq_wrong += seq[i].size() != expect.size();
        for (std::size_t q = 0; q < std::min(expect.size(), seq[i].size()); ++q)
            seq_wrong += seq[i][q].first != expect[q];
    }
    CHECK(seq_wrong == 0);
    CHECK(seq_pairs > 0);

    // A kernel that names a subset (here every third particle, in a shuffled order) is
    // visited for those alone, each with exactly what the walk over all cells gives it; by
    // both drivers.
    std::vector<Index> subset;
    for (Index i = 0; i < x.size(); i += 3)
        subset.push_back(i);
    std::shuffle(subset.begin(), subset.end(), std::mt19937(7));
    std::vector<std::vector<std::pair<Index, double>>> sub(x.size());
    gather(cl, std::span<const Vec3d>(x), SubsetSequence{{&sub, short2}, &subset});
    std::vector<std::vector<std::pair<Index, double>>> all_b(x.size()), sub_b(x.size());
    gather_pairs(cl, OffsetSequence{{&all_b, short2}});
    gather_pairs(cl, OffsetSubset{{{&sub_b, short2}}, &subset});
    long sub_wrong = 0;
    for (Index i = 0; i < x.size(); ++i) {
        const bool in = i % 3 == 0;
        sub_wrong += in ? sub[i] != seq[i] : !sub[i].empty();
        sub_wrong += in ? sub_b[i] != all_b[i] : !sub_b[i].empty();
    }
    CHECK(sub_wrong == 0);
}

} // namespace

TEST_CASE("cell list neighbours equal brute force, closed domain") {
    Domain d;
    d.lo = Vec3d(-0.3, 0.0, 0.1);
    d.hi = Vec3d(0.5, 0.4, 0.7);
    check_against_brute_force(d, 0.09);
}

TEST_CASE("cell list neighbours equal brute force, periodic axes") {
    Domain d;
    d.lo = Vec3d(0, 0, 0);
    d.hi = Vec3d(0.6, 0.45, 0.5);
    d.periodic = {true, true, false};
    check_against_brute_force(d, 0.1);
    // A periodic slab one cell thick (length between r and 2r) keeps every image once.
    d.hi = Vec3d(0.6, 0.13, 0.5);
    check_against_brute_force(d, 0.1);
}

TEST_CASE("cell list order does not depend on the thread count") {
    Domain d;
    d.hi = Vec3d(1, 1, 1);
    CellGrid g(d, 0.05);
    auto x = make_points(d, g, 7);
    for (int k = 0; k < 40; ++k)
        x.insert(x.end(), x.begin(), x.begin() + 3000); // >100k: many chunks
    std::vector<std::uint8_t> kind(x.size(), 0);
    kind[5] = static_cast<std::uint8_t>(Kind::excluded);
    std::vector<Index> order1, order2;
    tbb::task_arena(1).execute([&] {
        CellList cl;
        cl.build(g, x, kind);
        order1.assign(cl.order().begin(), cl.order().end());
    });
    tbb::task_arena(2).execute([&] {
        CellList cl;
        cl.build(g, x, kind);
        order2.assign(cl.order().begin(), cl.order().end());
    });
    CHECK(order1 == order2);
    CHECK(order1.size() == x.size() - 1); // the excluded particle is not binned
}

TEST_CASE("cell list of many particles in random order equals a stable sort by bucket") {
    // 40,000 particles in no spatial order: several chunks, each spanning most of the grid, so
    // the chunk merging that bounds the histograms' memory runs; the CSR order must still be the
    // unique stable sort by (cell, fluid first), and the offsets the positions in their cells.
    Domain d;
    d.lo = Vec3d(-1.0, 0.0, 0.0);
    d.hi = Vec3d(1.0, 0.5, 0.8);
    d.periodic = {true, false, false};
    CellGrid g(d, 0.05);
    std::mt19937_64 rng(9);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<Vec3d> x;
    std::vector<std::uint8_t> kind;
    for (int i = 0; i < 40000; ++i) {
        x.push_back(d.lo + Vec3d(u(rng) * 2.0, u(rng) * 0.5, u(rng) * 0.8));
        kind.push_back(i % 5 == 0 ? static_cast<std::uint8_t>(Kind::boundary) : 0);
    }
    CellList cl;
    cl.build(g, x, kind);
    std::vector<Index> ref(x.size());
    std::iota(ref.begin(), ref.end(), Index(0));
    auto bucket = [&](Index i) { return 2 * g.cell_of(x[i]) + (kind[i] != 0); };
    std::stable_sort(ref.begin(), ref.end(),
                     [&](Index a, Index b) { return bucket(a) < bucket(b); });
    REQUIRE(cl.binned() == x.size());
    CHECK(std::equal(ref.begin(), ref.end(), cl.order().begin()));
    for (std::size_t s = 0; s < cl.binned(); s += 97) {
        const Index i = cl.order()[s];
        const auto c = g.coords(x[i]);
        for (int a = 0; a < 3; ++a)
            CHECK(cl.offsets(a)[s] ==
                  static_cast<float>(x[i][a] - (d.lo[a] + double(c[a]) * g.cell_size()[a])));
    }
}
