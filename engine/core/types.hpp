// Basic numeric types shared by the engine and modules.
// Positions are double (large domains, small dp); per-particle state is float, as in DualSPHysics.
#pragma once
#include <Eigen/Core>
#include <cstdint>

namespace sabo {

using Vec3d = Eigen::Vector3d;
using Vec3f = Eigen::Vector3f;
using Index = std::uint32_t; ///< particle index inside the store (changes when sorted)
/// A particle's id: stable across the run (snapshots write it as uint64). 32 bits hold 4.29e9
/// particles, 800 GB of fields at about 190 B each; the store refuses to number more.
using ParticleId = std::uint32_t;

/// Particle kinds. The engine stores them; physics modules decide what each kind means.
enum class Kind : std::uint8_t { fluid = 0, boundary = 1, block = 2, excluded = 255 };

/// "fluid", "boundary", "block" or "excluded" (run.json keys, diagnostics).
constexpr const char* kind_name(Kind k) {
    switch (k) {
    case Kind::fluid:
        return "fluid";
    case Kind::boundary:
        return "boundary";
    case Kind::block:
        return "block";
    default:
        return "excluded";
    }
}

/// Bit mask over kinds, used by field declarations and kernels.
using KindMask = std::uint32_t;
constexpr KindMask kind_bit(Kind k) {
    return k == Kind::excluded ? 0u : 1u << static_cast<unsigned>(k);
}
constexpr KindMask kAllKinds = 0x7;

} // namespace sabo
