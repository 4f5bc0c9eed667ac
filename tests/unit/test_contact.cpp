// The DEM contact law of the blocks (PHYSICS.md §4, modules/blocks/contact.hpp) and the exact
// opposition of the fluid-solid pair terms: restitution calibration, the Hertz contact time,
// the flat-floor weights, the symmetry of block-block contacts, Coulomb slip.
#include "blocks/contact.hpp"
#include "sph/sph.hpp"
#include "sph_params.hpp"

#include <doctest/doctest.h>

#include <random>

using namespace sabo;

TEST_CASE("calibrated damping restitutes the input e; the linear rule does not") {
    for (double e : {0.2, 0.5, 0.8, 0.95}) {
        const double c = hertz_damping_for(e);
        CHECK(hertz_restitution(c) == doctest::Approx(e).epsilon(1e-6));
        // Converged in the step: halving it changes e by < 1e-6.
        CHECK(std::abs(hertz_restitution(c, 1e-4) - hertz_restitution(c)) < 1e-6);
        // PHYSICS.md's linear spring-dashpot coefficient under-damps a Hertz spring (0.5 comes
        // back as 0.58).
        CHECK(hertz_restitution(linear_damping_for(e)) > e + (e < 0.9 ? 0.02 : 0.0));
    }
    CHECK(hertz_restitution(0.0) == doctest::Approx(1.0).epsilon(1e-6)); // elastic
}

TEST_CASE("an undamped Hertz impact lasts 3.21 (m/k)^0.4 v^-0.2") {
    // m x'' = -k x^1.5 from x = 0, x' = v, integrated with small RK4 steps.
    const double m = 0.3, k = 2e7, v0 = 0.7;
    const double tc = hertz_contact_time(m, k, v0);
    const double h = tc / 2e5;
    double x = 0, v = v0, t = 0;
    auto a = [&](double y) { return y > 0 ? -k / m * y * std::sqrt(y) : 0.0; };
    do {
        const double k1x = v, k1v = a(x);
        const double k2x = v + 0.5 * h * k1v, k2v = a(x + 0.5 * h * k1x);
        const double k3x = v + 0.5 * h * k2v, k3v = a(x + 0.5 * h * k2x);
        const double k4x = v + h * k3v, k4v = a(x + h * k3x);
        x += h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x);
        v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
        t += h;
    } while (x > 0);
    // 3.21 is the rounded constant of the exact 3.2145 (Hertz): 0.2 % apart.
    CHECK(t == doctest::Approx(tc).epsilon(3e-3));
    // The resting-contact speed: an impact at it presses exactly delta.
    const double delta = 1e-5;
    const double vd = hertz_overlap_speed(m, k, delta);
    CHECK(0.5 * m * vd * vd == doctest::Approx(0.4 * k * std::pow(delta, 2.5)).epsilon(1e-12));
}

TEST_CASE("wall weights make a flat floor: they sum to one wherever the particle is") {
    const double dp = 0.02;
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(-0.5, 0.5);
    for (int t = 0; t < 100; ++t) {
        // A particle at lateral offset (sx, sy) above a floor lattice, gap 0.999 dp.
        const Vec3d x(u(rng) * dp, u(rng) * dp, 0.999 * dp);
        double w = 0, fz = 0;
        for (int i = -2; i <= 2; ++i)
            for (int j = -2; j <= 2; ++j) {
                const auto g = wall_contact(x - Vec3d(i * dp, j * dp, 0), Vec3d::UnitZ(), dp);
                if (g.touching()) {
                    w += g.w;
                    fz += g.w * g.n.z();
                    CHECK(g.delta == doctest::Approx(0.001 * dp));
                }
            }
        CHECK(w == doctest::Approx(1.0).epsilon(1e-12));
        CHECK(fz == doctest::Approx(1.0).epsilon(1e-12));
    }
    // A wall with no normal component towards the particle is not touched.
    CHECK(!wall_contact(Vec3d(0, 0, -0.5 * dp), Vec3d::UnitZ(), dp).touching());
}

TEST_CASE(
    "edge wall particles: the face that separates most; the top face stays flat to its edge") {
    const double dp = 0.01;
    const Vec3d edge(1, 0, 1); // a box's edge between its x+ and z+ faces (sum of the normals)
    // Above the edge particle: contact through the top face, no false overlap.
    auto g = wall_contact(Vec3d(0, 0, dp), edge, dp);
    CHECK(g.n == Vec3d::UnitZ());
    CHECK(g.delta == doctest::Approx(0.0).scale(dp));
    CHECK(!g.touching());
    // Beside it: through the side face.
    g = wall_contact(Vec3d(0.999 * dp, 0, 0), edge, dp);
    CHECK(g.n == Vec3d::UnitX());
    CHECK(g.delta == doctest::Approx(0.001 * dp));
    // Behind both faces: nothing.
    CHECK(!wall_contact(Vec3d(-0.5 * dp, 0, -0.5 * dp), edge, dp).near());
    // A particle above the top face near the edge (the edge at x = 0, the face's particles at
    // x = -dp, -2dp, ...): the weights of the face and edge particles still sum to one.
    for (double sx : {-0.9, -0.5, -0.1, 0.0}) {
        const Vec3d x(sx * dp, 0, 0.999 * dp);
        double w = wall_contact(x, edge, dp).w;
        for (int i = 1; i <= 3; ++i)
            w += wall_contact(x - Vec3d(-i * dp, 0, 0), Vec3d::UnitZ(), dp).w;
        CHECK(w == doctest::Approx(1.0).epsilon(1e-12));
    }
    // Approaching (gap below kApproach dp): reported, not touching.
    g = wall_contact(Vec3d(0, 0, 1.05 * dp), Vec3d::UnitZ(), dp);
    CHECK(g.near());
    CHECK(!g.touching());
}

TEST_CASE("a block-block contact is the same seen from either particle, to the last bit") {
    const double dp = 0.0125;
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-1, 1);
    const Eigen::Matrix3d frame =
        Eigen::AngleAxisd(0.3, Vec3d(0.2, -1, 0.4).normalized()).toRotationMatrix();
    ContactLaw law = ContactLaw::make(8e9, 0.35, 8e9, 0.35, dp, 0.5, 0.5);
    int touching = 0;
    for (int t = 0; t < 200; ++t) {
        const Vec3d dx = dp * Vec3d(0.9 + 0.1 * u(rng), 0.6 * u(rng), 0.6 * u(rng));
        const Vec3d dxr = frame * dx;
        const auto gk = block_contact(dxr, frame, dp);
        const auto gl = block_contact(-dxr, frame, dp);
        CHECK(gk.delta == gl.delta);
        CHECK(gk.w == gl.w);
        CHECK(gk.n == -gl.n);
        if (!gk.touching())
            continue;
        ++touching;
        const Vec3d v(u(rng), u(rng), u(rng));
        // Each side keeps its own spring (exact negatives) and turns it into its tangent plane.
        const Vec3d stored = 1e-7 * Vec3d(u(rng), u(rng), u(rng));
        const Vec3d xk = tangent_spring(stored, gk.n), xl = tangent_spring(-stored, gl.n);
        CHECK(xk == -xl);
        const auto fk = contact_force(law, gk, v, 0.2, xk, 1e-5, 2e-5);
        const auto fl = contact_force(law, gl, -v, 0.2, xl, 1e-5, 2e-5);
        CHECK(fk.f == -fl.f);
        CHECK(fk.xi == -fl.xi);
    }
    CHECK(touching > 50);
}

TEST_CASE("the tangential force is capped at mu F_n and the spring holds it when slipping") {
    const double dp = 0.01;
    ContactLaw law = ContactLaw::make(1e8, 0.3, 1e8, 0.3, dp, 0.5, 0.4);
    ContactGeometry g;
    g.n = Vec3d::UnitZ();
    g.delta = 1e-5;
    g.w = 1;
    // Sliding fast along x: the force is -mu F_n x-hat, and the kept spring gives mu F_n.
    const auto f = contact_force(law, g, Vec3d(0.5, 0, 0), 0.1, Vec3d::Zero(), 1e-4, 2e-4);
    CHECK(f.f.x() == doctest::Approx(-0.4 * f.fn).epsilon(1e-12));
    CHECK(f.f.z() == doctest::Approx(f.fn).epsilon(1e-12));
    const double kt = 2.0 / 7.0 * law.kn * std::sqrt(g.delta);
    CHECK(kt * f.xi.norm() == doctest::Approx(0.4 * f.fn).epsilon(1e-12));
    // A small tangential offset at rest stays elastic: F_t = -k_t xi.
    const Vec3d xi(1e-9, 0, 0);
    const auto s = contact_force(law, g, Vec3d::Zero(), 0.1, xi, 0, 0);
    CHECK(s.f.x() == doctest::Approx(-kt * 1e-9).epsilon(1e-12));
    CHECK(s.xi == xi);
}

TEST_CASE("fluid-solid pair terms are exactly opposite (pressure, artificial viscosity)") {
    const SphParams p = test::water_params();
    const WendlandC2 w(p.h);
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> u(-1, 1);
    for (int t = 0; t < 200; ++t) {
        const Vec3d dx = p.h * Vec3d(u(rng), u(rng), u(rng)); // x_j(fluid) - x_k(solid)
        const double r2 = dx.squaredNorm();
        if (r2 >= 4 * p.h * p.h || r2 == 0)
            continue;
        const Vec3f vj(u(rng), u(rng), u(rng)), vk(u(rng), u(rng), u(rng));
        const float rj = 1000 + 30 * u(rng), rk = 1000 + 30 * std::abs(u(rng));
        const float pj = tait_pressure(p, rj), pk = tait_pressure(p, rk);
        const SphConst sc(p, w);
        const Vec3f dxf = dx.cast<float>();
        const float r2f = sph_dot(dxf.x(), dxf.y(), dxf.z(), dxf.x(), dxf.y(), dxf.z());
        const SphPairTerms o = sph_pair(sc, dxf, vj, vk, rj, rk, pj, pk, true, false);
        const Vec3f solid = sph_solid_term(sc, -dxf, r2f, vk, vj, rk, rj, pk, pj);
        CHECK(solid == -o.accel);
        // The viscous reaction (hbp.forces' wall term against blocks.fluid's) is checked on the
        // production kernels in test_hbp_batch.cpp.
    }
}
