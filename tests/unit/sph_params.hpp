// The SPH parameter set the unit tests' pair checks share: water, dp 1 cm, coefh 1, c0 20 m/s,
// artificial viscosity with beta_h 0.1 (so both Monaghan terms are exercised).
#pragma once
#include "sph/sph.hpp"

namespace sabo::test {

inline SphParams water_params() {
    SphParams p;
    p.dp = 0.01;
    p.h = std::sqrt(3.0) * p.dp;
    p.c0 = 20;
    p.B = p.c0 * p.c0 * p.rho0 / p.gamma;
    p.mass = p.rho0 * 1e-6;
    p.beta_h = 0.1;
    return p;
}

} // namespace sabo::test
