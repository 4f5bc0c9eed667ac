// The blocks module's parts called directly (modules/blocks/): the rigid integrator of the
// bodies against the exact motion under constant forces, the per-body wrench sum, and the
// contact evaluation of the contact tables against the contact law.
#include "blocks/body_motion.hpp"
#include "blocks/contact_forces.hpp"

#include <doctest/doctest.h>

using namespace sabo;
using namespace sabo::blocks;

namespace {

/// One structure of one cubic body of n particles (slots 0..n-1), at rest at R0.
BlockSystem one_body(std::uint32_t n, double mass, const Vec3d& R0) {
    BlockSystem sys;
    sys.dp = 0.1;
    sys.structures.push_back(Structure{});
    sys.structures[0].bodies = 1;
    Body b;
    b.slot_end = n;
    b.mass = mass;
    b.moments = Vec3d(2, 3, 4);
    b.R = b.R0 = R0;
    sys.bodies.push_back(b);
    sys.wrench.emplace_back();
    sys.laws.push_back(ContactLaw::make(1e9, 0.3, 1e9, 0.3, sys.dp, 0.5, 0.5));
    sys.wall_laws.push_back(sys.laws[0]);
    return sys;
}

} // namespace

TEST_CASE("BodyIntegrator: gravity and a constant load give the exact parabola, the load's "
          "offset a torque") {
    // The symplectic predictor/corrector integrates a constant acceleration exactly:
    // R = R0 + a t^2 / 2 after any number of steps, to round-off (1e-12 relative bounds 100
    // steps of a few roundings each; a half-step's R update with V_n + V dropped, or the
    // load's force ignored, is off by percent). Breaking R = R_n + h/2 (V_n + V) into
    // R_n + h V made this fail.
    BlockSystem sys = one_body(1, 2.0, Vec3d(1, 2, 3));
    BodyIntegrator m;
    m.gravity = Vec3d(0, 0, -9.81);
    LoadSpec spec;
    spec.force = Vec3d(4, 0, 0);   // a = 2 m/s^2 along x
    spec.point = Vec3d(1, 2, 3.5); // 0.5 m above the centre: torque (0, 2, 0) N m
    m.loads = resolve_loads({spec}, sys);
    REQUIRE(m.loads.size() == 1);
    const double h = 1e-3;
    m.advance(sys.bodies, sys.wrench, true, h, 0);
    // The torque of the load about the centre, at the start: r x F = (0, 0, 0.5) x (4, 0, 0).
    CHECK(m.load_torque[0] == Vec3d(0, 2, 0));
    m.advance(sys.bodies, sys.wrench, false, h, 0.5 * h);
    for (int s = 1; s < 100; ++s) {
        const double t = s * h;
        m.advance(sys.bodies, sys.wrench, true, h, t);
        m.advance(sys.bodies, sys.wrench, false, h, t + 0.5 * h);
    }
    const double t = 100 * h;
    const Vec3d a(2, 0, -9.81);
    const Vec3d R = Vec3d(1, 2, 3) + 0.5 * a * t * t;
    const Body& b = sys.bodies[0];
    CHECK((b.R - R).norm() < 1e-12 * R.norm());
    CHECK((b.V - a * t).norm() < 1e-12 * (a * t).norm());
    CHECK((b.A - a).norm() < 1e-12 * a.norm());
    CHECK(b.L.y() > 0);
}

TEST_CASE("sum_wrench: each body sums its particles' forces, their torques and the sources") {
    BlockSystem sys = one_body(2, 1.0, Vec3d::Zero());
    const std::vector<Index> index{1, 0}; // slot 0 is store particle 1
    const std::vector<Vec3f> ff{Vec3f(0, 1, 0), Vec3f(1, 0, 0)};
    const std::vector<Vec3d> arm{Vec3d(1, 0, 0), Vec3d(0, 0, 1)};
    ContactTables ct;
    ct.force = {Vec3d(2, 0, 0), Vec3d::Zero()};
    ct.wall = {Vec3d(2, 0, 0), Vec3d::Zero()};
    SourceWrench bonds{{Vec3d(0, 0, -1)}, {Vec3d(5, 0, 0)}};
    sum_wrench(sys.bodies, sys.wrench, index, ff, arm, ct, {&bonds}, true);
    const BodyWrench& w = sys.wrench[0];
    // Fluid: (1,0,0) at arm (0,0,1) and (0,1,0) at (1,0,0); contact (2,0,0) at slot 0, which is
    // particle 1 (arm (0,0,1)); the source adds (0,0,-1) and a torque (5,0,0).
    CHECK(w.F_fluid == Vec3d(1, 1, 0));
    CHECK(w.T_fluid == Vec3d(0, 1, 1));
    CHECK(w.F == Vec3d(3, 1, -1));
    CHECK(w.T == Vec3d(5, 3, 1));
    CHECK(w.F_wall == Vec3d(2, 0, 0));
}

TEST_CASE("evaluate_contacts: a wall contact's force is the law's with the body's mass over its "
          "touching weight; springs are kept only when asked") {
    // One surface particle of a 3 kg body touching two wall particles at weights 0.25 and 0.75:
    // the pair's touching weight is 1, so each contact sees m* = 3 kg (a face of many contacts
    // restitutes like one). Giving each contact m* / w instead (no neff) made this fail.
    BlockSystem sys = one_body(1, 3.0, Vec3d::Zero());
    sys.bodies[0].face = 4;
    ContactTables ct;
    ct.surface = {1};
    ct.row = {0};
    ct.nrows = 1;
    ct.allocate(1, 1);
    const double dp = sys.dp;
    for (int q = 0; q < 2; ++q) {
        Candidate cd;
        cd.partner_id = 10 + q;
        cd.body = -1;
        cd.g.n = Vec3d(0, 0, 1);
        cd.g.delta = 1e-4 * dp;
        cd.g.w = q == 0 ? 0.25 : 0.75;
        cd.v = Vec3d(0.01, 0, -0.02);
        ct.cand[ct.at(0, q)] = cd;
    }
    ct.ncand[0] = 2;
    const std::vector<Index> index{0};
    const std::vector<ParticleId> id{7};
    const std::vector<std::int32_t> bid{0};
    const ContactPass pass{sys, sys.bodies, ct, index, id, bid, 0.2};
    const double h = 1e-5;
    const DtLimit lim = evaluate_contacts(pass, 0, h, false);
    Vec3d expect = Vec3d::Zero();
    for (int q = 0; q < 2; ++q) {
        const Candidate& cd = ct.cand[ct.at(0, q)];
        expect += contact_force(sys.wall_laws[0], cd.g, cd.v, 3.0, Vec3d::Zero(), 0, h).f;
    }
    CHECK(ct.force[0] == expect);
    CHECK(ct.wall[0] == expect);
    CHECK(expect.z() > 0); // pushed out of the wall
    CHECK(ct.nsprings[0] == 0);
    CHECK(lim.id == 7);
    CHECK(lim.dt > 0);
    CHECK(std::isfinite(lim.dt));
    evaluate_contacts(pass, 0.5 * h, h, true);
    CHECK(ct.nsprings[0] == 2);
    CHECK(ct.springs[ct.at(0, 1)].partner_id == 11);
    CHECK(ct.springs[ct.at(0, 1)].xi.norm() > 0); // the tangential slide of the step
}
