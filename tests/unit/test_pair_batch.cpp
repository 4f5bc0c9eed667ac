// gather_batched (the SIMD driver of the SPH pair loops): the same neighbours as brute force,
// with and without periodic axes; the SIMD and scalar candidate tests agree bit for bit; the
// float separations are exactly antisymmetric and equal to what gather hands a kCellOffsets
// kernel (and gather_pairs, the same kernel on the batched driver); long lists are handed over in
// padded pieces; the SPH terms on batches match a double evaluation of the same sums.
#include "neighbor/cell_list.hpp"
#include "neighbor/pair_loop.hpp"
#include "neighbor_points.hpp"
#include "sph/sph.hpp"
#include "sph_params.hpp"

#include <doctest/doctest.h>

#include <atomic>
#include <map>
#include <random>
#include <set>
#include <tuple>

using namespace sabo;

namespace {

/// (j, dx, dy, dz, r2) as a kernel saw them.
using Entry = std::tuple<Index, float, float, float, float>;
using Seen = std::vector<std::multiset<Entry>>;

struct BatchCollect {
    Seen* out;
    std::vector<std::uint8_t> const* kind;
    float r2;
    mutable std::vector<int>* calls = nullptr;
    /// Conditions that failed in batch(), counted there (it runs on the worker threads; a CHECK
    /// per neighbour also made this the slowest unit test under the sanitizers).
    std::atomic<long>* bad = nullptr;
    using Acc = std::multiset<Entry>;
    bool active(Index) const { return true; }
    bool fluid_only(Index i) const { return (*kind)[i] != 0; }
    float radius2() const { return r2; }
    void begin(Index, Acc& a) const { a.clear(); }
    void batch(Index i, Acc& a, const NeighborBatch::Part& p, int part) const {
        if (p.n % NeighborBatch::kLanes != 0 || p.n > NeighborBatch::kCap + NeighborBatch::kLanes) {
            ++*bad; // a whole number of lanes, at most a full batch plus its padding
            return;
        }
        if (calls)
            ++(*calls)[i];
        long b = 0;
        for (int k = 0; k < p.n; ++k) {
            if (p.j[k] == i) { // padding: zero separation, adds nothing
                b += p.r2[k] != 0.0f || p.dx[k] != 0.0f;
                continue;
            }
            b += ((*kind)[p.j[k]] == 0) != (part == 0); // part 0: fluid neighbours
            a.insert({p.j[k], p.dx[k], p.dy[k], p.dz[k], p.r2[k]});
        }
        if (b)
            *bad += b;
    }
    void end(Index i, const Acc& a) const { (*out)[i] = a; }
};

struct OffsetCollect {
    Seen* out;
    std::vector<std::uint8_t> const* kind;
    static constexpr bool kCellOffsets = true;
    using Acc = std::multiset<Entry>;
    bool active(Index) const { return true; }
    bool fluid_only(Index i) const { return (*kind)[i] != 0; }
    void begin(Index, Acc& a) const { a.clear(); }
    void pair(Index, Index j, const Vec3d& dx, double r2, Acc& a) const {
        a.insert({j, float(dx.x()), float(dx.y()), float(dx.z()), float(r2)});
    }
    void end(Index i, const Acc& a) const { (*out)[i] = a; }
};

void check_domain(const Domain& d, double radius) {
    CellGrid g(d, radius);
    const auto x = test::make_points(d, g, 7);
    std::vector<std::uint8_t> kind(x.size(), 0);
    for (std::size_t i = 0; i < x.size(); i += 4)
        kind[i] = static_cast<std::uint8_t>(Kind::boundary);
    CellList cl;
    cl.build(g, x, kind);
    const float r2 = static_cast<float>(radius * radius);

    Seen simd(x.size()), scalar(x.size()), offs(x.size()), per_pair(x.size());
    std::atomic<long> bad{0};
    gather_batched(cl, BatchCollect{&simd, &kind, r2, nullptr, &bad});
    gather_batched<BatchCollect, false>(cl, BatchCollect{&scalar, &kind, r2, nullptr, &bad});
    CHECK(bad == 0);
    gather(cl, std::span<const Vec3d>(x), OffsetCollect{&offs, &kind});
    gather_pairs(cl, OffsetCollect{&per_pair, &kind}); // a per-pair kernel, batched driver
    std::size_t pairs = 0;
    long missed = 0, extra = 0, not_antisymmetric = 0; // counted: one CHECK each at the end
    for (Index i = 0; i < x.size(); ++i) {
        // Bit for bit: SIMD and scalar candidate tests, and the per-pair driver's offsets mode.
        REQUIRE(simd[i] == scalar[i]);
        REQUIRE(simd[i] == offs[i]);
        REQUIRE(per_pair[i] == offs[i]);
        // Brute force in double: every neighbour clearly inside is found, nothing clearly
        // outside is (the float separation is within about 1e-7 of a cell size: a pair within
        // 1e-5 of the radius may go either way).
        if (i % test::kReferenceStride == 0) {
            std::multiset<Index> inner, outer, got;
            test::for_each_image(d, x, i, [&](Index j, double r2) {
                if (j == i || (kind[i] != 0 && kind[j] != 0))
                    return;
                const double q = r2 / (radius * radius);
                if (q < 1 - 1e-5)
                    inner.insert(j);
                if (q < 1 + 1e-5)
                    outer.insert(j);
            });
            for (const auto& e : simd[i])
                got.insert(std::get<0>(e));
            missed += !std::includes(got.begin(), got.end(), inner.begin(), inner.end());
            extra += !std::includes(outer.begin(), outer.end(), got.begin(), got.end());
        }
        // Antisymmetric to the last bit: j sees i at exactly -dx.
        for (const auto& [j, dx, dy, dz, q] : simd[i]) {
            if (kind[j] != 0 && kind[i] != 0)
                continue;
            const Entry back{i, -dx, -dy, -dz, q};
            if (kind[j] == 0 || kind[i] == 0)
                not_antisymmetric += simd[j].count(back) == 0;
        }
        pairs += simd[i].size();
    }
    CHECK(missed == 0);
    CHECK(extra == 0);
    CHECK(not_antisymmetric == 0);
    CHECK(pairs > x.size() * 10);
}

} // namespace

TEST_CASE("gather_batched: brute-force neighbours, bitwise SIMD = scalar = per-pair offsets") {
    Domain d;
    d.lo = Vec3d(-0.3, 0.0, 0.1);
    d.hi = Vec3d(0.5, 0.4, 0.7);
    check_domain(d, 0.09);
    d.periodic = {true, false, true};
    check_domain(d, 0.09);
    // Two cells across a periodic axis: both neighbours of a cell are the same cell.
    d.hi = Vec3d(-0.3 + 0.2, 0.4, 0.7);
    d.periodic = {true, true, false};
    check_domain(d, 0.09);
}

namespace {
/// n points uniform in the cube [lo, hi)^3 (seeded): a cluster whose particles see most of the
/// others, for lists longer than one NeighborBatch piece.
std::vector<Vec3d> cluster(int n, double lo, double hi, unsigned seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(lo, hi);
    std::vector<Vec3d> x;
    for (int i = 0; i < n; ++i)
        x.push_back(Vec3d(u(rng), u(rng), u(rng)));
    return x;
}
} // namespace

TEST_CASE("gather_batched hands a long neighbour list over in padded pieces") {
    // 1300 particles in a cube a third of the radius wide: each has 1299 neighbours, more
    // than two full batches.
    Domain d;
    d.hi = Vec3d(1, 1, 1);
    const double radius = 0.3;
    CellGrid g(d, radius);
    const std::vector<Vec3d> x = cluster(1300, 0.4, 0.5, 3);
    std::vector<std::uint8_t> kind(x.size(), 0);
    CellList cl;
    cl.build(g, x, kind);
    Seen seen(x.size());
    std::vector<int> calls(x.size(), 0);
    std::atomic<long> bad{0};
    BatchCollect k{&seen, &kind, float(radius * radius), &calls, &bad};
    gather_batched(cl, k);
    CHECK(bad == 0);
    long wrong = 0;
    for (Index i = 0; i < x.size(); ++i)
        wrong += seen[i].size() != x.size() - 1 ||
                 calls[i] != (int(x.size()) - 1 + NeighborBatch::kCap - 1) / NeighborBatch::kCap;
    CHECK(wrong == 0);
}

namespace {
/// The pieces one particle's neighbours were handed over in, in order: (part, its j's).
struct PieceLog {
    std::vector<std::vector<std::pair<int, std::vector<Index>>>>* out;
    float r2;
    using Acc = std::vector<std::pair<int, std::vector<Index>>>;
    bool active(Index) const { return true; }
    bool fluid_only(Index) const { return false; }
    float radius2() const { return r2; }
    void begin(Index, Acc& a) const { a.clear(); }
    void batch(Index, Acc& a, const NeighborBatch::Part& p, int part) const {
        a.push_back({part, std::vector<Index>(p.j, p.j + p.n)});
    }
    void end(Index i, const Acc& a) const { (*out)[i] = a; }
};
} // namespace

TEST_CASE("SIMD and scalar candidate tests hand a long list over in the same pieces") {
    // 1400 particles in a cube 0.2 wide, half of them boundary, most within reach of each
    // other: both parts outgrow one piece (kCap), and each piece's lanes decide the kernels'
    // lane sums, so the two candidate tests must cut them at the same entries. (Before they did, the scalar test cut at kCap
    // entries and the SIMD one at the vector after kCap - kLanes: this failed.)
    Domain d;
    d.hi = Vec3d(1, 1, 1);
    const double radius = 0.3;
    CellGrid g(d, radius);
    const std::vector<Vec3d> x = cluster(1400, 0.35, 0.55, 5);
    std::vector<std::uint8_t> kind(x.size(), 0);
    for (std::size_t i = 0; i < x.size(); i += 2)
        kind[i] = static_cast<std::uint8_t>(Kind::boundary);
    CellList cl;
    cl.build(g, x, kind);
    std::vector<std::vector<std::pair<int, std::vector<Index>>>> simd(x.size()), scalar(x.size());
    gather_batched<PieceLog, pair_loop_detail::kSimdDefault>(cl, PieceLog{&simd, 0.09f});
    gather_batched<PieceLog, false>(cl, PieceLog{&scalar, 0.09f});
    long differ = 0, multi = 0;
    for (Index i = 0; i < x.size(); ++i) {
        differ += simd[i] != scalar[i];
        multi += simd[i].size() > 2;
    }
    CHECK(differ == 0);
    CHECK(multi > 0); // some particle's parts did span several pieces
}

TEST_CASE("SPH terms on batches match a double evaluation of the same sums") {
    const SphParams p = test::water_params();
    const WendlandC2 w(p.h);
    const SphConst c(p, w);
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-1, 1);
    // One fluid particle and 150 neighbours (fluid), random state.
    NeighborBatch::Part part;
    part.n = 0;
    std::vector<float> vel(3 * 151), rho(151), pr(151);
    for (int j = 0; j < 151; ++j) {
        for (int a = 0; a < 3; ++a)
            vel[3 * j + a] = float(u(rng));
        rho[j] = float(1000 + 20 * u(rng));
        pr[j] = tait_pressure(p, rho[j]);
    }
    std::vector<Vec3d> dxs;
    while (part.n < 150) {
        const Vec3d dx = 2 * p.h * Vec3d(u(rng), u(rng), u(rng));
        if (dx.squaredNorm() >= 4 * p.h * p.h * 0.999)
            continue;
        const Vec3f f = dx.cast<float>();
        part.j[part.n] = Index(part.n + 1);
        part.dx[part.n] = f.x();
        part.dy[part.n] = f.y();
        part.dz[part.n] = f.z();
        part.r2[part.n] = sph_dot(f.x(), f.y(), f.z(), f.x(), f.y(), f.z());
        dxs.push_back(f.cast<double>());
        ++part.n;
    }
    while (part.n % NeighborBatch::kLanes) { // padding
        part.j[part.n] = 0;
        part.dx[part.n] = part.dy[part.n] = part.dz[part.n] = part.r2[part.n] = 0;
        ++part.n;
    }
    const SphSelf si{vel[0], vel[1], vel[2], rho[0], pr[0]};
    SphLanes acc;
    acc.clear();
    sph_batch<true, true>(c, si, part, SphNeighbours{vel.data(), rho.data(), pr.data()}, acc);
    const SphPairTerms t = acc.reduce();
    // The same sums in double from the formulas of PHYSICS.md §1.
    Vec3d a = Vec3d::Zero();
    double drho = 0, abs_a = 0, abs_drho = 0; // sums of |term|: the scale of round-off
    const Vec3d vi(vel[0], vel[1], vel[2]);
    for (int k = 0; k < 150; ++k) {
        const int j = k + 1;
        const Vec3d dx = dxs[k], vj(vel[3 * j], vel[3 * j + 1], vel[3 * j + 2]);
        const double r = dx.norm(), F = w.grad_factor(r);
        const double dot = (vi - vj).dot(dx), rr = r * r + p.eta2();
        const double mu = p.h * dot / rr;
        const double visc =
            dot < 0 ? (-p.alpha_h * p.c0 * mu + p.beta_h * mu * mu) / (0.5 * (rho[0] + rho[j])) : 0;
        const Vec3d term = p.mass * ((pr[0] + pr[j]) / (double(rho[0]) * rho[j]) + visc) * F * dx;
        a -= term;
        abs_a += term.norm();
        const double rhoH =
            p.rho0 * (std::pow(1 + p.rho0 * (-p.g_hydro.dot(dx)) / p.B, 1 / p.gamma) - 1);
        const double c1 = p.mass * rho[0] / rho[j] * dot * F;
        const double c2 = 2 * p.delta * p.h * p.c0 * ((rho[0] - rho[j]) + rhoH) * F * r * r / rr *
                          p.mass / rho[j];
        drho += c1 + c2;
        abs_drho += std::abs(c1) + std::abs(c2);
    }
    // Float against double: each term carries ~20 float roundings (~1e-6 relative) and the
    // 150-term sums add at most n eps of the sum of |terms|; 2e-5 of that sum bounds both
    // (a wrong formula or a lost term is off by far more).
    CHECK((t.accel.cast<double>() - a).norm() < 2e-5 * abs_a);
    CHECK(std::abs(t.drho - drho) < 2e-5 * abs_drho);
    CHECK(a.norm() > 1e-3 * abs_a); // the check is not vacuous
}
