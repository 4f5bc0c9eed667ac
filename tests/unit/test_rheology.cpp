// HBP rheology (PHYSICS.md §3): the apparent viscosity against its formula and limits, the
// shear-rate magnitude of simple shear and rotation, and the SPH velocity gradient and viscous
// terms on a lattice against the continuum values they approximate.
#include "hbp/rheology.hpp"
#include "neighbor/kernel.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <functional>

using namespace sabo;

namespace {

Rheology hbp(double K, double n, double m, double tau_y) {
    Rheology r;
    r.model = Rheology::Model::hbp;
    r.K = K;
    r.n = n;
    r.m = m;
    r.coh = tau_y;
    return r;
}

/// Sum over the lattice neighbours of a particle at the origin (dp = 1, unit volumes).
void lattice(double h, const std::function<void(const Vec3d& xj, double r)>& f) {
    const int n = static_cast<int>(std::ceil(2 * h)) + 1;
    for (int i = -n; i <= n; ++i)
        for (int j = -n; j <= n; ++j)
            for (int k = -n; k <= n; ++k) {
                const Vec3d x(i, j, k);
                const double r = x.norm();
                if (r > 0 && r < 2 * h)
                    f(x, r);
            }
}

} // namespace

TEST_CASE("HBP viscosity follows its formula") {
    const Rheology r = hbp(0.01, 1.5, 10, 25);
    for (double gd : {1e-4, 1e-2, 0.3, 1.0, 7.0, 150.0}) {
        const double expect = 0.01 * std::pow(gd, 0.5) + 25 * (1 - std::exp(-10 * gd)) / gd;
        // Same formula in another arrangement: only round-off differs.
        CHECK(r.viscosity(gd, 25) == doctest::Approx(expect).epsilon(1e-12));
    }
}

TEST_CASE("HBP viscosity at small shear rate takes the limit K + m tau_y") {
    const Rheology r = hbp(2.0, 1.0, 100, 10);
    CHECK(r.viscosity(0.0, 10) == 2.0 + 100 * 10);
    CHECK(r.viscosity(1e-9, 10) == 2.0 + 100 * 10);
    // Just above the switch (1e-6 1/s) the formula agrees with the limit to O(m gd) = 1e-4.
    CHECK(r.viscosity(1.01e-6, 10) == doctest::Approx(1002.0).epsilon(1e-4));
    CHECK(r.viscosity(0.99e-6, 10) == 1002.0);
}

TEST_CASE("HBP with tau_y = 0 and n = 1 is Newtonian to the bit") {
    Rheology newt;
    newt.model = Rheology::Model::newtonian;
    newt.K = 0.37;
    const Rheology r = hbp(0.37, 1.0, 100, 0);
    for (double gd : {0.0, 1e-7, 1e-3, 0.5, 3.0, 1e4})
        CHECK(r.viscosity(gd, r.yield_stress(1e3)) == newt.viscosity(gd, 0));
}

TEST_CASE("HBP approaches ideal Bingham as m grows") {
    Rheology bingham;
    bingham.model = Rheology::Model::bingham;
    bingham.K = 1;
    for (double gd : {0.01, 0.1, 1.0, 10.0}) {
        const double ideal = bingham.viscosity(gd, 10);
        double prev = std::abs(hbp(1, 1, 10, 10).viscosity(gd, 10) - ideal);
        for (double m : {100.0, 1e3, 1e4}) {
            const double err = std::abs(hbp(1, 1, m, 10).viscosity(gd, 10) - ideal);
            // The gap is tau_y exp(-m gd) / gd: it shrinks with m, to zero in double precision.
            CHECK(err <= prev);
            CHECK(err == doctest::Approx(10 * std::exp(-m * gd) / gd).epsilon(1e-6).scale(1e-12));
            prev = err;
        }
    }
}

TEST_CASE("Mohr-Coulomb yield stress and the viscosity cap") {
    Rheology r = hbp(0.01, 1.5, 10, 0);
    r.coh = 50;
    r.tan_phi = std::tan(40 * std::numbers::pi / 180);
    r.lambda_p = 0.5;
    CHECK(r.yield_stress(-300) == 50);
    CHECK(r.yield_stress(2000) == doctest::Approx(50 + 0.5 * 2000 * 0.8390996311772800));
    r.eta_max = 5;
    bool capped = false;
    CHECK(r.viscosity(1e-3, 100, &capped) == 5);
    CHECK(capped);
    CHECK(r.viscosity(1e3, 100, &capped) < 5);
    CHECK_FALSE(capped);
}

TEST_CASE("shear-rate magnitude: simple shear gives the rate, rotation and expansion give zero") {
    Mat3f shear = Mat3f::Zero();
    shear(0, 1) = 3.5f; // u = 3.5 y
    CHECK(shear_rate(shear) == doctest::Approx(3.5).epsilon(1e-6));
    Mat3f rot = Mat3f::Zero();
    rot(0, 1) = -2.0f; // rigid rotation about z
    rot(1, 0) = 2.0f;
    CHECK(shear_rate(rot) == 0.0f);
    CHECK(shear_rate(0.7f * Mat3f::Identity()) == doctest::Approx(0.0).scale(1e-6));
    Mat3f ext = Mat3f::Zero(); // uniaxial extension: D' = diag(2, -1, -1) e, |gd| = sqrt(12) e
    ext(0, 0) = 2.0f;
    ext(1, 1) = -1.0f;
    ext(2, 2) = -1.0f;
    CHECK(shear_rate(ext) == doctest::Approx(std::sqrt(12.0)).epsilon(1e-6));
}

TEST_CASE("SPH velocity gradient of a linear field on a lattice") {
    // Unit lattice, h = sqrt(3). The SPH gradient of v = A x at the origin is A M with the
    // lattice's gradient moment M = -sum_j F(r_j) x_j x_j^T, which the continuum makes I. M is
    // summed here in double, on its own: the lattice is cubic, so M = m I to round-off, and m
    // differs from 1 by the quadrature error of the kernel sum (0.25 % at this h; 1 % bounds it
    // for any support of over 100 points).
    const double h = std::sqrt(3.0);
    WendlandC2 w(h);
    Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
    lattice(h, [&](const Vec3d& xj, double r) { M -= w.grad_factor(r) * xj * xj.transpose(); });
    const double m = M(0, 0);
    CHECK((M - m * Eigen::Matrix3d::Identity()).norm() < 1e-12);
    CHECK(std::abs(m - 1.0) < 0.01);
    Mat3f A;
    A << 0.1f, 2.0f, -0.3f, 0.5f, -0.2f, 1.0f, 0.0f, 0.4f, 0.1f;
    Mat3f G = Mat3f::Zero();
    lattice(h, [&](const Vec3d& xj, double r) {
        const Vec3f vj = A * xj.cast<float>(); // v_i = 0 at the origin
        add_gradient_term(G, static_cast<float>(w.grad_factor(r)), vj, (-xj).cast<float>());
    });
    // The float sum of about 170 terms against the double one: 1e-5 of |A| bounds its round-off
    // (n eps |terms| ~ 1e-5), while a wrong sign, factor or transpose is off by O(|A|).
    CHECK((G.cast<double>() - A.cast<double>() * M).norm() <= 1e-5 * A.norm());
    // A pure rotation has no shear rate in the SPH estimate either.
    Mat3f rot = Mat3f::Zero();
    rot(0, 1) = -1.0f;
    rot(1, 0) = 1.0f;
    Mat3f Gr = Mat3f::Zero();
    lattice(h, [&](const Vec3d& xj, double r) {
        add_gradient_term(Gr, static_cast<float>(w.grad_factor(r)), rot * xj.cast<float>(),
                          (-xj).cast<float>());
    });
    CHECK(shear_rate(Gr) <= 1e-5f);
}

TEST_CASE("Morris and stress-divergence terms give nu u'' for a parabolic profile") {
    // u = a y^2 e_x, uniform eta and rho: both forms approximate (eta / rho) u'' = 2 a eta / rho.
    const double h = std::sqrt(3.0);
    WendlandC2 w(h);
    const float a = 0.3f, eta = 2.0f, rho = 1.0f, eps2 = static_cast<float>(0.01 * h * h);
    Vec3f morris = Vec3f::Zero();
    lattice(h, [&](const Vec3d& xj, double r) {
        const Vec3f vj(a * static_cast<float>(xj[1] * xj[1]), 0, 0);
        morris += morris_term(1.0f, eta, eta, rho, rho, static_cast<float>(w.grad_factor(r)),
                              static_cast<float>(r * r), eps2, -vj);
    });
    // Morris's estimate of the Laplacian: a few per cent on a lattice at h = 1.73 dp (the
    // eps^2 = 0.01 h^2 regulariser alone takes about 1 %).
    CHECK(morris[0] == doctest::Approx(2 * a * eta / rho).epsilon(0.04));
    CHECK(std::abs(morris[1]) + std::abs(morris[2]) <= 1e-5f);

    // Stress form: tau = 2 eta D' with D'_xy = a y at each particle (exact strain rates).
    auto tau_at = [&](const Vec3d& x) {
        Mat3f g = Mat3f::Zero();
        g(0, 1) = 2 * a * static_cast<float>(x[1]);
        return Sym6::from(2 * eta * deviatoric_strain_rate(g));
    };
    Vec3f stress = Vec3f::Zero();
    const Sym6 ti = tau_at(Vec3d::Zero());
    lattice(h, [&](const Vec3d& xj, double r) {
        stress += stress_term(1.0f, ti, tau_at(xj), rho, rho, static_cast<float>(w.grad_factor(r)),
                              (-xj).cast<float>());
    });
    // The symmetric form on a lattice is consistent to the normalisation error (1e-3).
    CHECK(stress[0] == doctest::Approx(2 * a * eta / rho).epsilon(5e-3));
    CHECK(std::abs(stress[1]) + std::abs(stress[2]) <= 1e-5f);
}

TEST_CASE("Morris term is antisymmetric to the last bit") {
    const Vec3f vij(0.3f, -1.2f, 0.05f);
    const Vec3f fij = morris_term(0.001f, 3.0f, 0.7f, 1010.0f, 995.0f, -12.5f, 0.0004f, 3e-6f, vij);
    const Vec3f fji = morris_term(0.001f, 0.7f, 3.0f, 995.0f, 1010.0f, -12.5f, 0.0004f, 3e-6f, -vij);
    CHECK(fij == -fji);
}
