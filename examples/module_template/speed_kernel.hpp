// The template module's kernel: each fluid particle's speed, scaled, into a field, and the
// largest of them. A free function of the particle arrays, so the unit test calls it directly.
#pragma once
#include "core/types.hpp"

#include <cstdint>
#include <span>

namespace speed_template {

/// speed[i] = scale |v_i| for fluid particles (0 for the others); returns the largest.
inline double speeds(std::span<const std::uint8_t> kind, std::span<const sabo::Vec3f> vel,
                     double scale, std::span<float> speed) {
    double top = 0;
    for (std::size_t i = 0; i < vel.size(); ++i) {
        const bool fluid = kind[i] == static_cast<std::uint8_t>(sabo::Kind::fluid);
        speed[i] = fluid ? static_cast<float>(scale * double(vel[i].norm())) : 0.0f;
        if (fluid && speed[i] > top)
            top = speed[i];
    }
    return top;
}

} // namespace speed_template
