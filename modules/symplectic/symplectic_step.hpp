// The symplectic predictor/corrector of one particle (PHYSICS.md §6, DualSPHysics form) and the
// exclusion test, as the symplectic module's nodes apply them to every particle (symplectic.cpp);
// free functions so that tests can integrate a particle without a simulation.
//
//   predictor:  rho^{n+1/2} = rho^n + dt/2 drho^n;  v^{n+1/2} = v^n + dt/2 a^n;
//               r^{n+1/2} = r^n + dt/2 v^n
//   corrector:  rho^{n+1} = rho^n (2 - eps) / (2 + eps), eps = -(drho^{n+1/2} / rho^{n+1/2}) dt;
//               v^{n+1} = v^n + dt a^{n+1/2};  r^{n+1} = r^{n+1/2} + dt/2 v^{n+1}
// (the corrector's position from the predictor's r^{n+1/2}: the same as r^n + dt/2 (v^n +
// v^{n+1}) in exact arithmetic, without a copy of r^n).
#pragma once
#include "core/types.hpp"
#include "neighbor/cell_list.hpp"

#include <cmath>
#include <cstdint>
#include <optional>

namespace sabo::symplectic {

inline float predict_density(float rho_n, float drho, float dtf) {
    return rho_n + 0.5f * dtf * drho;
}
inline float correct_density(float rho_n, float rho_half, float drho, float dtf) {
    const float eps = -(drho / rho_half) * dtf;
    return rho_n * (2.0f - eps) / (2.0f + eps);
}
inline Vec3f predict_velocity(const Vec3f& v_n, const Vec3f& a, float dtf) {
    return v_n + (0.5f * dtf) * a;
}
inline Vec3f correct_velocity(const Vec3f& v_n, const Vec3f& a, float dtf) {
    return v_n + dtf * a;
}
/// Half a step's drift: r + dt/2 v (v^n in the predictor, v^{n+1} in the corrector), wrapped
/// on periodic axes.
inline Vec3d drift(const Domain& dom, const Vec3d& r, const Vec3f& v, double dt) {
    return dom.wrap(r + (0.5 * dt) * v.cast<double>());
}

/// Why a fluid particle is excluded (excluded.h5 `reason`).
enum class Why : std::uint8_t {
    density_low = 1,
    density_high = 2,
    left_domain = 3,
    non_finite = 4
};

/// A fluid particle's reason to be excluded after a half-step, if any: a non-finite density or
/// position first, then a density outside [rho_min, rho_max], then a place outside the domain.
inline std::optional<Why> exclusion(float rho, const Vec3d& r, float rho_min, float rho_max,
                                    const Domain& dom) {
    if (!(std::isfinite(rho) && r.allFinite()))
        return Why::non_finite;
    if (rho < rho_min)
        return Why::density_low;
    if (rho > rho_max)
        return Why::density_high;
    if (!dom.inside(r))
        return Why::left_domain;
    return std::nullopt;
}

} // namespace sabo::symplectic
