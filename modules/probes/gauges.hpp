// What the probes measure, as functions of a cell list and the particles' arrays that a unit test
// can call with a hand-made particle set; the probes module only reads keys and writes rows.
#pragma once
#include "neighbor/cell_list.hpp"
#include "neighbor/kernel.hpp"

#include <span>
#include <vector>

// Every function here finds its particles through a CellList that binned `pos` with the
// particles' current kinds (it reads only the lists' fluid slots), and visits cells and CSR
// slots in a fixed order; sums are made in that order (or in a split tree fixed by the sizes
// alone), so a reading is the same to the bit for any thread count.
namespace sabo::gauges {

/// The particle arrays the gauges read: the store's between steps, or a test's.
struct Particles {
    std::span<const Vec3d> pos;
    std::span<const float> rho;
    std::span<const float> pressure; ///< read by shepard() only
    std::span<const Vec3f> velocity; ///< read by shepard() and profile() only
    double mass = 1;                 ///< of a fluid particle (rho0 dp^3)
};

/// The fluid fraction at which a level gauge puts the free surface: at a flat surface over a
/// uniformly filled half-space, half of the kernel's support lies in the fluid.
constexpr double kSurfaceFraction = 0.5;
/// Level samples per dp along the gauge's line (DualSPHysics' gauges sample at dp/2 or finer;
/// a quarter keeps the linear interpolation's error far below the reading's).
constexpr int kLevelSamplesPerDp = 4;

/// Samples of the fluid fraction sum_j (m / rho_j) W(|x - x_j|) over the fluid particles j at
/// (x, y, z0 + k dz), k = 0 .. f.size() - 1.
struct Column {
    double z0 = 0, dz = 0;
    std::vector<double> f;
};

/// The fraction along the vertical through (x, y), going up from `base` at spacing dz. The
/// samples are base + k dz, k >= 0, from the lowest one within the kernel's reach of a fluid
/// particle (those below are 0) to the first one past the reach of the highest; none when no
/// fluid particle is within the kernel's support of the line (or all are below base - 2h).
Column fraction_column(const CellList& cl, const Particles& p, const WendlandC2& w, double x,
                       double y, double base, double dz);

/// The height where the samples f (at z0 + k dz) first fall below `threshold` going up after
/// one at or above it, linear between the two samples: the lowest free surface above the
/// gauge's base. The samples may start below the threshold (a base at or in the floor, where
/// the fraction ramps up over the first particle layers). NaN when none reaches it (a dry
/// gauge, spray alone, or a film of one particle layer, whose fraction peaks at 0.43 for
/// h = sqrt(3) dp); the last sample's height when they end at or above it.
double level_crossing(std::span<const double> f, double z0, double dz,
                      double threshold = kSurfaceFraction);

/// The level gauge: level_crossing of fraction_column at dz = dp / kLevelSamplesPerDp.
double level(const CellList& cl, const Particles& p, const WendlandC2& w, double dp, double x,
             double y, double base);

/// The highest fluid particle within `radius` horizontally of (x, y), plus `half_dp` (the old
/// height gauge, which one splash particle over the gauge fools); NaN when there is none.
/// radius must not exceed the list's cell size.
double top(const CellList& cl, const Particles& p, double x, double y, double radius,
           double half_dp);

/// Kernel sums over the fluid particles around a point: the weight sum_j W V_j and the
/// pressure and velocity sums weighted alike (Shepard interpolation divides by the weight).
struct PointSums {
    double weight = 0, pressure = 0;
    Vec3d velocity = Vec3d::Zero();
};
/// The sums at x (wrapped into the domain on periodic axes), images across periodic axes
/// included. The kernel's support must not exceed the list's cell size.
PointSums shepard(const CellList& cl, const Particles& p, const WendlandC2& w, const Vec3d& x);

/// The farthest fluid particle along `axis` (plus half_dp) among those at most `contact` above
/// `floor` (z); NaN when there is none.
double front(const CellList& cl, const Particles& p, int axis, double floor, double contact,
             double half_dp);

/// Per bin of [from, to) along `axis`, split into `bins`: the mean of the fluid particles'
/// velocity component `component`, NaN for an empty bin.
std::vector<double> profile(const CellList& cl, const Particles& p, int axis, int component,
                            double from, double to, int bins);

} // namespace sabo::gauges
