// The probes' gauges (modules/probes/gauges.hpp): the level crossing on samples whose answer is
// known, the level of a lattice layer against its depth, spray that fools the top gauge and not
// the level, each gauge through the cell list against a scan of every particle, and their bits
// for 1, 3 and 7 threads.
#include "probes/gauges.hpp"

#include <doctest/doctest.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

using namespace sabo;

namespace {

/// A particle set with the arrays the gauges read, binned by a cell list (all fluid but
/// those of kind_[i] != 0).
struct Set {
    Domain dom;
    CellGrid grid;
    CellList cells;
    std::vector<Vec3d> pos;
    std::vector<std::uint8_t> kind;
    std::vector<float> rho, pressure;
    std::vector<Vec3f> velocity;
    double mass = 1;

    void add(const Vec3d& x, float r = 1000.0f, std::uint8_t k = 0) {
        pos.push_back(x);
        kind.push_back(k);
        rho.push_back(r);
        pressure.push_back(0.0f);
        velocity.push_back(Vec3f::Zero());
    }
    void bin(double radius) {
        grid = CellGrid(dom, radius);
        cells.build(grid, pos, kind);
    }
    gauges::Particles particles() const { return {pos, rho, pressure, velocity, mass}; }
};

/// Layers k = 0 .. n-1 of a cubic lattice of spacing dp at heights (k + 1/2) dp, infinite in x
/// and y (periodic, 8 dp across): a still layer n dp deep, its top layer dp/2 below the
/// surface as a fill puts it. rho 1000, m = 1000 dp^3: each particle's volume is dp^3.
Set layer(double dp, int n, double radius) {
    Set s;
    s.dom.lo = Vec3d(0, 0, -1);
    s.dom.hi = Vec3d(8 * dp, 8 * dp, 3);
    s.dom.periodic = {true, true, false};
    s.mass = 1000 * dp * dp * dp;
    for (int k = 0; k < n; ++k)
        for (int j = 0; j < 8; ++j)
            for (int i = 0; i < 8; ++i)
                s.add(Vec3d((i + 0.5) * dp, (j + 0.5) * dp, (k + 0.5) * dp));
    s.bin(radius);
    return s;
}

/// The fluid fraction at x from every particle's every periodic image: no cell list.
double fraction_brute(const Set& s, const WendlandC2& w, const Vec3d& x) {
    double f = 0;
    const Vec3d L = s.dom.length();
    for (std::size_t j = 0; j < s.pos.size(); ++j)
        for (int a = -1; a <= 1; ++a)
            for (int b = -1; b <= 1; ++b) {
                if (s.kind[j] != 0 || (a && !s.dom.periodic[0]) || (b && !s.dom.periodic[1]))
                    continue;
                const Vec3d img = s.pos[j] + Vec3d(a * L[0], b * L[1], 0);
                f += s.mass / s.rho[j] * w.w((x - img).norm());
            }
    return f;
}

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
    if (a.size() != b.size())
        return false;
    for (std::size_t k = 0; k < a.size(); ++k)
        if (std::bit_cast<std::uint64_t>(a[k]) != std::bit_cast<std::uint64_t>(b[k]))
            return false;
    return true;
}

} // namespace

TEST_CASE("level_crossing: the first fall below 0.5 going up, linear between samples") {
    // f = 1 up to z = 0.3, then linear to 0 at z = 0.4: 0.5 at z = 0.35 exactly, and the
    // samples (z0 = 0.1, dz = 0.01) lie on that line, so the interpolation is exact up to
    // round-off. Break tried: interpolating from the lower sample the other way, t = (0.5 -
    // f[k+1]) / (f[k] - f[k+1]), reads 0.343 for 0.347 and fails the four cases that cross.
    const double z0 = 0.1, dz = 0.01;
    auto f_of = [](double z) { return std::clamp(1 - (z - 0.3) / 0.1, 0.0, 1.0); };
    std::vector<double> f;
    for (int k = 0; k <= 40; ++k)
        f.push_back(f_of(z0 + k * dz + 0.003)); // samples between the line's breaks
    const double expect = 0.35 - 0.003;
    CHECK(gauges::level_crossing(f, z0, dz) == doctest::Approx(expect).epsilon(1e-12));

    SUBCASE("a ramp at the base (samples start in the floor) does not count as the surface") {
        for (int k = 0; k < 5; ++k)
            f[k] = 0.1 * k; // 0 .. 0.4, then 1
        CHECK(gauges::level_crossing(f, z0, dz) == doctest::Approx(expect).epsilon(1e-12));
    }
    SUBCASE("a wet blob over the surface (spray dense enough to reach 0.5) does not count") {
        f[35] = 0.7;
        f[36] = 0.2;
        CHECK(gauges::level_crossing(f, z0, dz) == doctest::Approx(expect).epsilon(1e-12));
    }
    SUBCASE("dry: no sample reaches 0.5") {
        for (auto& x : f)
            x = std::min(x, 0.49);
        CHECK(std::isnan(gauges::level_crossing(f, z0, dz)));
        CHECK(std::isnan(gauges::level_crossing({}, z0, dz)));
    }
    SUBCASE("wet to the last sample: the last sample's height") {
        f.resize(10);
        CHECK(gauges::level_crossing(f, z0, dz) == doctest::Approx(z0 + 9 * dz));
    }
}

TEST_CASE("level of a still lattice layer: its depth; spray over it fools only the top gauge") {
    const double dp = 0.1;
    const WendlandC2 w(std::sqrt(3.0) * dp); // coefh = 1
    const int n = 10;
    const double H = n * dp;
    Set s = layer(dp, n, w.support());
    const auto p = s.particles();

    // The gather through the cell list sums exactly the particles a scan of every image finds.
    const gauges::Column col = gauges::fraction_column(s.cells, p, w, 0.33, 0.47, -0.5, dp / 4);
    REQUIRE(col.f.size() > 40);
    for (std::size_t k = 0; k < col.f.size(); k += 3)
        CHECK(col.f[k] ==
              doctest::Approx(fraction_brute(s, w, Vec3d(0.33, 0.47, col.z0 + k * col.dz)))
                  .epsilon(1e-12));

    // At z = H the layer is the mirror image of the layers a full lattice would have above it,
    // so f(H) is half the full lattice's sum there, (1 + e) / 2, with e the kernel's lattice-sum
    // error at that point of the lattice's cell (between -1.3e-3 and +4e-4 over the cell, -2e-4
    // here); the fraction falls by 0.46 per dp at the surface, so the crossing is within
    // 1.3e-3 / 2 / 0.46 = 1.4e-3 dp of H, and the linear interpolation between samples a
    // quarter dp apart adds at most f'' dz^2 / 8 / |f'| ~ 1.4e-4 dp (f'' ~ 0.008 / dp^2 there).
    // 0.005 dp is that with margin. Break tried: the threshold 0.45 instead of 0.5 reads
    // H + 0.11 dp and fails.
    const double level = gauges::level(s.cells, p, w, dp, 0.33, 0.47, -0.5);
    CHECK(std::abs(level - H) < 0.005 * dp);
    // The same from a base inside the water (the surface above it; other sample heights), and
    // over a particle column (e there is the largest, -1.3e-3).
    CHECK(std::abs(gauges::level(s.cells, p, w, dp, 0.33, 0.47, 0.52) - H) < 0.005 * dp);
    CHECK(std::abs(gauges::level(s.cells, p, w, dp, 0.05, 0.05, 0.0) - H) < 0.005 * dp);
    // Above the water: dry.
    CHECK(std::isnan(gauges::level(s.cells, p, w, dp, 0.33, 0.47, H + 2 * w.support())));
    CHECK(gauges::top(s.cells, p, 0.33, 0.47, w.h, 0.5 * dp) == doctest::Approx(H));

    // Spray: one particle in four of a lattice layer, 4 dp over the surface (beyond the
    // kernel's reach 2h = 3.46 dp of it). The top gauge reads the spray; the level's samples
    // around the surface do not see it, so its reading keeps its bits.
    Set spray = s;
    for (int j = 0; j < 8; j += 2)
        for (int i = 0; i < 8; i += 2)
            spray.add(Vec3d((i + 0.5) * dp, (j + 0.5) * dp, H + 4 * dp));
    spray.bin(w.support());
    const auto q = spray.particles();
    CHECK(gauges::level(spray.cells, q, w, dp, 0.33, 0.47, -0.5) == level);
    CHECK(gauges::top(spray.cells, q, 0.33, 0.47, w.h, 0.5 * dp) == doctest::Approx(H + 4.5 * dp));
    // The spray's own fraction stays far below 0.5 (a quarter of one layer's peak, 0.43).
    const gauges::Column sc = gauges::fraction_column(spray.cells, q, w, 0.33, 0.47, -0.5, dp / 4);
    double peak = 0;
    for (std::size_t k = 0; k < sc.f.size(); ++k)
        if (sc.z0 + k * sc.dz > H + 2 * dp)
            peak = std::max(peak, sc.f[k]);
    CHECK(peak > 0.02);
    CHECK(peak < 0.2);

    // Particles of other kinds (walls) are no fluid: a wall under the layer changes nothing.
    Set walled = s;
    for (int j = 0; j < 8; ++j)
        for (int i = 0; i < 8; ++i)
            walled.add(Vec3d((i + 0.5) * dp, (j + 0.5) * dp, -0.5 * dp), 1000.0f, 1);
    walled.bin(w.support());
    CHECK(gauges::level(walled.cells, walled.particles(), w, dp, 0.33, 0.47, -0.5) == level);
}

TEST_CASE("a film too thin to reach half the kernel's support reads dry") {
    // One lattice layer's fraction peaks at 0.43 (h = sqrt(3) dp), two layers' at 0.75: the
    // documented limit, a film of one particle layer reads NaN. Two layers' fraction falls to
    // 0.5 at 1.984 dp (a lattice sum, numpy): 0.03 dp allows for that.
    const double dp = 0.1;
    const WendlandC2 w(std::sqrt(3.0) * dp);
    Set one = layer(dp, 1, w.support()), two = layer(dp, 2, w.support());
    CHECK(std::isnan(gauges::level(one.cells, one.particles(), w, dp, 0.3, 0.3, -0.5)));
    CHECK(std::abs(gauges::level(two.cells, two.particles(), w, dp, 0.33, 0.47, -0.5) - 2 * dp) <
          0.03 * dp);
}

TEST_CASE("gauges through the cell list: a scan of every particle's result, the same bits for "
          "any thread count") {
    // Random fluid (and some wall) particles in a box periodic along x, with random density,
    // pressure and velocity; 20 x 20 x 10 cells, enough for every parallel loop to split.
    Set s;
    s.dom.lo = Vec3d(0, 0, 0);
    s.dom.hi = Vec3d(2, 2, 1);
    s.dom.periodic = {true, false, false};
    const WendlandC2 w(0.05);
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int i = 0; i < 40000; ++i) {
        s.add(Vec3d(2 * u(rng), 2 * u(rng), u(rng) * u(rng)), float(900 + 200 * u(rng)),
              i % 10 == 0 ? 1 : 0);
        s.pressure.back() = float(1e4 * u(rng));
        // x spans nine decades, so that the profile's sums of it in double round (floats of
        // one magnitude would add exactly, in any order, and hide the order).
        s.velocity.back() =
            Vec3f(float(std::pow(10.0, 9 * u(rng) - 6)), float(u(rng)), float(u(rng) - 0.5));
    }
    s.mass = 0.02;
    s.bin(w.support());
    REQUIRE(s.grid.cell_count() == 4000);
    const auto p = s.particles();
    const double dp = 0.02;

    auto all = [&] {
        std::vector<double> v;
        for (double x : {0.0, 0.4, 1.99})
            v.push_back(gauges::level(s.cells, p, w, dp, x, 0.7, 0.0));
        v.push_back(gauges::top(s.cells, p, 1.99, 0.7, w.h, 0.5 * dp));
        const auto sh = gauges::shepard(s.cells, p, w, Vec3d(0.01, 1.3, 0.2));
        v.insert(v.end(), {sh.weight, sh.pressure, sh.velocity[0], sh.velocity[1], sh.velocity[2]});
        v.push_back(gauges::front(s.cells, p, 1, 0.0, 0.03, 0.5 * dp));
        const auto pr = gauges::profile(s.cells, p, 2, 0, 0.1, 0.9, 37);
        v.insert(v.end(), pr.begin(), pr.end());
        return v;
    };
    std::vector<double> v1, v3, v7;
    // More threads than a CI machine's cores may exist (the default limit is the core count):
    // other partitions of every parallel loop.
    tbb::global_control threads(tbb::global_control::max_allowed_parallelism, 8);
    tbb::task_arena(1).execute([&] { v1 = all(); });
    tbb::task_arena(3).execute([&] { v3 = all(); });
    tbb::task_arena(7).execute([&] { v7 = all(); });
    // Break tried: the profile's sums by tbb::parallel_reduce (an auto partitioner, whose split
    // follows the threads) instead of parallel_deterministic_reduce: 3 or 7 threads gave other
    // bits than 1 in two of three runs (with velocities of one magnitude, whose double sums
    // are exact, it passed: hence the nine decades).
    CHECK(same_bits(v1, v3));
    CHECK(same_bits(v1, v7));

    // Against scans of every particle (the probes before the cell list), images across x
    // included: the maxima exactly, the sums to round-off (another order).
    double top = -1, front = -1;
    double wsum = 0, psum = 0;
    std::vector<double> sum(37, 0.0), cnt(37, 0.0);
    const double L = 2;
    for (std::size_t j = 0; j < s.pos.size(); ++j) {
        if (s.kind[j] != 0)
            continue;
        const Vec3d& x = s.pos[j];
        for (int a = -1; a <= 1; ++a) {
            const Vec3d img = x + Vec3d(a * L, 0, 0);
            const double hx = 1.99 - img[0], hy = 0.7 - img[1];
            if (hx * hx + hy * hy < w.h * w.h)
                top = std::max(top, x[2] + 0.5 * dp);
            const double r = (Vec3d(0.01, 1.3, 0.2) - img).norm();
            if (r < w.support()) {
                const double wv = w.w(r) * s.mass / s.rho[j];
                wsum += wv;
                psum += wv * s.pressure[j];
            }
        }
        if (x[2] <= 0.03)
            front = std::max(front, x[1] + 0.5 * dp);
        const double b = (x[2] - 0.1) / (0.8 / 37);
        if (b >= 0 && b < 37) {
            sum[std::size_t(b)] += s.velocity[j][0];
            cnt[std::size_t(b)] += 1;
        }
    }
    CHECK(v1[3] == top);
    CHECK(v1[4] == doctest::Approx(wsum).epsilon(1e-12));
    CHECK(v1[5] == doctest::Approx(psum).epsilon(1e-12));
    CHECK(v1[9] == front);
    for (int b = 0; b < 37; ++b)
        CHECK(v1[10 + b] == doctest::Approx(sum[b] / cnt[b]).epsilon(1e-12));
    // The level's samples: the scan's sums too, at the periodic edge x = 1.99.
    const gauges::Column col = gauges::fraction_column(s.cells, p, w, 1.99, 0.7, 0.0, dp / 4);
    REQUIRE(col.f.size() > 100);
    for (std::size_t k = 0; k < col.f.size(); k += 7)
        CHECK(col.f[k] ==
              doctest::Approx(fraction_brute(s, w, Vec3d(1.99, 0.7, col.z0 + k * col.dz)))
                  .epsilon(1e-12));
}
