// What the boundary module shares about its walls (sim.shared<WallGeometry>("walls")): a test
// of whether a point lies in wall material, for modules that place things against walls (the
// blocks module cuts a structure keyed into terrain with it). Empty without the boundary module.
#pragma once
#include "core/types.hpp"

#include <functional>
#include <vector>

namespace sabo {

struct WallGeometry {
    /// Each wall shape's test: is x in its material, or on its fluid side closer than
    /// `clearance` to its surface? Set in the owner's configure(), valid after it.
    std::vector<std::function<bool(const Vec3d& x, double clearance)>> inside;

    bool contains(const Vec3d& x, double clearance) const {
        for (const auto& f : inside)
            if (f(x, clearance))
                return true;
        return false;
    }
};

} // namespace sabo
