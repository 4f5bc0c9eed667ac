// The symplectic predictor/corrector of one particle (modules/symplectic/symplectic_step.hpp)
// against exact solutions: a constant acceleration (the scheme integrates it exactly), a
// density rate proportional to the density (second order in dt), and the exclusion test.
#include "symplectic/symplectic_step.hpp"

#include <doctest/doctest.h>

using namespace sabo;
using namespace sabo::symplectic;

namespace {

/// One step of the scheme for one fluid particle whose rates come from `rates(v, rho)`, as the
/// module applies it: the predictor's rates at the step's start, the corrector's at the
/// predictor's state.
template <class Rates>
void step(const Domain& dom, Vec3d& x, Vec3f& v, float& rho, double dt, Rates rates) {
    const float dtf = static_cast<float>(dt);
    const Vec3f v_n = v;
    const float rho_n = rho;
    auto [a0, d0] = rates(v, rho);
    rho = predict_density(rho_n, d0, dtf);
    v = predict_velocity(v_n, a0, dtf);
    x = drift(dom, x, v_n, dt);
    auto [a1, d1] = rates(v, rho);
    rho = correct_density(rho_n, rho, d1, dtf);
    v = correct_velocity(v_n, a1, dtf);
    x = drift(dom, x, v, dt);
}

} // namespace

TEST_CASE("symplectic: a constant acceleration gives the exact parabola") {
    // x = x0 + v0 t + a t^2 / 2 exactly in exact arithmetic; in float velocities each of the 200
    // steps rounds v once (6e-8 relative), so 200 steps stay within 2e-5 of |x - x0|. A drift of
    // r + dt v instead of r + dt/2 v made this fail (x travels twice as far).
    Domain dom;
    dom.lo = Vec3d(-100, -100, -100);
    dom.hi = Vec3d(100, 100, 100);
    const Vec3d x0(0.1, 0.2, 0.3);
    const Vec3f v0(1.0f, 0.0f, 2.0f), a(0.0f, 0.5f, -9.81f);
    Vec3d x = x0;
    Vec3f v = v0;
    float rho = 1000;
    const double dt = 1e-3;
    for (int n = 0; n < 200; ++n)
        step(dom, x, v, rho, dt, [&](const Vec3f&, float) {
            return std::pair<Vec3f, float>{a, 0.0f};
        });
    const double t = 200 * dt;
    const Vec3d exact = x0 + v0.cast<double>() * t + 0.5 * a.cast<double>() * t * t;
    CHECK((x - exact).norm() < 2e-5 * (exact - x0).norm());
    CHECK((v - (v0 + a * float(t))).norm() < 2e-5 * (a * float(t)).norm());
    CHECK(rho == 1000);
}

TEST_CASE("symplectic: the density update is second order (drho = k rho)") {
    // drho/dt = k rho gives rho0 exp(k t). The corrector's (2 - eps) / (2 + eps) form is
    // (1 + k dt / 2) / (1 - k dt / 2) per step, exp(k dt) to O((k dt)^3 / 12): over 100 steps of
    // k dt = 0.02 the error is 100 * 0.02^3 / 12 = 7e-5 of rho, float rounding adds at most
    // 100 * 1.2e-7. A first-order update rho^n (1 - eps) is off by 100 (k dt)^2 / 2 = 2 %:
    // swapping it in made this fail.
    Domain dom;
    Vec3d x(0.5, 0.5, 0.5);
    Vec3f v = Vec3f::Zero();
    float rho = 1000;
    const double k = 2, dt = 0.01;
    for (int n = 0; n < 100; ++n)
        step(dom, x, v, rho, dt, [&](const Vec3f&, float r) {
            return std::pair<Vec3f, float>{Vec3f::Zero(), float(k) * r};
        });
    const double exact = 1000 * std::exp(k * 100 * dt);
    CHECK(std::abs(rho - exact) < 1e-4 * exact);
    CHECK(std::abs(rho - exact) > 1e-6 * exact); // the scheme's own error is there: not exp
}

TEST_CASE("symplectic: a periodic axis wraps the drift; the exclusion test's order") {
    Domain dom;
    dom.periodic = {true, false, false};
    const Vec3d r = drift(dom, Vec3d(0.99, 0.5, 0.5), Vec3f(4.0f, 0, 0), 0.01);
    CHECK(r.x() == doctest::Approx(0.01).epsilon(1e-9));
    CHECK(!exclusion(1000, Vec3d(0.5, 0.5, 0.5), 900, 1100, dom));
    CHECK(exclusion(899, Vec3d(0.5, 0.5, 0.5), 900, 1100, dom) == Why::density_low);
    CHECK(exclusion(1101, Vec3d(0.5, 0.5, 0.5), 900, 1100, dom) == Why::density_high);
    CHECK(exclusion(1000, Vec3d(0.5, 1.5, 0.5), 900, 1100, dom) == Why::left_domain);
    CHECK(exclusion(1000, Vec3d(7.5, 0.5, 0.5), 900, 1100, dom) == std::nullopt); // periodic x
    // A non-finite density is named as such even where the position is also outside.
    CHECK(exclusion(NAN, Vec3d(0.5, 1.5, 0.5), 900, 1100, dom) == Why::non_finite);
    CHECK(exclusion(1000, Vec3d(NAN, 0.5, 0.5), 900, 1100, dom) == Why::non_finite);
    CHECK(exclusion(2000, Vec3d(0.5, 1.5, 0.5), 900, 1100, dom) == Why::density_high);
}
