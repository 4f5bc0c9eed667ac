// Rigid-body kinematics of the DEM blocks (PHYSICS.md §4): mass properties from lattice
// particles, the principal frame, and the torque-free rotation (|L| and kinetic energy kept,
// precession, second-order convergence).
#include "blocks/rigid.hpp"

#include <doctest/doctest.h>

#include <vector>

using namespace sabo;

TEST_CASE("mass properties of a lattice-filled box equal the solid box's") {
    const double dp = 0.1, m = 2.0;
    const int nx = 3, ny = 4, nz = 5;
    std::vector<Vec3d> x;
    for (int k = 0; k < nz; ++k)
        for (int j = 0; j < ny; ++j)
            for (int i = 0; i < nx; ++i)
                x.push_back(Vec3d(1.0, -2.0, 0.5) + dp * Vec3d(i + 0.5, j + 0.5, k + 0.5));
    const auto p = mass_properties(x, m, dp);
    const double M = m * nx * ny * nz, a = nx * dp, b = ny * dp, c = nz * dp;
    CHECK(p.mass == doctest::Approx(M));
    CHECK((p.centre - Vec3d(1.0 + a / 2, -2.0 + b / 2, 0.5 + c / 2)).norm() < 1e-12);
    // Point masses plus each particle's cube inertia m dp^2 / 6: the solid box exactly (to
    // round-off), M (b^2 + c^2) / 12 and so on, no products of inertia.
    CHECK(p.inertia(0, 0) == doctest::Approx(M * (b * b + c * c) / 12).epsilon(1e-12));
    CHECK(p.inertia(1, 1) == doctest::Approx(M * (a * a + c * c) / 12).epsilon(1e-12));
    CHECK(p.inertia(2, 2) == doctest::Approx(M * (a * a + b * b) / 12).epsilon(1e-12));
    CHECK(std::abs(p.inertia(0, 1)) + std::abs(p.inertia(0, 2)) + std::abs(p.inertia(1, 2)) <
          1e-12 * p.inertia.norm());
}

TEST_CASE("principal frame diagonalises a rotated inertia tensor") {
    const Quatd r(Eigen::AngleAxisd(0.7, Vec3d(1, 2, -0.5).normalized()));
    const Mat3d Ib = Vec3d(1.0, 2.5, 4.0).asDiagonal();
    const Mat3d I = r.toRotationMatrix() * Ib * r.toRotationMatrix().transpose();
    const auto f = principal_frame(I);
    CHECK((f.moments - Vec3d(1.0, 2.5, 4.0)).norm() < 1e-12);
    const Mat3d back = f.q0.toRotationMatrix().transpose() * I * f.q0.toRotationMatrix();
    CHECK((back - Mat3d(f.moments.asDiagonal())).norm() < 1e-12);
    CHECK(f.q0.toRotationMatrix().determinant() == doctest::Approx(1.0));
}

namespace {
/// 10^4 torque-free steps of an asymmetric body spinning near its intermediate axis (the
/// hardest case: it tumbles).
struct Spin {
    Vec3d moments{1.0, 2.0, 3.0};
    Vec3d L = Vec3d(0.2, 2.0, 0.3); // world frame, constant
    Quatd q0 = Quatd(Eigen::AngleAxisd(0.3, Vec3d(0, 0, 1)));
    Quatd run(double dt, int steps) const {
        Quatd q = q0;
        for (int s = 0; s < steps; ++s)
            q = free_rotation(moments, q, L, dt);
        return q;
    }
};
} // namespace

TEST_CASE("torque-free asymmetric body: |L| and energy kept over 10^4 steps, and it precesses") {
    const Spin b;
    const double dt = 1e-3; // omega dt ~ 1e-3
    Quatd q = b.q0;
    const double e0 = rotational_energy(b.moments, q, b.L);
    const Vec3d Lb0 = q.conjugate() * b.L;
    const Vec3d w0 = angular_velocity(b.moments, q, b.L);
    double max_de = 0, max_dl = 0, max_turn = 0;
    for (int s = 0; s < 10000; ++s) {
        q = free_rotation(b.moments, q, b.L, dt);
        const Vec3d Lb = q.conjugate() * b.L;
        max_de = std::max(max_de, std::abs(rotational_energy(b.moments, q, b.L) - e0) / e0);
        max_dl = std::max(max_dl, std::abs(Lb.norm() - Lb0.norm()) / Lb0.norm());
        const Vec3d w = angular_velocity(b.moments, q, b.L);
        max_turn = std::max(max_turn, std::acos(std::clamp(w.normalized().dot(w0.normalized()),
                                                           -1.0, 1.0)));
    }
    // Issue acceptance: relative drift below 1e-6 over 10^4 steps. |L| is exact by construction
    // (rotations only); the energy error of the splitting is bounded, O(dt^2).
    CHECK(max_dl < 1e-12);
    CHECK(max_de < 1e-6);
    // The angular velocity is not fixed in space: near the intermediate axis it swings by tens
    // of degrees within t = 10 s.
    CHECK(max_turn > 0.3);
}

TEST_CASE("free rotation converges at second order") {
    const Spin b;
    const double T = 2.0;
    const Quatd ref = b.run(T / 16000, 16000);
    const double e1 = b.run(T / 1000, 1000).angularDistance(ref);
    const double e2 = b.run(T / 2000, 2000).angularDistance(ref);
    // Halving dt divides the orientation error by about 4 (3.5 .. 4.5 allows for the reference's
    // own error, 1/64 of e1).
    CHECK(e1 / e2 == doctest::Approx(4.0).epsilon(0.125));
    CHECK(e1 < 1e-5);
}
