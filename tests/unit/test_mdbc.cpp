// mDBC's ghost-node density (modules/boundary/mdbc.hpp): the first-order corrected
// interpolation is exact for a linear density field even where the ghost's support is cut by
// the wall, which a Shepard average is not; near-singular sums fall back to Shepard; no fluid
// gives rho0.
#include "boundary/mdbc.hpp"
#include "neighbor/kernel.hpp"

#include <doctest/doctest.h>

#include <vector>

using namespace sabo;

namespace {

struct Lattice {
    std::vector<Vec3d> x;
    std::vector<double> rho;
};

/// Fluid on the dp lattice above z = 0 (points at (i + 1/2) dp), with density
/// rho0 + gz z (a hydrostatic column's profile, exaggerated) and each particle's mass m.
Lattice half_space(double dp, int n, double rho0, double gz) {
    Lattice l;
    for (int k = 0; k < n; ++k)
        for (int j = -n; j < n; ++j)
            for (int i = -n; i < n; ++i) {
                const Vec3d x = dp * Vec3d(i + 0.5, j + 0.5, k + 0.5);
                l.x.push_back(x);
                l.rho.push_back(rho0 + gz * x.z());
            }
    return l;
}

MdbcSums sums_at(const Lattice& l, const Vec3d& g, const WendlandC2& w, double mass) {
    MdbcSums s;
    for (std::size_t j = 0; j < l.x.size(); ++j) {
        const Vec3d dx = g - l.x[j];
        const double r = dx.norm();
        if (r >= w.support())
            continue;
        s.add(dx, w.w(r), w.grad_factor(r), mass / l.rho[j], mass);
    }
    return s;
}

} // namespace

TEST_CASE("mDBC: a linear density is extrapolated exactly into the wall") {
    const double dp = 0.02, rho0 = 1000, gz = -2000; // 4 % over one kernel support
    const WendlandC2 w(std::sqrt(3.0) * dp);
    const Lattice l = half_space(dp, 8, rho0, gz);
    const double mass = rho0 * dp * dp * dp;
    // Wall particles of the first two layers (z = -dp/2, -3 dp/2), their ghosts mirrored across
    // z = 0; off the lattice's columns too (x, y = 0.3 dp).
    for (double zb : {-0.5 * dp, -1.5 * dp}) {
        const Vec3d b(0.3 * dp, 0.3 * dp, zb);
        const Vec3d g(b.x(), b.y(), -zb);
        const MdbcSums s = sums_at(l, g, w, mass);
        // The wall's density may go below rho0 here (gz < 0 at the ghost), so no clamp: rho0 0.
        const MdbcDensity d = mdbc_density(s, b - g, 0.0);
        CHECK(d.how == MdbcHow::corrected);
        // Exact in exact arithmetic (the Taylor expansion of a linear field has no remainder):
        // double round-off over about a hundred terms, far below the 1e-9 bound.
        const double want = rho0 + gz * zb;
        CHECK(d.rho == doctest::Approx(want).epsilon(1e-9));
        // Shepard's value at the ghost is not exact where the support is cut by the wall: it
        // misses by a good part of the gradient across the support (the comparison shows that
        // the test can tell the two apart).
        const double shepard = s.b[0] / s.a(0, 0);
        CHECK(std::abs(shepard - (rho0 + gz * g.z())) > 1e-3 * std::abs(gz * dp));
    }
}

TEST_CASE("mDBC: few neighbours fall back to Shepard, none to rho0, never below rho0") {
    const double dp = 0.02, rho0 = 1000;
    const WendlandC2 w(std::sqrt(3.0) * dp);
    const double mass = rho0 * dp * dp * dp;
    // Two fluid particles in a line: the 4 x 4 matrix has rank 2 (no gradient across the line).
    Lattice l;
    l.x = {Vec3d(0, 0, 0.5 * dp), Vec3d(dp, 0, 0.5 * dp)};
    l.rho = {1010, 1020};
    const Vec3d g(0.2 * dp, 0, 0.5 * dp);
    const MdbcSums s = sums_at(l, g, w, mass);
    const MdbcDensity d = mdbc_density(s, Vec3d(0, 0, -dp), rho0);
    CHECK(d.how == MdbcHow::shepard);
    CHECK(d.rho == doctest::Approx(s.b[0] / s.a(0, 0)).epsilon(1e-12));
    CHECK(d.rho > 1010);
    CHECK(d.rho < 1020);

    const MdbcDensity none = mdbc_density(MdbcSums{}, Vec3d(0, 0, -dp), rho0);
    CHECK(none.how == MdbcHow::none);
    CHECK(none.rho == rho0);

    // A fluid below rho0 (a surface in tension) gives the wall rho0.
    Lattice low = half_space(dp, 6, 990, 0);
    const MdbcDensity clamped = mdbc_density(
        sums_at(low, Vec3d(0, 0, 0.5 * dp), w, 990 * dp * dp * dp), Vec3d(0, 0, -dp), rho0);
    CHECK(clamped.how == MdbcHow::corrected);
    CHECK(clamped.rho == rho0);
}

TEST_CASE("mDBC: the penetration control mirrors only an approach along the wall's normal") {
    const Vec3d to_ghost(0, 0, 0.02); // a floor: the ghost above its wall particle
    // Approaching at 1 m/s with 3 m/s along the floor: the wall rises at 1 m/s, nothing along.
    const Vec3d v = mdbc_wall_velocity(Vec3d(3, 0, -1), to_ghost);
    CHECK(v.x() == 0);
    CHECK(v.y() == 0);
    CHECK(v.z() == doctest::Approx(1.0).epsilon(1e-15));
    // Receding or sliding: the wall stays at rest.
    CHECK(mdbc_wall_velocity(Vec3d(3, 0, 1), to_ghost) == Vec3d::Zero());
    CHECK(mdbc_wall_velocity(Vec3d(3, 0, 0), to_ghost) == Vec3d::Zero());
    // An edge's diagonal ghost: the approach along the diagonal, mirrored along it.
    const Vec3d e = mdbc_wall_velocity(Vec3d(-1, 0, -1), Vec3d(0.02, 0, 0.02));
    CHECK(e.x() == doctest::Approx(1.0).epsilon(1e-12));
    CHECK(e.z() == doctest::Approx(1.0).epsilon(1e-12));
    CHECK(mdbc_wall_velocity(Vec3d(-1, 0, -1), Vec3d::Zero()) == Vec3d::Zero());
}
