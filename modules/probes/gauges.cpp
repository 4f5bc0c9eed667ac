// The gauges' measurements over a cell list (gauges.hpp): a vertical line's 3 x 3 column of
// cells for the level and top gauges, the 27 cells around a point for Shepard values, the cells
// below a height for the front and a slab of cells for a profile.
#include "probes/gauges.hpp"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

namespace sabo::gauges {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

/// Calls f(j, rh2) for each fluid particle j (each periodic image of one) whose horizontal
/// distance squared rh2 from the vertical through (x, y) is below r2max, which must not exceed
/// the cells' size squared: the cells are the 3 x 3 columns around the line's, layer by layer
/// from the bottom, each layer's cells in for_each_adjacent_cell order, slots in CSR order.
template <class F>
void for_each_in_column(const CellList& cl, const Particles& p, double x, double y, double r2max,
                        F&& f) {
    const CellGrid& g = cl.grid();
    const Vec3d line = g.domain().wrap(Vec3d(x, y, g.domain().lo[2]));
    const auto c = g.coords(line);
    struct ColumnCell {
        std::size_t bottom; // the cell in layer 0
        double sx, sy;      // the periodic image shift
    };
    ColumnCell cells[9];
    int n = 0;
    // Layer 0 of the 27 cells around (c[0], c[1], 0): the column's cells and their shifts. A
    // height gauge needs a closed z axis (the module refuses a periodic one), so rel[2] = 0
    // has no z shift.
    cl.for_each_adjacent_cell(c[0], c[1], 0,
                              [&](std::size_t cell, const Vec3d& shift, const int(&rel)[3]) {
                                  if (rel[2] == 0)
                                      cells[n++] = {cell, shift[0], shift[1]};
                              });
    const auto& d = g.dims();
    const std::size_t layer = std::size_t(d[0]) * d[1];
    const auto order = cl.order();
    for (int iz = 0; iz < d[2]; ++iz)
        for (int k = 0; k < n; ++k) {
            const std::size_t cell = cells[k].bottom + std::size_t(iz) * layer;
            for (std::uint32_t s = cl.cell_begin(cell); s < cl.fluid_end(cell); ++s) {
                const Index j = order[s];
                const double hx = line[0] - (p.pos[j][0] + cells[k].sx);
                const double hy = line[1] - (p.pos[j][1] + cells[k].sy);
                const double rh2 = hx * hx + hy * hy;
                if (rh2 < r2max)
                    f(j, rh2);
            }
        }
}

/// The cell layer (z index) holding height z, z clamped into the domain first (a height far
/// outside it would overflow the cell index).
int layer_of(const CellGrid& g, double z) {
    const Domain& d = g.domain();
    return g.coords(Vec3d(d.lo[0], d.lo[1], std::clamp(z, d.lo[2], d.hi[2])))[2];
}

} // namespace

Column fraction_column(const CellList& cl, const Particles& p, const WendlandC2& w, double x,
                       double y, double base, double dz) {
    struct Near {
        double z, rh2, vol;
    };
    const double R = w.support();
    std::vector<Near> near;
    for_each_in_column(cl, p, x, y, R * R, [&](Index j, double rh2) {
        near.push_back({p.pos[j][2], rh2, p.mass / double(p.rho[j])});
    });
    Column col{base, dz, {}};
    if (near.empty())
        return col;
    // By height, so that each sample sums the particles within 2h of it as one stretch; stable,
    // so that equal heights keep the gather's fixed order and every sum its order.
    std::stable_sort(near.begin(), near.end(),
                     [](const Near& a, const Near& b) { return a.z < b.z; });
    const double k0 = std::max(0.0, std::ceil((near.front().z - R - base) / dz));
    const double k1 = std::floor((near.back().z + R - base) / dz) + 1; // past the highest's reach
    if (k1 < k0)
        return col;
    col.z0 = base + k0 * dz;
    col.f.assign(static_cast<std::size_t>(k1 - k0) + 1, 0.0);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, col.f.size(), 32), [&](const auto& r) {
        for (std::size_t k = r.begin(); k < r.end(); ++k) {
            const double z = col.z0 + double(k) * dz;
            auto it = std::lower_bound(near.begin(), near.end(), z - R,
                                       [](const Near& a, double v) { return a.z < v; });
            double s = 0;
            for (; it != near.end() && it->z < z + R; ++it) {
                const double vz = it->z - z;
                s += it->vol * w.w(std::sqrt(it->rh2 + vz * vz));
            }
            col.f[k] = s;
        }
    });
    return col;
}

double level_crossing(std::span<const double> f, double z0, double dz, double threshold) {
    std::size_t k = 0;
    while (k < f.size() && !(f[k] >= threshold))
        ++k;
    if (k == f.size())
        return kNaN;
    while (k + 1 < f.size() && f[k + 1] >= threshold)
        ++k;
    if (k + 1 == f.size())
        return z0 + double(k) * dz;
    // f[k] >= threshold > f[k + 1], so the denominator is positive.
    const double t = (f[k] - threshold) / (f[k] - f[k + 1]);
    return z0 + (double(k) + t) * dz;
}

double level(const CellList& cl, const Particles& p, const WendlandC2& w, double dp, double x,
             double y, double base) {
    const Column col = fraction_column(cl, p, w, x, y, base, dp / kLevelSamplesPerDp);
    return level_crossing(col.f, col.z0, col.dz);
}

double top(const CellList& cl, const Particles& p, double x, double y, double radius,
           double half_dp) {
    double z = -kInf;
    for_each_in_column(cl, p, x, y, radius * radius,
                       [&](Index j, double) { z = std::max(z, p.pos[j][2] + half_dp); });
    return std::isfinite(z) ? z : kNaN;
}

PointSums shepard(const CellList& cl, const Particles& p, const WendlandC2& w, const Vec3d& x) {
    const CellGrid& g = cl.grid();
    const Vec3d at = g.domain().wrap(x);
    const auto c = g.coords(at);
    const double r2max = w.support() * w.support();
    const auto order = cl.order();
    PointSums s;
    cl.for_each_adjacent_cell(c[0], c[1], c[2], [&](std::size_t cell, const Vec3d& shift, auto&) {
        for (std::uint32_t a = cl.cell_begin(cell); a < cl.fluid_end(cell); ++a) {
            const Index j = order[a];
            const double r2 = (at - (p.pos[j] + shift)).squaredNorm();
            if (r2 >= r2max)
                continue;
            const double wv = w.w(std::sqrt(r2)) * p.mass / p.rho[j];
            s.weight += wv;
            s.pressure += wv * p.pressure[j];
            s.velocity += wv * p.velocity[j].cast<double>();
        }
    });
    return s;
}

double front(const CellList& cl, const Particles& p, int axis, double floor, double contact,
             double half_dp) {
    const CellGrid& g = cl.grid();
    // Cells are numbered layer by layer from the bottom: those up to floor + contact's layer
    // are a prefix of the numbering.
    const std::size_t cells =
        std::size_t(layer_of(g, floor + contact) + 1) * g.dims()[0] * g.dims()[1];
    const auto order = cl.order();
    // A maximum is the same in any order of the reduction.
    const double x = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, cells, 256), -kInf,
        [&](const tbb::blocked_range<std::size_t>& r, double m) {
            for (std::size_t c = r.begin(); c < r.end(); ++c)
                for (std::uint32_t a = cl.cell_begin(c); a < cl.fluid_end(c); ++a) {
                    const Index j = order[a];
                    if (p.pos[j][2] - floor <= contact)
                        m = std::max(m, p.pos[j][axis] + half_dp);
                }
            return m;
        },
        [](double a, double b) { return std::max(a, b); });
    // + 0.0: std::max keeps either of -0 and +0 when they tie, and the sum makes both +0.
    return std::isfinite(x) ? x + 0.0 : kNaN;
}

std::vector<double> profile(const CellList& cl, const Particles& p, int axis, int component,
                            double from, double to, int bins) {
    struct Sums {
        std::vector<double> sum; // empty until a particle falls in a bin
        std::vector<std::int64_t> count;
    };
    const CellGrid& g = cl.grid();
    const Domain& dom = g.domain();
    const auto& d = g.dims();
    // The cells along `axis` that [from, to) meets (coordinates clamped into the domain).
    auto index_on_axis = [&](double v) {
        Vec3d x = dom.lo;
        x[axis] = std::clamp(v, dom.lo[axis], dom.hi[axis]);
        return g.coords(x)[axis];
    };
    const int lo = index_on_axis(from), hi = index_on_axis(to);
    const double width = (to - from) / bins;
    const auto order = cl.order();
    const std::size_t cells = cl.cells();
    // The sums' order is the split tree of parallel_deterministic_reduce, fixed by the cell
    // count and the grain alone; a grain of at least 1/256 of the cells bounds the number of
    // leaves (each copies the bins).
    const std::size_t grain = std::max<std::size_t>(64, cells / 256);
    Sums t = tbb::parallel_deterministic_reduce(
        tbb::blocked_range<std::size_t>(0, cells, grain), Sums{},
        [&](const tbb::blocked_range<std::size_t>& r, Sums s) {
            for (std::size_t c = r.begin(); c < r.end(); ++c) {
                const std::size_t ic[3] = {c % d[0], (c / d[0]) % d[1],
                                           c / (std::size_t(d[0]) * d[1])};
                if (int(ic[axis]) < lo || int(ic[axis]) > hi)
                    continue;
                for (std::uint32_t a = cl.cell_begin(c); a < cl.fluid_end(c); ++a) {
                    const Index j = order[a];
                    const double u = (p.pos[j][axis] - from) / width;
                    if (!(u >= 0 && u < bins))
                        continue;
                    if (s.sum.empty()) {
                        s.sum.assign(bins, 0.0);
                        s.count.assign(bins, 0);
                    }
                    const auto b = static_cast<std::size_t>(u);
                    s.sum[b] += p.velocity[j][component];
                    ++s.count[b];
                }
            }
            return s;
        },
        [](Sums a, const Sums& b) {
            if (b.sum.empty())
                return a;
            if (a.sum.empty())
                return b;
            for (std::size_t k = 0; k < a.sum.size(); ++k) {
                a.sum[k] += b.sum[k];
                a.count[k] += b.count[k];
            }
            return a;
        },
        tbb::simple_partitioner{});
    std::vector<double> mean(bins, kNaN);
    for (std::size_t k = 0; k < t.sum.size(); ++k)
        if (t.count[k] > 0)
            mean[k] = t.sum[k] / double(t.count[k]);
    return mean;
}

} // namespace sabo::gauges
