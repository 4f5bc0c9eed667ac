// Fused pair passes (neighbor/pair_pass.hpp, graph/fuse.hpp): passes sharing one candidate
// search see exactly the batches each sees alone (the same pieces in the same order, so any
// order-dependent sum is the same to the bit), and the engine fuses only nodes whose fusion
// leaves the step's sequential meaning unchanged.
// Breaks tried by hand: handing the other-kind part to every active pass in Fused::batch (a
// free-slip pass then sees walls) fails the first case's fc == c and gc == c; skipping the check
// of the nodes between two members in prepare_pair_nodes fails "a node between them writes what
// the later one reads".
#include "graph/fuse.hpp"
#include "neighbor/cell_list.hpp"
#include "neighbor/pair_pass.hpp"
#include "neighbor_points.hpp"

#include <doctest/doctest.h>

#include <bit>
#include <cstring>

using namespace sabo;

namespace {

/// An order-sensitive digest of every batch a particle sees: each entry's bits folded in turn,
/// and each call's part and length, so two runs agree only if they handed over the same pieces
/// in the same order. Also a float sum, whose rounding depends on the order too.
struct Digest {
    std::vector<std::uint64_t>* hash;
    std::vector<float>* sum;
    const std::vector<std::uint8_t>* kind;
    float r2;
    bool walls; ///< false: fluid neighbours only, for every particle (a free-slip pass)
    bool fluid_particles_only; ///< active only for fluid particles
    struct Acc {
        std::uint64_t h;
        float s;
    };
    float radius2() const { return r2; }
    bool active(Index i) const { return !fluid_particles_only || (*kind)[i] == 0; }
    bool fluid_only(Index i) const { return !walls || (*kind)[i] != 0; }
    void begin(Index i, Acc& a) const {
        a.h = 1469598103934665603ull ^ i;
        a.s = 0.0f;
    }
    static void mix(std::uint64_t& h, std::uint64_t v) { h = (h ^ v) * 1099511628211ull; }
    void batch(Index, Acc& a, const NeighborBatch::Part& p, int which) const {
        mix(a.h, std::uint64_t(which) << 32 | std::uint32_t(p.n));
        for (int k = 0; k < p.n; ++k) {
            mix(a.h, p.j[k]);
            mix(a.h, std::bit_cast<std::uint32_t>(p.dx[k]));
            mix(a.h, std::bit_cast<std::uint32_t>(p.r2[k]));
            a.s += p.r2[k] * p.dy[k];
        }
    }
    void end(Index i, const Acc& a) const {
        (*hash)[i] = a.h;
        (*sum)[i] = a.s;
    }
};

struct Result {
    std::vector<std::uint64_t> hash;
    std::vector<float> sum;
    explicit Result(std::size_t n) : hash(n, 0), sum(n, -1.0f) {}
    bool operator==(const Result& o) const {
        return hash == o.hash &&
               std::memcmp(sum.data(), o.sum.data(), sum.size() * sizeof(float)) == 0;
    }
};

} // namespace

TEST_CASE("fused pair passes see what each sees alone, to the bit") {
    Domain d;
    d.lo = Vec3d(0, 0, 0);
    d.hi = Vec3d(1.0, 0.6, 0.5);
    d.periodic = {true, false, false};
    const double radius = 0.11;
    CellGrid g(d, radius);
    auto x = test::make_points(d, g, 11);
    // A dense clump: lists longer than a batch part (NeighborBatch::kCap), handed over in pieces.
    for (int k = 0; k < 1500; ++k)
        x.push_back(Vec3d(0.5, 0.3, 0.25) + 0.01 * Vec3d(k % 11, (k / 11) % 11, k / 121));
    std::vector<std::uint8_t> kind(x.size(), 0);
    for (std::size_t i = 0; i < x.size(); i += 3)
        kind[i] = static_cast<std::uint8_t>(Kind::boundary);
    // A wall region with no fluid near: its particles' fluid-only passes are idle there.
    for (std::size_t i = 0; i < x.size(); ++i)
        if (x[i].x() < 0.25)
            kind[i] = static_cast<std::uint8_t>(Kind::boundary);
    CellList cl;
    cl.build(g, x, kind);
    const float r2 = static_cast<float>(radius * radius);
    const std::size_t n = x.size();

    // Three passes of different reach: walls for wall particles too (sph.forces' pattern),
    // fluid particles with walls (hbp.strain_rate, no slip), fluid particles without (free slip).
    Result a(n), b(n), c(n), fa(n), fb(n), fc(n);
    const Digest ka{&a.hash, &a.sum, &kind, r2, true, false};
    const Digest kb{&b.hash, &b.sum, &kind, r2, true, true};
    const Digest kc{&c.hash, &c.sum, &kind, r2, false, true};
    gather_batched(cl, ka);
    gather_batched(cl, kb);
    gather_batched(cl, kc);

    int finished = 0;
    auto pa = make_pass(Digest{&fa.hash, &fa.sum, &kind, r2, true, false}, [&] { ++finished; });
    auto pb = make_pass(Digest{&fb.hash, &fb.sum, &kind, r2, true, true}, [&] { ++finished; });
    auto pc = make_pass(Digest{&fc.hash, &fc.sum, &kind, r2, false, true}, [&] { ++finished; });
    PairPass* passes[] = {pa.get(), pb.get(), pc.get()};
    gather_fused(cl, passes);
    CHECK(finished == 3);
    CHECK(fa == a);
    CHECK(fb == b);
    CHECK(fc == c);
    // Inactive particles keep their initial values; active ones saw something.
    long fluid_seen = 0;
    for (Index i = 0; i < n; ++i) {
        if (kind[i] != 0) {
            CHECK(fb.hash[i] == 0);
        } else {
            fluid_seen += fb.hash[i] != (1469598103934665603ull ^ i);
        }
    }
    CHECK(fluid_seen > 1000);

    // Two of them fused, in the other order: still each one's own results.
    Result ga(n), gc(n);
    auto qc = make_pass(Digest{&gc.hash, &gc.sum, &kind, r2, false, true});
    auto qa = make_pass(Digest{&ga.hash, &ga.sum, &kind, r2, true, false});
    PairPass* two[] = {qc.get(), qa.get()};
    gather_fused(cl, two);
    CHECK(ga == a);
    CHECK(gc == c);

    // A pass alone through the interface is the kernel on gather_batched.
    Result ra(n);
    make_pass(Digest{&ra.hash, &ra.sum, &kind, r2, true, false})->run_alone(cl);
    CHECK(ra == a);

    // Different cut-offs are not one search.
    auto far = make_pass(Digest{&ga.hash, &ga.sum, &kind, 0.5f * r2, true, false});
    PairPass* mixed[] = {pa.get(), far.get()};
    CHECK_THROWS_WITH_AS(gather_fused(cl, mixed), doctest::Contains("cut-offs differ"), Error);
}

namespace {

struct Nothing {
    struct Acc {};
    float radius2() const { return 1.0f; }
    bool active(Index) const { return false; }
    bool fluid_only(Index) const { return true; }
    void begin(Index, Acc&) const {}
    void batch(Index, Acc&, const NeighborBatch::Part&, int) const {}
    void end(Index, const Acc&) const {}
};

NodeSpec pair_node(const std::string& name, int stage, float r2 = 1.0f) {
    NodeSpec s;
    s.name = name;
    s.module = name.substr(0, name.find('.'));
    s.stage = stage;
    s.pair_pass(r2, [](NodeContext&) { return make_pass(Nothing{}); });
    return s;
}

NodeSpec plain_node(const std::string& name, int stage) {
    NodeSpec s;
    s.name = name;
    s.module = name.substr(0, name.find('.'));
    s.stage = stage;
    s.body = [](NodeContext&) {};
    return s;
}

std::vector<std::string> names_of(const std::vector<NodeSpec>& specs) {
    std::vector<std::string> out;
    for (const auto& s : specs)
        out.push_back(s.name);
    return out;
}

} // namespace

TEST_CASE("the engine fuses pair nodes only where the step means the same") {
    CellList cl;
    const Shared<const CellList> cells(struct_res("cell_list"), cl);
    using V = std::vector<std::string>;
    auto base = [] {
        std::vector<NodeSpec> s;
        s.push_back(plain_node("cells.bin", stage::kNeighbors));
        s.back().writes("struct:cell_list");
        s.push_back(pair_node("a.forces", stage::kForces));
        s.back().reads("struct:cell_list").reads("field:rho").accumulates("field:accel");
        s.push_back(pair_node("b.rates", stage::kRates));
        s.back().reads("struct:cell_list").reads("field:rho").writes("field:eta");
        return s;
    };

    SUBCASE("side by side: one node where the first in sequential order stood") {
        auto s = base();
        const auto fused = prepare_pair_nodes(s, cells, true);
        CHECK(fused == V{"b.rates+a.forces"});
        CHECK(names_of(s) == V{"cells.bin", "b.rates+a.forces"});
        CHECK(s[1].stage == stage::kRates);
        CHECK(s[1].access.size() == 6);
        CHECK(bool(s[1].body));
    }
    SUBCASE("not fused: every pair node gets a body of its own") {
        auto s = base();
        CHECK(prepare_pair_nodes(s, cells, false).empty());
        CHECK(names_of(s) == V{"cells.bin", "a.forces", "b.rates"});
        CHECK((s[1].body && s[2].body));
    }
    SUBCASE("one reads what the other writes") {
        auto s = base();
        s[1].reads("field:eta");
        CHECK(prepare_pair_nodes(s, cells, true).empty());
        CHECK(s.size() == 3);
    }
    SUBCASE("both accumulate the same field") {
        auto s = base();
        s[2].accumulates("field:accel");
        CHECK(prepare_pair_nodes(s, cells, true).empty());
    }
    SUBCASE("a node between them writes what the later one reads") {
        auto s = base();
        s.push_back(plain_node("c.eos", stage::kEos + 15));
        s.back().reads("field:rho").writes("field:pressure");
        s[1].reads("field:pressure");
        CHECK(prepare_pair_nodes(s, cells, true).empty());
        CHECK(names_of(s) == V{"cells.bin", "a.forces", "b.rates", "c.eos"});
    }
    SUBCASE("a node between them that conflicts only with the earlier one") {
        auto s = base();
        s.push_back(plain_node("c.use", stage::kRates + 5));
        s.back().reads("field:eta").writes("field:other");
        CHECK(prepare_pair_nodes(s, cells, true) == V{"b.rates+a.forces"});
    }
    SUBCASE("a conflicting node between them in another phase only") {
        auto s = base();
        s.push_back(plain_node("c.eos", stage::kEos + 15));
        s.back().phases = phase_bit(Phase::corrector);
        s.back().writes("field:pressure");
        s[1].reads("field:pressure");
        s[1].phases = s[2].phases = phase_bit(Phase::predictor);
        CHECK(prepare_pair_nodes(s, cells, true) == V{"b.rates+a.forces"});
    }
    SUBCASE("different phases or cut-offs") {
        auto s = base();
        s[1].phases = phase_bit(Phase::corrector);
        CHECK(prepare_pair_nodes(s, cells, true).empty());
        auto t = base();
        t[1].pair_radius2 = 2.0f;
        CHECK(prepare_pair_nodes(t, cells, true).empty());
    }
}
