// The boundary.mdbc node's loop (see mdbc.hpp).
#include "boundary/mdbc.hpp"

#include "neighbor/pair_loop.hpp"
#include "sph/sph.hpp"

#include <tbb/parallel_reduce.h>

namespace sabo {

std::array<std::uint64_t, 2> mdbc_walls(const CellList& cl, std::span<const Vec3d> pos,
                                        std::span<const std::uint8_t> kind,
                                        std::span<const Vec3f> ghost, std::span<float> rho,
                                        std::span<float> pressure, std::span<float> drho,
                                        std::span<Vec3f> vel, const MdbcParams& prm) {
    using namespace pair_loop_detail;
    const CellGrid& grid = cl.grid();
    const Domain& dom = grid.domain();
    const Vec3d size = grid.cell_size();
    const Index* order = cl.order().data();
    const float* const off[3] = {cl.offsets(0), cl.offsets(1), cl.offsets(2)};
    const double support = prm.kernel.support();
    const float r2max = static_cast<float>(support * support);
    const float cull = cull2(cl, r2max); // the cells may have been refreshed since their binning
    constexpr auto kB = static_cast<std::uint8_t>(Kind::boundary);
    using Counts = std::array<std::uint64_t, 2>;
    return tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, pos.size(), 1024), Counts{0, 0},
        [&](const tbb::blocked_range<std::size_t>& r, Counts n) {
            NeighborBatch::Part part;
            AdjacentCell adj[27];
            std::size_t cell = std::size_t(-1);
            int na = 0;
            for (std::size_t i = r.begin(); i < r.end(); ++i) {
                if (kind[i] != kB)
                    continue;
                const Vec3d xg = dom.wrap(pos[i] + ghost[i].cast<double>());
                const auto ic = grid.coords(xg);
                // Consecutive walls mostly share their ghosts' cell: its neighbourhood once.
                if (const std::size_t gc = grid.linear(ic[0], ic[1], ic[2]); gc != cell) {
                    cell = gc;
                    na = cl.fluid_near(gc) ? cl.adjacent(gc, adj) : 0;
                }
                MdbcSums sums;
                Vec3d vsum = Vec3d::Zero(); // sum V W v: the fluid's velocity at the ghost
                auto add = [&](NeighborBatch::Part& pt) {
                    for (int k = 0; k < pt.n; ++k) {
                        const Vec3d dx(pt.dx[k], pt.dy[k], pt.dz[k]);
                        const double rr = std::sqrt(double(pt.r2[k]));
                        const double w = prm.kernel.w(rr), vol = prm.mass / double(rho[pt.j[k]]);
                        sums.add(dx, w, prm.kernel.grad_factor(rr), vol, prm.mass);
                        vsum += (vol * w) * vel[pt.j[k]].cast<double>();
                    }
                    pt.n = 0;
                };
                if (na > 0) {
                    float o[3];
                    for (int a = 0; a < 3; ++a)
                        o[a] = static_cast<float>(xg[a] - (dom.lo[a] + double(ic[a]) * size[a]));
                    part.n = 0;
                    for (int q = 0; q < na; ++q) {
                        if (box_distance2(o, adj[q], size) >= cull)
                            continue;
                        // Fluid slots only: a wall is never among them, so i is never one.
                        collect<kSimdDefault>(part, adj[q].b, adj[q].f, Index(i), o, adj[q].d,
                                              r2max, order, off, add);
                    }
                    add(part);
                }
                const MdbcDensity d =
                    mdbc_density(sums, -ghost[i].cast<double>(), prm.rho0, prm.det_min);
                rho[i] = static_cast<float>(d.rho);
                pressure[i] = eos_pressure(prm.eos_B, prm.rho0, prm.eos_gamma, rho[i]);
                drho[i] = 0.0f;
                if (prm.penetration) {
                    const Vec3d vb = d.how == MdbcHow::none
                                         ? Vec3d::Zero()
                                         : mdbc_wall_velocity(vsum / sums.a(0, 0),
                                                              ghost[i].cast<double>());
                    vel[i] = vb.cast<float>();
                }
                if (d.how != MdbcHow::none)
                    ++n[d.how == MdbcHow::shepard];
            }
            return n;
        },
        [](Counts a, const Counts& b) {
            a[0] += b[0];
            a[1] += b[1];
            return a;
        });
}

} // namespace sabo
