// The implicit viscous solve (modules/hbp/viscous_solver.hpp): its conjugate gradient against a
// dense Cholesky solve of the same system, its result independent of the thread count, and
// one implicit step of a lattice against the continuum's exact decay of a shear wave.
// Deliberate break tried: scaling the off-diagonal part of the product by 0.9 in
// solve_viscous (an operator the CG does not solve) fails the Cholesky and the shear-wave cases.
#include "hbp/viscous_solver.hpp"
#include "neighbor/kernel.hpp"

#include <doctest/doctest.h>

#include <Eigen/Dense>
#include <tbb/task_arena.h>

#include <cmath>
#include <numbers>
#include <random>

using namespace sabo;

namespace {

/// A random sparse symmetric system of n rows with about `per` neighbours each, into s.
void random_system(ViscousSystem& s, int n, int per, std::uint32_t seed) {
    std::mt19937 gen(seed);
    std::uniform_real_distribution<float> coef(0.0f, 2.0f);
    std::uniform_int_distribution<int> pick(0, n - 1);
    std::vector<std::vector<std::pair<std::uint32_t, float>>> rows(n);
    for (int a = 0; a < n; ++a)
        for (int k = 0; k < per / 2; ++k) {
            const int b = pick(gen);
            if (b == a)
                continue;
            const float c = coef(gen);
            rows[a].push_back({std::uint32_t(b), c});
            rows[b].push_back({std::uint32_t(a), c});
        }
    s.particle.resize(n);
    s.row_begin.resize(n);
    s.row_len.resize(n);
    s.kdiag.resize(n);
    s.wall_rhs.resize(n);
    std::uniform_real_distribution<double> u(-1, 1);
    for (int a = 0; a < n; ++a) {
        s.particle[a] = Index(a);
        s.row_begin[a] = s.col.size();
        s.row_len[a] = std::uint32_t(rows[a].size());
        double sum = 0;
        for (auto [b, c] : rows[a]) {
            s.col.push_back(b);
            s.coef.push_back(c);
            sum += c;
        }
        // A wall term on every fifth row (2 k_aw of a no-slip wall moving at w).
        const double wall = a % 5 == 0 ? 3.0 : 0.0;
        s.kdiag[a] = sum + wall;
        s.wall_rhs[a] = wall * Vec3d(u(gen), u(gen), u(gen));
    }
    s.used = s.col.size();
}

Eigen::MatrixXd dense(const ViscousSystem& s, double c) {
    const int n = int(s.rows());
    Eigen::MatrixXd M = Eigen::MatrixXd::Zero(n, n);
    for (int a = 0; a < n; ++a) {
        M(a, a) = 1 + c * s.kdiag[a];
        for (std::uint64_t e = s.row_begin[a]; e < s.row_begin[a] + s.row_len[a]; ++e)
            M(a, s.col[e]) -= c * s.coef[e];
    }
    return M;
}

} // namespace

TEST_CASE("viscous solve: CG equals a dense Cholesky solve of the same system") {
    const int n = 300;
    ViscousSystem s;
    random_system(s, n, 12, 7);
    // c large against 1 / kdiag: the stiff regime the solver is for (condition number ~ 100).
    const double c = 20.0;
    std::mt19937 gen(3);
    std::uniform_real_distribution<double> u(-1, 1);
    std::vector<Vec3d> b(n), x(n, Vec3d::Zero());
    for (auto& v : b)
        v = Vec3d(u(gen), u(gen), u(gen));
    const SolveResult r = solve_viscous(s, c, b, x, 1e-12, 1000);
    CHECK(r.converged);
    CHECK(r.iterations > 5); // it did iterate: the guess 0 is far from the solution
    const Eigen::MatrixXd M = dense(s, c);
    CHECK((M - M.transpose()).norm() == 0.0); // k_ab = k_ba: the CG's premise
    Eigen::LLT<Eigen::MatrixXd> llt(M);
    REQUIRE(llt.info() == Eigen::Success); // positive definite
    double worst = 0, scale = 0;
    for (int k = 0; k < 3; ++k) {
        Eigen::VectorXd rhs(n);
        for (int a = 0; a < n; ++a)
            rhs[a] = b[a][k] + c * s.wall_rhs[a][k];
        const Eigen::VectorXd ref = llt.solve(rhs);
        for (int a = 0; a < n; ++a) {
            worst = std::max(worst, std::abs(x[a][k] - ref[a]));
            scale = std::max(scale, std::abs(ref[a]));
        }
    }
    // Residual 1e-12 of ||rhs|| bounds the error by the condition number (< 1e3 here) times it.
    CHECK(worst <= 1e-9 * scale);
}

TEST_CASE("viscous solve: reports a solve that does not converge, and b = 0 gives 0") {
    ViscousSystem s;
    random_system(s, 200, 10, 11);
    std::vector<Vec3d> b(200, Vec3d(1, 0, 0)), x(200, Vec3d::Zero());
    const SolveResult r = solve_viscous(s, 50.0, b, x, 1e-14, 3);
    CHECK_FALSE(r.converged);
    CHECK(r.iterations == 3);
    CHECK(r.residual > 1e-14);
    std::vector<Vec3d> zero(200, Vec3d::Zero()), y(200, Vec3d(1, 2, 3));
    ViscousSystem quiet;
    random_system(quiet, 200, 10, 11);
    std::fill(quiet.wall_rhs.begin(), quiet.wall_rhs.end(), Vec3d::Zero());
    CHECK(solve_viscous(quiet, 50.0, zero, y, 1e-8, 10).converged);
    CHECK(y[17] == Vec3d::Zero());
}

TEST_CASE("viscous solve: bitwise the same on 1, 2, 3 and 7 threads") {
    const int n = 5000; // several of the reductions' 512-row chunks
    ViscousSystem s;
    random_system(s, n, 16, 5);
    std::vector<Vec3d> b(n);
    for (int a = 0; a < n; ++a)
        b[a] = Vec3d(std::sin(a), std::cos(0.3 * a), 1.0);
    std::vector<std::vector<Vec3d>> out;
    for (int threads : {1, 2, 3, 7}) {
        std::vector<Vec3d> x(n, Vec3d::Zero());
        tbb::task_arena arena(threads);
        arena.execute([&] { solve_viscous(s, 5.0, b, x, 1e-10, 500); });
        out.push_back(x);
    }
    for (std::size_t k = 1; k < out.size(); ++k)
        CHECK(out[k] == out[0]);
}

TEST_CASE("viscous solve: one backward-Euler step of a shear wave on a periodic lattice") {
    // u_x = sin(2 pi z / L) on a periodic cubic lattice with the Morris coefficients of
    // hbp.strain_rate (g = -m F r^2 / (r^2 + eps^2), k = g 2 eta / rho^2). The discrete
    // operator's eigenvalue for this mode, lambda = sum_b k_ab (cos(kz dz) - 1), is what
    // one implicit step must damp the mode by: x = b / (1 - c lambda), to the solver's
    // tolerance. lambda itself approximates -nu k^2 (the continuum) within a few percent.
    const int N = 16;
    const double dp = 1.0 / N, L = 1.0, h = std::sqrt(3.0) * dp;
    const double rho = 1000, eta = 50, nu = eta / rho, m = rho * dp * dp * dp;
    const WendlandC2 W(h);
    const double eps2 = 0.01 * h * h;
    ViscousSystem s;
    const int n = N * N * N;
    auto idx = [&](int i, int j, int k) {
        return ((i + N) % N) + N * (((j + N) % N) + N * ((k + N) % N));
    };
    const int reach = int(std::ceil(2 * h / dp));
    double lambda = 0;
    const double kz = 2 * std::numbers::pi / L;
    for (int k = 0; k < N; ++k)
        for (int j = 0; j < N; ++j)
            for (int i = 0; i < N; ++i) {
                const int a = idx(i, j, k);
                if (s.particle.size() <= std::size_t(a)) {
                    s.particle.resize(n);
                    s.row_begin.resize(n);
                    s.row_len.resize(n);
                    s.kdiag.assign(n, 0.0);
                    s.wall_rhs.assign(n, Vec3d::Zero());
                }
                s.particle[a] = Index(a);
                s.row_begin[a] = s.col.size();
                double sum = 0, lam = 0;
                for (int dk = -reach; dk <= reach; ++dk)
                    for (int dj = -reach; dj <= reach; ++dj)
                        for (int di = -reach; di <= reach; ++di) {
                            const double r2 = dp * dp * (di * di + dj * dj + dk * dk);
                            if (r2 == 0 || r2 >= 4 * h * h)
                                continue;
                            const double g = -m * W.grad_factor(std::sqrt(r2)) * r2 / (r2 + eps2);
                            const float kab = float(g * 2 * eta / (rho * rho));
                            s.col.push_back(std::uint32_t(idx(i + di, j + dj, k + dk)));
                            s.coef.push_back(kab);
                            sum += kab;
                            lam += kab * (std::cos(kz * dk * dp) - 1);
                        }
                s.row_len[a] = std::uint32_t(s.col.size() - s.row_begin[a]);
                s.kdiag[a] = sum;
                lambda = lam;
            }
    s.used = s.col.size();
    // lambda against -nu k^2: the Morris operator is a consistent Laplacian on a lattice.
    CHECK(lambda == doctest::Approx(-nu * kz * kz).epsilon(0.05));
    // A step 50x the explicit limit 0.125 h^2 / nu.
    const double c = 50 * 0.125 * h * h / nu;
    std::vector<Vec3d> b(n), x(n);
    for (int a = 0; a < n; ++a) {
        const int k = a / (N * N);
        b[a] = Vec3d(std::sin(kz * k * dp), 0, 0);
        x[a] = b[a];
    }
    const SolveResult r = solve_viscous(s, c, b, x, 1e-10, 500);
    REQUIRE(r.converged);
    const double damp = 1.0 / (1.0 - c * lambda);
    double worst = 0;
    for (int a = 0; a < n; ++a)
        worst = std::max(worst, std::abs(x[a][0] - damp * b[a][0]));
    CHECK(damp < 0.5); // a stiff step: the mode is damped by more than half
    CHECK(worst <= 1e-8);
}
