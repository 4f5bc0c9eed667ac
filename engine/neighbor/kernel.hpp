// Wendland C2 kernel in 3D (PHYSICS.md §1): W = aD (1 - q/2)^4 (2q + 1), support 2h.
// grad_factor(r) is F with grad_a W_ab = F r_ab, so a pair loop never divides by r.
#pragma once
#include <cmath>
#include <numbers>

namespace sabo {

struct WendlandC2 {
    double h = 1;
    double a_d = 0; ///< 21 / (16 pi h^3)
    double inv_h = 1;
    double f_coef = 0; ///< -5 aD / h^2

    WendlandC2() = default;
    explicit WendlandC2(double h_)
        : h(h_), a_d(21.0 / (16.0 * std::numbers::pi * h_ * h_ * h_)), inv_h(1.0 / h_),
          f_coef(-5.0 * a_d / (h_ * h_)) {}
    double support() const { return 2 * h; }

    template <class R> R w(R r) const {
        const R q = r * R(inv_h);
        if (q >= R(2))
            return R(0);
        const R t = R(1) - R(0.5) * q;
        return R(a_d) * t * t * t * t * (R(2) * q + R(1));
    }
    /// F(r): grad_a W_ab = F(r) * r_ab. Zero outside the support.
    template <class R> R grad_factor(R r) const {
        const R q = r * R(inv_h);
        if (q >= R(2))
            return R(0);
        const R t = R(1) - R(0.5) * q;
        return R(f_coef) * t * t * t;
    }
};

/// F from r^2 in float, for the SIMD pair loops: the operations of WendlandC2::grad_factor<float>
/// of sqrt(r^2), with the support test selected instead of branched (f_coef and inv_h as float).
inline float wendland_grad_factor_r2(float f_coef, float inv_h, float r2) {
    const float q = std::sqrt(r2) * inv_h;
    const float t = 1.0f - 0.5f * q;
    const float F = f_coef * t * t * t; // computed, then selected: no branch in a SIMD loop
    return q >= 2.0f ? 0.0f : F;
}

} // namespace sabo
