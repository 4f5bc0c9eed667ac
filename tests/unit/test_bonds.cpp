// The bond law between blocks (PHYSICS.md §5, modules/bonds/bond_law.hpp): the Hertz and linear
// elastic laws, the tension cut-off and the Mohr-Coulomb cap with plastic slip, all scaled by
// alpha; damping; the time scale of the bond limit.
#include "bonds/bond_law.hpp"

#include <doctest/doctest.h>

using namespace sabo;

namespace {
BondParams params(BondLaw law, double alpha) {
    BondParams p;
    p.law = law;
    p.alpha = alpha;
    p.kn = law == BondLaw::hertz ? 5e6 : 1e5;
    p.kn_contact = 5e6;
    p.area = 4e-4;
    p.sigma_t0 = 1e5;
    p.c0 = 5e4;
    p.tan_phi = std::tan(30 * M_PI / 180);
    p.u_ult = 1e-3;
    p.beta = 0.1;
    return p;
}
const Vec3d kN = Vec3d::UnitX();
constexpr double kD0 = 0.02, kM = 0.05;
} // namespace

TEST_CASE("normal bond force: alpha times the Hertz (or linear) law, attractive when opened") {
    for (BondLaw law : {BondLaw::hertz, BondLaw::linear})
        for (double alpha : {0.4, 1.0}) {
            const BondParams p = params(law, alpha);
            for (double u : {-1e-4, 1e-5, 2e-4}) {
                const auto f =
                    bond_force(p, (kD0 + u) * kN, kN, kD0, Vec3d::Zero(), kM, Vec3d::Zero(), 0);
                const double mag = law == BondLaw::hertz ? alpha * p.kn * std::pow(std::abs(u), 1.5)
                                                         : alpha * p.kn * std::abs(u);
                CHECK(f.broken == BreakMode::none);
                CHECK(f.f.dot(kN) == doctest::Approx(u > 0 ? -mag : mag).epsilon(1e-12));
                CHECK(f.f.cross(kN).norm() == 0.0);
            }
        }
}

TEST_CASE("tension cut-off: a bond breaks when its stress reaches alpha sigma_t0") {
    for (double alpha : {0.4, 1.0}) {
        const BondParams p = params(BondLaw::hertz, alpha);
        // Opening at which alpha k_n u^1.5 / A = alpha sigma_t0: independent of alpha.
        const double ub = bond_spring_inverse(BondLaw::hertz, p.kn, p.sigma_t0 * p.area);
        auto at = [&](double u) {
            return bond_force(p, (kD0 + u) * kN, kN, kD0, Vec3d::Zero(), kM, Vec3d::Zero(), 0);
        };
        CHECK(at(ub * (1 - 1e-9)).broken == BreakMode::none);
        CHECK(at(ub * (1 - 1e-9)).sigma == doctest::Approx(alpha * p.sigma_t0).epsilon(1e-8));
        CHECK(at(ub * (1 + 1e-9)).broken == BreakMode::tension);
        CHECK(at(ub * (1 + 1e-9)).f == Vec3d::Zero());
        // Compression never breaks it.
        CHECK(at(-10 * ub).broken == BreakMode::none);
    }
}

TEST_CASE("Mohr-Coulomb: the tangential force is capped at dp^2 (alpha c0 + sigma_c tan phi)") {
    for (double alpha : {0.4, 1.0}) {
        const BondParams p = params(BondLaw::hertz, alpha);
        for (double u : {0.0, -5e-5}) {
            // Compressive stress: the bond's own plus the contact's (k_n |u|^1.5).
            const double sc = u < 0 ? (1 + alpha) * p.kn * std::pow(-u, 1.5) / p.area : 0.0;
            const double cap = p.area * (alpha * p.c0 + sc * p.tan_phi);
            const double xi_cap =
                bond_spring_inverse(BondLaw::hertz, alpha * p.shear_ratio * p.kn, cap);
            // Elastic below the cap: alpha (2/7) k_n |xi|^1.5 against the offset.
            const double s = 0.5 * xi_cap;
            auto f = bond_force(p, (kD0 + u) * kN + s * Vec3d::UnitZ(), kN, kD0, Vec3d::Zero(), kM,
                                Vec3d::Zero(), 0);
            CHECK(!f.yielding);
            CHECK(-f.f.z() == doctest::Approx(alpha * p.shear_ratio * p.kn * std::pow(s, 1.5)));
            CHECK(f.up == 0);
            // Beyond it: capped, the excess offset becomes plastic and counts as slip.
            const double big = 1.5 * xi_cap;
            f = bond_force(p, (kD0 + u) * kN + big * Vec3d::UnitZ(), kN, kD0, Vec3d::Zero(), kM,
                           Vec3d::Zero(), 0);
            CHECK(f.yielding);
            CHECK(-f.f.z() == doctest::Approx(cap).epsilon(1e-10));
            CHECK(f.tau == doctest::Approx(cap / p.area).epsilon(1e-10));
            CHECK(f.up == doctest::Approx(big - xi_cap).epsilon(1e-10));
            CHECK(f.xi_p.z() == doctest::Approx(big - xi_cap).epsilon(1e-10));
            // With that plastic offset the same position is elastic at the cap: no more slip.
            const auto g = bond_force(p, (kD0 + u) * kN + big * Vec3d::UnitZ(), kN, kD0,
                                      Vec3d::Zero(), kM, f.xi_p, f.up);
            CHECK(g.up == doctest::Approx(f.up));
            CHECK(-g.f.z() == doctest::Approx(cap).epsilon(1e-8));
        }
    }
}

TEST_CASE("plastic slip up to u_ult breaks the bond; softening lowers the cohesion") {
    BondParams p = params(BondLaw::hertz, 1.0);
    const double cap = p.area * p.c0;
    const double xi_cap = bond_spring_inverse(BondLaw::hertz, p.shear_ratio * p.kn, cap);
    auto shear = [&](const BondParams& q, double s, double up) {
        return bond_force(q, kD0 * kN + s * Vec3d::UnitZ(), kN, kD0, Vec3d::Zero(), kM,
                          Vec3d::Zero(), up);
    };
    CHECK(shear(p, xi_cap + 0.9 * p.u_ult, 0).broken == BreakMode::none);
    CHECK(shear(p, xi_cap + 1.1 * p.u_ult, 0).broken == BreakMode::shear);
    p.softening = true;
    // Half-way to u_ult the cohesion is halved.
    const auto f = shear(p, 1.2 * xi_cap, 0.5 * p.u_ult);
    CHECK(f.yielding);
    CHECK(f.tau == doctest::Approx(0.5 * p.c0).epsilon(1e-10));
}

TEST_CASE("alpha = 0: no force, no damping; damping opposes the relative velocity") {
    const BondParams p0 = params(BondLaw::hertz, 0.0);
    const auto f0 = bond_force(p0, (kD0 - 1e-4) * kN + 1e-4 * Vec3d::UnitY(), kN, kD0,
                               Vec3d(0.3, -0.2, 0.1), kM, Vec3d::Zero(), 0);
    CHECK(f0.f.norm() == 0.0);
    const BondParams p = params(BondLaw::linear, 1.0);
    const Vec3d v(0.2, 0.0, 0.1);
    const auto f = bond_force(p, kD0 * kN, kN, kD0, v, kM, Vec3d::Zero(), 0);
    // At the rest position only damping acts: -beta 2 sqrt(m* K) v per direction.
    CHECK(f.f.x() == doctest::Approx(-p.beta * 2 * std::sqrt(kM * p.kn) * 0.2));
    CHECK(f.f.z() == doctest::Approx(-p.beta * 2 * std::sqrt(kM * p.shear_ratio * p.kn) * 0.1));
}

TEST_CASE("bond time: pi sqrt(m*/K), K at least the Hertz bond's stiffness at its break") {
    const BondParams lin = params(BondLaw::linear, 0.4);
    CHECK(bond_time(lin, 0, 0, kM) == doctest::Approx(M_PI * std::sqrt(kM / (0.4 * lin.kn))));
    const BondParams h = params(BondLaw::hertz, 0.4);
    const double ub = bond_spring_inverse(BondLaw::hertz, h.kn, h.sigma_t0 * h.area);
    const double k_break = 1.5 * 0.4 * h.kn * std::sqrt(ub);
    // At rest and anywhere below the break opening, the break stiffness sets it; beyond it (in
    // compression) the stiffness of the overlap.
    CHECK(bond_time(h, 0, 0, kM) == doctest::Approx(M_PI * std::sqrt(kM / k_break)));
    CHECK(bond_time(h, 0.5 * ub, 0, kM) == doctest::Approx(M_PI * std::sqrt(kM / k_break)));
    CHECK(bond_time(h, -4 * ub, 0, kM) == doctest::Approx(M_PI * std::sqrt(kM / (2 * k_break))));
    CHECK(std::isinf(bond_time(params(BondLaw::hertz, 0.0), -1e-4, 0, kM)));
}

TEST_CASE("alpha = 0: an opening breaks the bond at the same opening as any alpha, not before") {
    for (double alpha : {0.0, 0.4, 1.0}) {
        const BondParams p = params(BondLaw::hertz, alpha);
        const double ub = bond_spring_inverse(BondLaw::hertz, p.kn, p.sigma_t0 * p.area);
        auto at = [&](double u) {
            return bond_force(p, (kD0 + u) * kN, kN, kD0, Vec3d::Zero(), kM, Vec3d::Zero(), 0);
        };
        CHECK(at(1e-15).broken == BreakMode::none); // round-off opening
        CHECK(at(ub * (1 - 1e-9)).broken == BreakMode::none);
        CHECK(at(ub * (1 + 1e-9)).broken == BreakMode::tension);
    }
}

TEST_CASE("the bond law is objective: a turned bond gives the turned force and plastic offset") {
    const BondParams p = params(BondLaw::hertz, 0.7);
    const Eigen::Quaterniond q(Eigen::AngleAxisd(0.83, Vec3d(0.3, -0.5, 0.8).normalized()));
    const Eigen::Matrix3d R = q.toRotationMatrix();
    // Compressed, sheared beyond the cap along y and z, moving, with a prior plastic offset.
    const Vec3d dx(kD0 - 6e-5, 8e-4, -5e-4), v(0.01, -0.02, 0.03), xi_p(0.0, 1e-4, 2e-4);
    const auto a = bond_force(p, dx, kN, kD0, v, kM, xi_p, 3e-5);
    const auto b = bond_force(p, R * dx, R * kN, kD0, R * v, kM, R * xi_p, 3e-5);
    CHECK(a.yielding);
    CHECK((R * a.f - b.f).norm() <= 1e-12 * a.f.norm());
    CHECK((R * a.xi_p - b.xi_p).norm() <= 1e-12 * a.xi_p.norm());
    CHECK(b.up == doctest::Approx(a.up).epsilon(1e-12));
}

namespace {
/// The force of an interface of side L (area L^2) made of (L / dp)^2 bonds of one lattice
/// face, each of area dp^2, at an opening u (along kN) and a slip s (across it), all bonds
/// alike (a uniform opening), with the committed plastic state `st` of each bond updated.
struct Interface {
    double L, dp;
    BondLaw law;
    int bonds() const { return int(std::lround(L / dp)) * int(std::lround(L / dp)); }
    BondParams params() const {
        BondParams p;
        p.law = law;
        p.alpha = 1;
        p.area = dp * dp;
        p.sigma_t0 = 2e5;
        p.c0 = 1e5;
        p.tan_phi = std::tan(30 * M_PI / 180);
        p.beta = 0;
        if (law == BondLaw::joint) {
            p.kn = 4e9 * p.area; // k_n = 4e9 Pa/m
            p.shear_ratio = 0.4; // k_s = 1.6e9 Pa/m
            p.u_ult = 2e-3;      // a length of the joint, not of dp
        } else {                 // the contact's Hertz k_n for E* = 4.4e9: (4/3) E* sqrt(dp/4)
            p.kn = 4.0 / 3 * 4.4e9 * std::sqrt(dp / 4);
            p.shear_ratio = 2.0 / 7;
            p.u_ult = 0.1 * dp;
        }
        p.kn_contact = p.kn;
        return p;
    }
    BondForce one(double u, double s, const BondForce& st) const {
        return bond_force(params(), (kD0 + u) * kN + s * Vec3d::UnitY(), kN, kD0, Vec3d::Zero(),
                          kM / bonds(), st.xi_p, st.up);
    }
};
} // namespace

TEST_CASE("joint law: an interface's force-opening and force-slip curves are the same at any dp") {
    // An interface of 0.12 m x 0.12 m at dp 0.04, 0.02, 0.01 (9, 36, 144 bonds): with the joint
    // law each bond carries k A_b and strengths times A_b, so the interface's force at each
    // opening and slip, its break opening and its slip at the cap are those of one joint of
    // area L^2 (to round-off: the bound 1 % is the issue's; they agree to 1e-12). The Hertz
    // law's interface stiffens as dp^-1.5 (N_b ~ dp^-2, k_n ~ sqrt(dp)): its force at one
    // opening doubles and more from dp 0.04 to 0.01 (dp^-1.5: 8x), which the same check catches.
    const double L = 0.12;
    auto opening_curve = [&](const Interface& f) {
        std::vector<double> F;
        for (int k = 1; k <= 40; ++k) {
            const double u = 2e-5 * k / 40; // up to past the break (sigma_t0 / k_n = 5e-5)
            const BondForce b = f.one(u, 0, BondForce{});
            F.push_back(b.broken == BreakMode::none ? -b.f.dot(kN) * f.bonds() : -1.0);
        }
        for (int k = 1; k <= 10; ++k) {
            const BondForce b = f.one(5e-5 * (1 + 0.01 * k), 0, BondForce{});
            F.push_back(b.broken == BreakMode::tension ? 1.0 : 0.0);
        }
        return F;
    };
    auto slip_curve = [&](const Interface& f) {
        // Slip ramped in small steps with the plastic state carried: elastic up to the cap
        // c0 A (at c0 / k_s = 6.25e-5 m), then plastic up to u_ult, where it breaks.
        std::vector<double> F;
        BondForce st;
        for (int k = 1; k <= 400; ++k) {
            const double s = 6e-6 * k;
            const BondForce b = f.one(0, s, st);
            F.push_back(b.broken == BreakMode::none ? -b.f.dot(Vec3d::UnitY()) * f.bonds() : -1.0);
            if (b.broken != BreakMode::none)
                break;
            st = b;
        }
        return F;
    };
    const Interface ref{L, 0.04, BondLaw::joint};
    const auto open0 = opening_curve(ref), slip0 = slip_curve(ref);
    CHECK(open0.front() == doctest::Approx(4e9 * L * L * 5e-7).epsilon(1e-9)); // k_n A u
    CHECK(slip0.size() > 300); // breaks in shear past u_ult = 2e-3 (at 2.06e-3 m of slip)
    for (double dp : {0.02, 0.01}) {
        const Interface f{L, dp, BondLaw::joint};
        const auto open = opening_curve(f), slip = slip_curve(f);
        REQUIRE(open.size() == open0.size());
        REQUIRE(slip.size() == slip0.size());
        for (std::size_t k = 0; k < open.size(); ++k)
            CHECK(open[k] == doctest::Approx(open0[k]).epsilon(0.01));
        for (std::size_t k = 0; k < slip.size(); ++k)
            CHECK(slip[k] == doctest::Approx(slip0[k]).epsilon(0.01));
    }
    // The Hertz law's interface at one opening (below its break) is not the same at dp/4.
    const Interface h0{L, 0.04, BondLaw::hertz}, h1{L, 0.01, BondLaw::hertz};
    const double u = 1e-6;
    const double f0 = -h0.one(u, 0, BondForce{}).f.dot(kN) * h0.bonds();
    const double f1 = -h1.one(u, 0, BondForce{}).f.dot(kN) * h1.bonds();
    CHECK(f1 / f0 == doctest::Approx(8.0).epsilon(1e-9));
}
