// The SPH fields that several modules read or write (sph owns them; boundary, hbp, symplectic
// and cfl join them). One definition of each spec, so the declarations cannot drift apart;
// Declarations::field joins a field another module already declared.
#pragma once
#include "module/module.hpp"

namespace sabo::sph_fields {

inline FieldId velocity(Declarations& d) {
    return d.field("velocity", {.type = FieldType::vec3f, .state = true, .output = true});
}
inline FieldId rho(Declarations& d) {
    return d.field(
        "rho", {.type = FieldType::f32, .state = true, .output = true, .output_name = "density"});
}
inline FieldId pressure(Declarations& d) {
    return d.field("pressure", {.type = FieldType::f32, .state = true, .output = true});
}
/// Rates: scratch, rewritten every half-step, so not permuted on re-sorting.
inline FieldId accel(Declarations& d) {
    return d.field("accel", {.type = FieldType::vec3f, .sortable = false});
}
inline FieldId drho(Declarations& d) {
    return d.field("drho", {.type = FieldType::f32, .sortable = false});
}
inline FieldId cv(Declarations& d) {
    return d.field("cv", {.type = FieldType::f32, .sortable = false});
}

} // namespace sabo::sph_fields
