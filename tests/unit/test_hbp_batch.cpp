// The HBP pair terms on batches (modules/hbp/hbp_batch.hpp), which hbp.strain_rate and
// hbp.forces run on the SIMD pair driver: against a double evaluation of PHYSICS.md §3's sums
// (velocity gradient with no-slip ghosts, the implicit system's factors, the Morris and
// stress-divergence forces, the Coulomb base's split and the free-slip skip), and the wall term
// to the bit against the reaction that blocks.fluid evaluates per pair.
#include "blocks/blocks_kernels.hpp"
#include "hbp/hbp_batch.hpp"
#include "sph_params.hpp"

#include <doctest/doctest.h>

#include <random>

using namespace sabo;

namespace {

constexpr auto kF = static_cast<std::uint8_t>(Kind::fluid);
constexpr auto kB = static_cast<std::uint8_t>(Kind::boundary);
constexpr auto kK = static_cast<std::uint8_t>(Kind::block);

/// Particle 0 (fluid) and n neighbours of each part: fluid ones in part 0, walls (boundary and
/// block particles, alternating) in part 1, each part padded like gather_batched pads it.
struct Scene {
    static constexpr int n = 150;
    double h = 0.02, mass = 0.008, eps2 = 0.01 * 0.02 * 0.02;
    WendlandC2 w{0.02};
    HbpConst c{0.008, 0.02, WendlandC2(0.02)};
    std::vector<float> vel, rho, eta, p, stress;
    std::vector<std::uint8_t> kind;
    std::vector<std::uint32_t> compact;
    NeighborBatch::Part part[2];
    std::vector<Vec3d> dx[2];
    std::vector<Index> jj[2];

    explicit Scene(unsigned seed) {
        std::mt19937 rng(seed);
        std::uniform_real_distribution<double> u(-1, 1);
        const int total = 1 + 2 * n;
        vel.resize(3 * total);
        rho.resize(total);
        eta.resize(total);
        p.resize(total);
        stress.resize(6 * total);
        kind.resize(total);
        compact.resize(total);
        for (int j = 0; j < total; ++j) {
            for (int a = 0; a < 3; ++a)
                vel[3 * j + a] = float(u(rng));
            rho[j] = float(1600 + 50 * u(rng));
            eta[j] = float(10 + 9 * u(rng));
            p[j] = float(500 * u(rng)); // some pairs in tension
            for (int a = 0; a < 6; ++a)
                stress[6 * j + a] = float(50 * u(rng));
            kind[j] = j == 0 || j <= n ? kF : (j % 2 ? kB : kK);
            compact[j] = std::uint32_t(7 * j + 3);
        }
        for (int q = 0; q < 2; ++q) {
            NeighborBatch::Part& pt = part[q];
            pt.n = 0;
            while (pt.n < n) {
                const Vec3d d = 2 * h * Vec3d(u(rng), u(rng), u(rng));
                if (d.squaredNorm() >= 4 * h * h * 0.999)
                    continue;
                const Vec3f f = d.cast<float>();
                const Index j = Index(1 + q * n + pt.n);
                pt.j[pt.n] = j;
                pt.dx[pt.n] = f.x();
                pt.dy[pt.n] = f.y();
                pt.dz[pt.n] = f.z();
                pt.r2[pt.n] = (f.x() * f.x() + f.y() * f.y()) + f.z() * f.z();
                dx[q].push_back(f.cast<double>());
                jj[q].push_back(j);
                ++pt.n;
            }
            while (pt.n % NeighborBatch::kLanes) { // padding: j = i, zero separation
                pt.j[pt.n] = 0;
                pt.dx[pt.n] = pt.dy[pt.n] = pt.dz[pt.n] = pt.r2[pt.n] = 0;
                ++pt.n;
            }
        }
    }
    Vec3d v(Index j) const { return {vel[3 * j], vel[3 * j + 1], vel[3 * j + 2]}; }
    HbpSelf self() const { return {vel[0], vel[1], vel[2], rho[0], eta[0], p[0], &stress[0]}; }
    HbpNeighbours nb() const {
        return {vel.data(), rho.data(), eta.data(), p.data(), stress.data(), kind.data()};
    }
    /// sum_j (m / rho_j) F (v_j~ - v_i) r_ij^T over part q, and the scale of its round-off.
    Eigen::Matrix3d gradient(int q, bool skip_boundary, double& scale) const {
        Eigen::Matrix3d G = Eigen::Matrix3d::Zero();
        scale = 0;
        for (std::size_t k = 0; k < jj[q].size(); ++k) {
            const Index j = jj[q][k];
            if (skip_boundary && kind[j] == kB)
                continue;
            const Vec3d dv = q == 0 ? Vec3d(v(j) - v(0)) : Vec3d(2.0 * (v(j) - v(0)));
            const Eigen::Matrix3d t =
                mass / rho[j] * w.grad_factor(dx[q][k].norm()) * dv * dx[q][k].transpose();
            G += t;
            scale += t.cwiseAbs().sum();
        }
        return G;
    }
};

// Float against double: each term carries ~20 float roundings (~1e-6 relative) and a 150-term
// float sum adds at most n eps (~1e-5) of the sum of |terms|; 2e-5 of that sum bounds both, while
// a wrong formula or a lost term is off by far more.
constexpr double kTol = 2e-5;

} // namespace

TEST_CASE("strain_batch: the velocity gradient, the rows' factors and the walls' sums") {
    const Scene s(11);
    StrainLanes acc;
    acc.clear();
    std::vector<float> g(NeighborBatch::kCap + NeighborBatch::kLanes, -1.0f);
    std::vector<std::uint32_t> col(g.size(), 0);
    strain_batch<false, true>(s.c, s.self(), s.part[0], s.nb(), WallKinds{}, acc, g.data(),
                              s.compact.data(), col.data());
    strain_batch<true, true>(s.c, s.self(), s.part[1], s.nb(), WallKinds{}, acc);

    double sc0 = 0, sc1 = 0;
    const Eigen::Matrix3d G = s.gradient(0, false, sc0) + s.gradient(1, false, sc1);
    CHECK((acc.grad().cast<double>() - G).cwiseAbs().maxCoeff() < kTol * (sc0 + sc1));
    CHECK(G.cwiseAbs().maxCoeff() > 1e-2 * (sc0 + sc1) / 9); // not vacuous

    // Rows: g = -m F r^2 / (r^2 + eps^2) and the neighbour's compact index per entry.
    double worst = 0, largest = 0;
    for (int k = 0; k < Scene::n; ++k) {
        const double r2 = s.dx[0][k].squaredNorm();
        const double ref = -s.mass * s.w.grad_factor(std::sqrt(r2)) * r2 / (r2 + s.eps2);
        worst = std::max(worst, std::abs(g[k] - ref));
        largest = std::max(largest, std::abs(ref));
        CHECK(col[k] == s.compact[s.jj[0][k]]);
    }
    // One term: a few float roundings of the largest factor. The bound is absolute because
    // near the support's edge F = f (1 - q/2)^3 loses relative digits to the cancellation in
    // 1 - q/2 (3e-5 relative there, with an absolute error ~1e-7 of the largest factor).
    CHECK(worst < 1e-6 * largest);
    for (int k = Scene::n; k < s.part[0].n; ++k)
        CHECK(g[k] == 0.0f); // the padding's factor is zero

    // Walls: sum_w g / rho_w and sum_w g v_w / rho_w.
    double wg = 0, wg_abs = 0;
    Vec3d wgv = Vec3d::Zero();
    for (int k = 0; k < Scene::n; ++k) {
        const Index j = s.jj[1][k];
        const double r2 = s.dx[1][k].squaredNorm();
        const double t =
            -s.mass * s.w.grad_factor(std::sqrt(r2)) * r2 / (r2 + s.eps2) / double(s.rho[j]);
        wg += t;
        wg_abs += std::abs(t);
        wgv += t * s.v(j);
    }
    CHECK(std::abs(acc.wall_g() - wg) < kTol * wg_abs);
    CHECK((acc.wall_gv().cast<double>() - wgv).norm() < kTol * wg_abs);
}

TEST_CASE("strain_batch: a free-slip wall adds nothing, a block stays no-slip") {
    const Scene s(12);
    WallKinds wk;
    wk.skip = kB;
    StrainLanes acc;
    acc.clear();
    strain_batch<true, true, true>(s.c, s.self(), s.part[1], s.nb(), wk, acc);
    double sc = 0;
    const Eigen::Matrix3d G = s.gradient(1, true, sc);
    CHECK((acc.grad().cast<double>() - G).cwiseAbs().maxCoeff() < kTol * sc);
    double full = 0;
    CHECK((s.gradient(1, false, full) - G).cwiseAbs().maxCoeff() > 1e-2 * full / 9);
}

TEST_CASE("force_batch: Morris and stress-divergence terms, the Coulomb base's split") {
    const Scene s(13);
    const Vec3d vi = s.v(0);
    auto morris = [&](int q, std::size_t k, double eta_j, const Vec3d& vj) {
        const double r2 = s.dx[q][k].squaredNorm();
        const Index j = s.jj[q][k];
        return Vec3d(s.mass * (s.eta[0] + eta_j) / (double(s.rho[0]) * s.rho[j]) *
                     s.w.grad_factor(std::sqrt(r2)) * r2 / (r2 + s.eps2) * (vi - vj));
    };
    // Fluid neighbours, Morris form.
    {
        ForceLanes acc;
        acc.clear();
        force_batch<false, false, false>(s.c, s.self(), s.part[0], s.nb(), WallKinds{}, acc);
        Vec3d ref = Vec3d::Zero();
        double sc = 0;
        for (int k = 0; k < Scene::n; ++k) {
            const Index j = s.jj[0][k];
            const Vec3d t = morris(0, k, s.eta[j], s.v(j));
            ref += t;
            sc += t.norm();
        }
        CHECK((ForceLanes::sum(acc.visc).cast<double>() - ref).norm() < kTol * sc);
        CHECK(ref.norm() > 1e-3 * sc);
    }
    // Fluid neighbours, stress form: m (tau_i / rho_i^2 + tau_j / rho_j^2) . F r_ij.
    {
        ForceLanes acc;
        acc.clear();
        force_batch<false, true, false>(s.c, s.self(), s.part[0], s.nb(), WallKinds{}, acc);
        auto tau = [&](Index j) {
            const float* t = &s.stress[6 * j];
            Eigen::Matrix3d m;
            m << t[0], t[3], t[4], t[3], t[1], t[5], t[4], t[5], t[2];
            return m;
        };
        Vec3d ref = Vec3d::Zero();
        double sc = 0;
        for (int k = 0; k < Scene::n; ++k) {
            const Index j = s.jj[0][k];
            const Vec3d gW = s.w.grad_factor(s.dx[0][k].norm()) * s.dx[0][k];
            const double ri = s.rho[0], rj = s.rho[j];
            const Vec3d t = s.mass * (tau(0) / (ri * ri) + tau(j) / (rj * rj)) * gW;
            ref += t;
            sc += t.norm();
        }
        CHECK((ForceLanes::sum(acc.visc).cast<double>() - ref).norm() < kTol * sc);
    }
    // Walls with the Coulomb base: blocks to visc, boundary walls to wall, and the boundary's
    // pressure force -m (p_i + p_w) / (rho_i rho_w) F r_iw from compressed pairs to wn.
    {
        ForceLanes acc;
        acc.clear();
        WallKinds wk;
        wk.block = kK;
        force_batch<true, false, true>(s.c, s.self(), s.part[1], s.nb(), wk, acc);
        Vec3d visc = Vec3d::Zero(), wall = Vec3d::Zero(), wn = Vec3d::Zero();
        double sc = 0, sn = 0;
        for (int k = 0; k < Scene::n; ++k) {
            const Index j = s.jj[1][k];
            const Vec3d t = morris(1, k, s.eta[0], 2.0 * s.v(j) - vi); // eta_i, ghost velocity
            sc += t.norm();
            (s.kind[j] == kK ? visc : wall) += t;
            const double pp = double(s.p[0]) + s.p[j];
            if (s.kind[j] == kB && pp > 0) {
                const Vec3d f = s.mass * pp / (double(s.rho[0]) * s.rho[j]) *
                                s.w.grad_factor(s.dx[1][k].norm()) * s.dx[1][k];
                wn -= f;
                sn += f.norm();
            }
        }
        CHECK((ForceLanes::sum(acc.visc).cast<double>() - visc).norm() < kTol * sc);
        CHECK((ForceLanes::sum(acc.wall).cast<double>() - wall).norm() < kTol * sc);
        CHECK((ForceLanes::sum(acc.wn).cast<double>() - wn).norm() < kTol * sn);
        CHECK(visc.norm() > 1e-3 * sc);
        CHECK(wall.norm() > 1e-3 * sc);
        CHECK(sn > 0);
    }
}

TEST_CASE("force_batch: each wall term is to the bit minus blocks.fluid's reaction") {
    // blocks.fluid's pair kernel (blocks::FluidKernel, the production code) gives block or wall
    // particle k the reaction of fluid neighbour j; hbp.forces' wall term on j (force_batch)
    // must be exactly its opposite, pair by pair. The kernel's pressure and artificial viscosity
    // are switched off here (zero pressure, alpha 0: they add exact zeros), leaving its viscous
    // term. Giving the kernel k's viscosity instead of j's made this fail.
    const Scene s(14);
    SphParams p = test::water_params();
    p.h = s.h; // the scene's kernel and particle mass
    p.mass = s.mass;
    p.alpha_h = p.beta_h = 0;
    const blocks::FluidSetup fs(p, s.c.eta2, true, false);
    std::vector<Vec3f> vel(s.rho.size());
    for (std::size_t j = 0; j < vel.size(); ++j)
        vel[j] = s.v(Index(j)).cast<float>();
    const std::vector<float> zero(s.rho.size(), 0.0f);
    std::vector<Vec3f> force(s.rho.size());
    const blocks::FluidKernel kernel{{fs, s.kind, {}}, vel, s.rho, zero, s.eta, force};
    int checked = 0;
    for (int k = 0; k < Scene::n; ++k) {
        NeighborBatch::Part one;
        one.n = NeighborBatch::kLanes;
        for (int l = 0; l < one.n; ++l) {
            one.j[l] = l == 0 ? s.part[1].j[k] : 0;
            one.dx[l] = l == 0 ? s.part[1].dx[k] : 0.0f;
            one.dy[l] = l == 0 ? s.part[1].dy[k] : 0.0f;
            one.dz[l] = l == 0 ? s.part[1].dz[k] : 0.0f;
            one.r2[l] = l == 0 ? s.part[1].r2[k] : 0.0f;
        }
        ForceLanes acc;
        acc.clear();
        force_batch<true, false, false>(s.c, s.self(), one, s.nb(), WallKinds{}, acc);
        const Vec3f on_fluid = ForceLanes::sum(acc.visc);
        // The kernel sees the pair from the solid's side: dx = x_k - x_j.
        const Index bk = one.j[0];
        Vec3f reaction = Vec3f::Zero();
        kernel.pair(bk, 0, -s.dx[1][k], double(one.r2[0]), reaction);
        checked += on_fluid == -reaction;
        CHECK(on_fluid.norm() > 0);
    }
    CHECK(checked == Scene::n);
}
