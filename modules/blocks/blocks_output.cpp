#include "blocks/blocks_output.hpp"
#include "blocks/contact_table.hpp"

#include "runtime/simulation.hpp"

namespace sabo::blocks {

void BlocksOutput::sample(Simulation& sim, const BlockSystem& sys,
                          const std::optional<WallForce>& walls) {
    if (sys.bodies.empty() || !sim.writes_output())
        return;
    if (!blocks_csv_.is_open()) {
        blocks_csv_ = CsvWriter(
            sim.out_dir() / "blocks.csv",
            {"time_s",         "block",     "x_m",      "y_m",      "z_m",      "vx_m_s",
             "vy_m_s",         "vz_m_s",    "ax_m_s2",  "ay_m_s2",  "az_m_s2",  "rotation_deg",
             "displacement_m", "mass_kg",   "wx_rad_s", "wy_rad_s", "wz_rad_s", "Lx_kg_m2_s",
             "Ly_kg_m2_s",     "Lz_kg_m2_s"},
            17, sim.resumed_at());
        std::vector<std::string> cols{"time_s", "target", "fx_N", "fy_N", "fz_N"};
        if (walls)
            for (const char* c : {"jx_N_s", "jy_N_s", "jz_N_s"})
                cols.push_back(c);
        forces_csv_ = CsvWriter(sim.out_dir() / "forces.csv", cols, 17, sim.resumed_at());
    }
    const double t = sim.time();
    for (std::size_t i = 0; i < sys.bodies.size(); ++i) {
        const auto& b = sys.bodies[i];
        blocks_csv_.row({t,
                         double(i),
                         b.R[0],
                         b.R[1],
                         b.R[2],
                         b.V[0],
                         b.V[1],
                         b.V[2],
                         b.A[0],
                         b.A[1],
                         b.A[2],
                         b.rotation_deg(),
                         (b.R - b.R0).norm(),
                         b.mass,
                         b.omega[0],
                         b.omega[1],
                         b.omega[2],
                         b.L[0],
                         b.L[1],
                         b.L[2]});
    }
    // forces.csv: target = block id, -1 - s for structure s's total, -1000 for all blocks,
    // -2000 for the walls (with wall_force; its jx.. columns are the impulse the walls gave
    // fluid and blocks since t = 0).
    const std::size_t extra = walls ? 3 : 0;
    auto row = [&](double target, const Vec3d& f, const Vec3d& j) {
        std::vector<double> r{t, target, f[0], f[1], f[2]};
        for (std::size_t k = 0; k < extra; ++k)
            r.push_back(j[k]);
        forces_csv_.row(r);
    };
    Vec3d total = Vec3d::Zero();
    std::vector<Vec3d> per(sys.structures.size(), Vec3d::Zero());
    for (std::size_t i = 0; i < sys.bodies.size(); ++i) {
        row(double(i), sys.wrench[i].F_fluid, Vec3d::Zero());
        per[sys.bodies[i].structure] += sys.wrench[i].F_fluid;
        total += sys.wrench[i].F_fluid;
    }
    for (std::size_t s = 0; s < per.size(); ++s)
        row(-1.0 - double(s), per[s], Vec3d::Zero());
    row(-1000, total, Vec3d::Zero());
    if (walls)
        row(-2000, walls->latest, walls->impulse);
}

void report(const Simulation& sim, const BlockSystem& sys, const StructureMetrics& metrics,
            double peak_fluid_force, std::optional<DemCounts> dem, toml::table& m) {
    toml::table blocks;
    double most = -1;
    int most_id = -1;
    for (std::size_t i = 0; i < sys.bodies.size(); ++i) {
        const auto& b = sys.bodies[i];
        const auto& S = sys.structures[b.structure];
        blocks.insert(std::to_string(i),
                      toml::table{{"structure", S.name},
                                  {"cell", toml::array{b.cell[0], b.cell[1], b.cell[2]}},
                                  {"mass", b.mass},
                                  {"max_displacement", b.max_disp},
                                  {"max_velocity", b.max_speed},
                                  {"max_acceleration", b.max_acc},
                                  {"max_rotation_deg", b.max_rot},
                                  {"final_position", toml::array{b.R[0], b.R[1], b.R[2]}}});
        if (b.max_disp > most) {
            most = b.max_disp;
            most_id = static_cast<int>(i);
        }
    }
    m.insert("blocks", std::move(blocks));
    if (most_id >= 0) {
        m.insert("most_moved_block", most_id);
        m.insert("max_block_displacement", most);
    }
    m.insert("peak_impact_force", peak_fluid_force);
    if (dem) {
        m.insert("dem_substeps", std::int64_t(dem->substeps)); // predictors' and correctors'
        m.insert("contact_searches", std::int64_t(dem->searches));
    }

    const auto kind = sim.store().kinds();
    const auto pos = sim.store().positions();
    metrics.report(
        sys, sim.store().size(), [&](std::size_t i) { return kind[i] == kFluid; },
        [&](std::size_t i) { return pos[i]; }, m);
}

} // namespace sabo::blocks
