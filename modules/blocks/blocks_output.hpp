// What the blocks module writes (blocks.cpp calls these between steps): blocks.csv (each body's
// state per sample), forces.csv (the fluid's force per block, per structure and in all, and with
// [blocks] wall_force the walls' force and impulse) and its part of run.json's metrics.
#pragma once
#include "blocks/block_system.hpp"
#include "blocks/structure_metrics.hpp"
#include "io/output.hpp"

#include <toml++/toml.h>

#include <cstdint>
#include <optional>

namespace sabo {
class Simulation;
}

namespace sabo::blocks {

/// The walls' force on fluid and blocks, with [blocks] wall_force.
struct WallForce {
    Vec3d latest = Vec3d::Zero();  ///< in the latest half-step (N)
    Vec3d impulse = Vec3d::Zero(); ///< since t = 0 (N s)
};

class BlocksOutput {
public:
    /// One row per body of blocks.csv and the rows of forces.csv at the simulation's time
    /// (opened at the first sample; a resumed run appends).
    void sample(Simulation& sim, const BlockSystem& sys, const std::optional<WallForce>& walls);

private:
    CsvWriter blocks_csv_, forces_csv_;
};

/// What the DEM sub-cycle counts: sub-steps run (predictors' and correctors'), and searches
/// of the contact candidates.
struct DemCounts {
    std::uint64_t substeps = 0, searches = 0;
};

/// run.json: per block its maxima and final position, the most moved block, the peak fluid
/// force, the sub-cycle's counts (with it) and the structures' metrics.
void report(const Simulation& sim, const BlockSystem& sys, const StructureMetrics& metrics,
            double peak_fluid_force, std::optional<DemCounts> dem, toml::table& m);

} // namespace sabo::blocks
