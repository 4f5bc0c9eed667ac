// The DEM sub-cycle of the blocks ([blocks] subcycle = true, PHYSICS.md §6 [choice]): inside each
// fluid half-step, blocks.integrate moves the bodies in sub-steps of their own contact and bond
// time limits, the fluid's wrench on them held fixed, with the contacts (contact_forces.hpp) and
// the other wrench sources (the bonds) evaluated at each sub-step's body state.
#pragma once
#include "blocks/block_system.hpp"
#include "blocks/body_motion.hpp"
#include "blocks/contact_table.hpp"

#include <cstdint>
#include <span>
#include <vector>

namespace sabo::blocks {

/// With the DEM sub-cycle, the largest travel of a block point in one step (in dp; the travel
/// limit of the step).
inline constexpr double kTravel = 0.2;
/// The candidates are the pairs within kReach = sqrt(3) dp at their search. blocks.contacts
/// searches again before a half-step once a block point has travelled more than [blocks]
/// search_travel dp from where they were found (or the store was re-sorted): with at most
/// kTravel dp more in the step, two points have closed in by at most 2 (search_travel +
/// kTravel) dp, so every pair within kReach - 2 (search_travel + kTravel) dp stays a candidate
/// through the step: 1.29 dp with the default 0.02, against 1.33 dp when the candidates were
/// searched before every half-step (search_travel = 0). A pair of lattice particles can touch
/// up to sqrt(3) dp apart (an overlap across a face's corner, of a small shared-face weight),
/// so the default stays small; at most kSearchTravelMax keeps every pair within
/// (1 + kApproach) dp. 0: a search before every half-step.
inline constexpr double kReach = 1.7320508075688772;
inline constexpr double kSearchTravel = 0.02;
inline constexpr double kSearchTravelMax = 0.5 * (kReach - 1 - kApproach) - kTravel;
static_assert(kSearchTravel <= kSearchTravelMax);
/// A touching pair (within dp) is covered while neither point travelled more than half of
/// (kReach - 1) dp since the search: past it the sub-cycle stops with an error.
inline constexpr double kCovered = 0.5 * (kReach - 1);

/// Whether blocks.contacts must search the candidates before this half-step: none found yet,
/// the store re-sorted since (generation), or a block point more than `travel` (m) from where
/// they were found (a travel of 0: always).
bool search_due(const ContactTables& ct, std::uint64_t generation, const std::vector<Body>& bodies,
                std::span<const Index> index, std::span<const Vec3d> offset, double travel);
/// The largest distance of a block point from where the candidates were found (m).
double travel_since_search(const ContactTables& ct, const std::vector<Body>& bodies,
                           std::span<const Index> index, std::span<const Vec3d> offset);
/// After a search: the points where the candidates were found.
void found(ContactTables& ct, std::uint64_t generation, const std::vector<Body>& bodies,
           std::span<const Index> index, std::span<const Vec3d> offset);

class DemSubcycle {
public:
    /// What a sub-cycle works on, as blocks.integrate opened it.
    struct Tables {
        std::vector<Body>& bodies;       ///< struct:blocks.bodies
        std::vector<BodyWrench>& wrench; ///< struct:blocks.wrench (its fluid part is read)
        ContactTables& ct;               ///< struct:blocks.contacts
        std::span<const Index> index;    ///< struct:blocks.slots
        std::span<const Vec3d> offset;   ///< block particles' body-frame offsets
        std::span<const Vec3d> pos;      ///< wall particles' positions
        std::span<const Vec3f> normal;   ///< wall particles' normals
        std::span<const std::int32_t> bid;
        std::span<const ParticleId> id;
    };

    /// After the bodies are set up: every wrench source must have the sub-step hooks.
    void initialize(const BlockSystem& sys, std::uint32_t nslots);

    /// The sub-cycle of a half-step: from the step's start state n, m sub-steps of
    /// tau = dt / (2m) to n+1/2 (predictor) or 2m sub-steps to n+1 (corrector), each a
    /// predictor and a corrector of the bodies with contacts and the other force sources
    /// evaluated at the sub-step's state and this half-step's fluid wrench held fixed. m comes
    /// from the smallest contact or source limit of the previous step. Contact springs and the
    /// sources' states chain through the sub-steps; only the corrector's are kept.
    /// c: blocks.integrate's context (the sources' hooks reach their state through it).
    void run(NodeContext& c, const BlockSystem& sys, BodyIntegrator& motion, const Tables& t,
             double cfl, bool pred, double dt);

    /// Sub-steps run so far (predictors' and correctors').
    std::uint64_t substeps_run() const { return substeps_run_; }

    /// What the sub-cycle carries between half-steps (checkpoints).
    void save(StateWriter& w, const ContactTables& ct) const;
    void load(const StateReader& r, const ContactTables& ct);

private:
    template <class IO, class Self> static void carried(IO io, Self& m) {
        io("step0", m.step0_);
        io("sub_arm", m.sub_arm_);
        io("wall_mean", m.wall_mean_);
        io("travel", m.travel_);
        io("dem_dt", m.dem_dt_);
        io("next_dem_dt", m.next_dem_dt_);
        io("sub_steps", m.sub_steps_);
        io("substeps_run", m.substeps_run_);
    }
    /// Contact geometry and relative velocity of every candidate at the bodies' current state
    /// (sub_arm_ per slot updated first).
    void refresh_candidates(const Tables& t, double dp);
    /// The wrench of a sub-step: the frozen fluid wrench, the contacts (at sub_arm_) and the
    /// sources, in slot and registration order. share: this sub-step's share of the half-step,
    /// weighting its wall contact force into the half-step's mean (F_wall, for forces.csv).
    void wrench(const Tables& t, double share, const std::vector<const SourceWrench*>& sources);

    struct State0 {
        Vec3d R, V, L;
        Quatd q;
    };
    double dem_dt_ = 0, next_dem_dt_ = 0; ///< sub-step limit (s); 0: not yet set
    long sub_steps_ = 1;                  ///< of the predictor; the corrector takes twice
    std::vector<State0> step0_;
    std::vector<Vec3d> sub_arm_;   ///< per slot, Q d_k at the sub-step's state
    std::vector<Vec3d> wall_mean_; ///< per body, the corrector's mean wall contact force
    std::vector<double> travel_;   ///< per slot, its largest distance from ct.found_at
    std::vector<Eigen::Matrix3d> rot_; ///< per body, the rotation of the sub-step's state
    std::uint64_t substeps_run_ = 0;
    std::vector<Spring> saved_springs_; ///< the springs at the half-step's start
    std::vector<int> saved_nsprings_;
};

} // namespace sabo::blocks
