// The point sets and the brute-force neighbour search the unit tests of the pair drivers
// share: random points with some on cell faces and on the domain's low edges, and every periodic
// image of every point.
#pragma once
#include "neighbor/cell_list.hpp"

#include <cmath>
#include <random>
#include <vector>

namespace sabo::test {

/// The particles whose neighbours the O(N^2) brute-force reference checks: all of them, or
/// every 5th in a sanitizer build (SABO_SANITIZED), where the drivers under test still run over
/// every particle (their memory accesses are what the sanitizers check) but the reference
/// would take a minute of CI.
#ifdef SABO_SANITIZED
constexpr Index kReferenceStride = 5;
#else
constexpr Index kReferenceStride = 1;
#endif

/// 3000 random points in the domain, 300 on cell faces, 50 on the low x edge (the high edge is
/// outside: [lo, hi)).
inline std::vector<Vec3d> make_points(const Domain& d, const CellGrid& g, unsigned seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<Vec3d> x;
    const Vec3d L = d.length();
    for (int i = 0; i < 3000; ++i)
        x.push_back(d.lo + Vec3d(u(rng) * L[0], u(rng) * L[1], u(rng) * L[2]));
    for (int i = 0; i < 300; ++i) {
        Vec3d p = d.lo + Vec3d(u(rng) * L[0], u(rng) * L[1], u(rng) * L[2]);
        const int a = i % 3;
        p[a] = d.lo[a] + g.cell_size()[a] * std::floor(u(rng) * g.dims()[a]);
        x.push_back(p);
    }
    for (int i = 0; i < 50; ++i)
        x.push_back(d.lo + Vec3d(0, u(rng) * L[1], u(rng) * L[2]));
    return x;
}

/// Calls f(j, r2) for every periodic image of every point j (i itself and its images included),
/// r2 = |x_i - (x_j + shift)|^2 in double: a domain thinner than twice the radius has several
/// images of one point in range, and SPH sums over all of them.
template <class F>
void for_each_image(const Domain& d, const std::vector<Vec3d>& x, Index i, F&& f) {
    const Vec3d L = d.length();
    for (Index j = 0; j < x.size(); ++j)
        for (int s = 0; s < 27; ++s) {
            const int sh[3] = {s % 3 - 1, (s / 3) % 3 - 1, s / 9 - 1};
            bool ok = true;
            Vec3d shift;
            for (int a = 0; a < 3; ++a) {
                ok &= d.periodic[a] || sh[a] == 0;
                shift[a] = sh[a] * L[a];
            }
            if (ok)
                f(j, (x[i] - (x[j] + shift)).squaredNorm());
        }
}

} // namespace sabo::test
