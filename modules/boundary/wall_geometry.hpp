// What the boundary module shares about its walls (sim.shared<WallGeometry>("walls")): a test
// of whether a point lies in wall material, wall by wall, for modules that place things against
// walls (fluid fills are trimmed by it; the blocks module cuts a structure keyed into terrain
// with it) and for the geometry checks made before any particle exists. Empty without the
// boundary module.
#pragma once
#include "core/types.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <set>
#include <string>
#include <vector>

namespace sabo {

struct WallGeometry {
    struct Wall {
        std::string where; ///< the case table that made it, e.g. "boundary.tank[0]"
        /// Is x in its material, or on its fluid side closer than `clearance` to its surface?
        std::function<bool(const Vec3d& x, double clearance)> inside;
    };
    /// Set in the owner's configure(), valid after it.
    std::vector<Wall> walls;
    /// How the wall particles get their density: false, from the continuity equation (DBC,
    /// the fluid force pass gives them a density rate); true, set by the boundary module at
    /// each stage from the fluid beside them (mDBC): the force pass leaves them out.
    bool density_set = false;

    /// The first wall that holds x, or nullptr.
    const Wall* find(const Vec3d& x, double clearance) const {
        for (const auto& w : walls)
            if (w.inside(x, clearance))
                return &w;
        return nullptr;
    }
    bool contains(const Vec3d& x, double clearance) const { return find(x, clearance) != nullptr; }

    /// How much of a box's dp lattice (n[a] points along axis a at lo + (i + 1/2) dp) lies in
    /// wall material or closer than `clearance` to it, and in which walls. Tested on every
    /// stride-th point along each axis, about `samples` points at most, so that a large fill
    /// is checked in a fraction of the time its particles take to make; exact when
    /// n[0] n[1] n[2] <= samples. With `only` (a mask of the lattice, x fastest: a mesh's
    /// inside) every point it keeps is tested and no other.
    struct Overlap {
        double fraction = 0;
        std::set<std::string> walls;
    };
    Overlap overlap(const Vec3d& lo, double dp, const std::array<long, 3>& n, double clearance,
                    double samples = 2e5, const std::vector<char>* only = nullptr) const {
        Overlap o;
        if (walls.empty())
            return o;
        const double total = double(n[0]) * double(n[1]) * double(n[2]);
        const long stride =
            only ? 1L : std::max(1L, static_cast<long>(std::ceil(std::cbrt(total / samples))));
        long tested = 0, hit = 0;
        for (long k = 0; k < n[2]; k += stride)
            for (long j = 0; j < n[1]; j += stride)
                for (long i = 0; i < n[0]; i += stride) {
                    if (only && !(*only)[std::size_t((k * n[1] + j) * n[0] + i)])
                        continue;
                    ++tested;
                    if (const Wall* w =
                            find(lo + dp * Vec3d(i + 0.5, j + 0.5, k + 0.5), clearance)) {
                        ++hit;
                        o.walls.insert(w->where);
                    }
                }
        o.fraction = tested ? double(hit) / double(tested) : 0.0;
        return o;
    }
};

/// "boundary.tank[0], boundary.terrain[0]"
inline std::string join(const std::set<std::string>& names) {
    std::string s;
    for (const auto& n : names)
        s += (s.empty() ? "" : ", ") + n;
    return s;
}

} // namespace sabo
