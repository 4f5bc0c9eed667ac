// What the blocks module shares with modules that act on blocks (the bonds module, a user's
// plugin): the structures, the body table and the contact laws, plus a way to add forces and
// torques to the bodies. It is the object sim.shared<BlockSystem>("blocks").
//
// Access from nodes goes through the graph like any data: the body table is the resource
// struct:blocks.bodies (written by blocks.integrate, read by anything that needs the block
// state), and a wrench source is a resource its owner's node writes and blocks.sum reads.
#pragma once
#include "blocks/contact.hpp"
#include "blocks/rigid.hpp"
#include "graph/node.hpp"
#include "io/mesh.hpp"

#include <array>
#include <functional>
#include <numbers>
#include <string>
#include <vector>

namespace sabo {

/// A [[structure]] entry: a box, or the inside of a closed mesh (lo, hi its bounds), optionally
/// split into nx x ny x nz blocks by a grid over the box.
struct Structure {
    std::string name;
    std::string line; ///< "case.toml:40": where the case declares it, for messages
    Vec3d lo, hi;
    std::shared_ptr<const TriMesh> mesh; ///< null for a box
    std::array<long, 3> split{1, 1, 1};
    double density = 2400, E = 1e9, nu = 0.3;
    double restitution = 0.5, floor_restitution = 0.5;
    double friction = 0.5, floor_friction = 0.5;
    Vec3d velocity = Vec3d::Zero(), angular_velocity = Vec3d::Zero();
    bool cut_by_walls = false;      ///< particles within dp of walls removed at set-up
    Vec3d flow = Vec3d::UnitX();    ///< unit direction of the flow it stands in (its upstream side)
    int first_body = 0, bodies = 0; ///< its blocks are bodies [first_body, first_body + bodies)
};

/// One rigid block: the body table row, in double precision.
/// Checkpoints write the table's bytes: what would be padding is named and zero (`unused*`), so
/// that a run's checkpoints are the same bytes every time (static_assert below).
struct Body {
    int structure = 0;
    std::int32_t unused0 = 0;
    std::array<long, 3> cell{0, 0, 0}; ///< position in its structure's split grid
    std::uint32_t slot_begin = 0, slot_end = 0;
    double face = 1;   ///< particles on the block's largest face
    double radius = 0; ///< largest distance of its particles from its centre
    double mass = 0;
    Vec3d moments = Vec3d::Ones(); ///< principal moments of inertia (body frame)
    double unused1 = 0;            ///< up to the quaternions' alignment
    Quatd q = Quatd::Identity(), q_n = Quatd::Identity(), q_init = Quatd::Identity();
    Vec3d R = Vec3d::Zero(), R_n = Vec3d::Zero(), R0 = Vec3d::Zero();
    Vec3d V = Vec3d::Zero(), V_n = Vec3d::Zero();
    Vec3d L = Vec3d::Zero(), L_n = Vec3d::Zero();
    Vec3d omega = Vec3d::Zero();
    Vec3d A = Vec3d::Zero(); ///< acceleration of the latest corrector
    // Maxima over the run.
    double max_disp = 0, max_speed = 0, max_acc = 0, max_rot = 0;
    double unused2[5] = {0, 0, 0, 0, 0}; ///< up to a whole multiple of the quaternions' alignment

    /// World position of a body-frame offset d (x = R + Q d) and the velocity of that point.
    Vec3d point(const Vec3d& d) const { return R + q * d; }
    Vec3d point_velocity(const Vec3d& x) const { return V + omega.cross(x - R); }
    /// Body-frame offset of a world point.
    Vec3d offset(const Vec3d& x) const { return q.conjugate() * (x - R); }
    /// Rotation since t = 0 (the block's lattice axes are the world axes turned by it).
    Quatd turn() const { return (q * q_init.conjugate()).normalized(); }
    double rotation_deg() const {
        const double w = std::min(1.0, std::abs(turn().w()));
        return 2 * std::acos(w) * 180 / std::numbers::pi;
    }
};
static_assert(sizeof(Body) == 2 * sizeof(std::int32_t) + sizeof(std::array<long, 3>) +
                                  2 * sizeof(std::uint32_t) + 4 * sizeof(double) +
                                  3 * sizeof(Quatd) + 10 * sizeof(Vec3d) + 9 * sizeof(double),
              "Body has implicit padding: name it (unused*) so checkpoints are reproducible");

/// The wrench on one body in the latest half-step (without gravity and loads) and its parts:
/// a table of its own (struct:blocks.wrench, written by blocks.sum and, with the sub-cycle, by
/// blocks.integrate), apart from the body table (struct:blocks.bodies) that other nodes read
/// meanwhile.
struct BodyWrench {
    Vec3d F = Vec3d::Zero(), T = Vec3d::Zero();             ///< all of it
    Vec3d F_fluid = Vec3d::Zero(), T_fluid = Vec3d::Zero(); ///< the fluid's part
    Vec3d F_wall = Vec3d::Zero(); ///< the walls' contact force (the sub-cycle's mean)
};
static_assert(sizeof(BodyWrench) == 5 * sizeof(Vec3d), "BodyWrench has implicit padding");

/// Forces and torques (about each body's centre R) that another module adds to every body in
/// each half-step. Register in configure(); the module's node declares writes(resource) and
/// fills force and torque (one entry per body); blocks.sum reads the resource and adds them.
///
/// With the DEM sub-cycle ([blocks] subcycle = true) the bodies move in sub-steps inside
/// blocks.integrate, and a source is evaluated there at each sub-step's body state through the
/// hooks below (its node then does nothing). Each sub-step is a predictor and a corrector:
/// substep(false, t) gives the predictor's wrench from the source's working state (a trial),
/// substep(true, t) the corrector's and advances the working state to the sub-step's end t.
/// begin() sets the working state to the committed one (start of each half-step's sub-cycle);
/// end(true) commits the working state (after the step's corrector), end(false) drops it.
/// substep returns the source's time-step limit on a sub-step, divided by the CFL factor as a
/// dt limit is; initial_limit() the same before the first step.
/// A source's force and torque on each body.
struct SourceWrench {
    std::vector<Vec3d> force, torque;
};
struct WrenchSource {
    /// The wrench, under the resource blocks.sum declares it reads (and blocks.integrate, with
    /// the sub-cycle, that it writes).
    Shared<const SourceWrench> wrench;
    /// The sub-cycle's hooks run in blocks.integrate and reach what they touch through its
    /// context (blocks.integrate declares wrench and state written).
    std::function<void(NodeContext&)> begin;
    std::function<double(NodeContext&, bool corrector, double t_end)> substep;
    std::function<void(NodeContext&, bool keep)> end;
    std::function<double()> initial_limit;
    /// The resource of the state the hooks change (blocks.integrate declares it written).
    std::string state;
};

struct BlockSystem {
    double dp = 0;
    std::vector<Structure> structures;
    /// Filled in blocks' create_particles() (slots) and initialize() (mass, frame, state).
    std::vector<Body> bodies;
    std::vector<BodyWrench> wrench; ///< per body, beside bodies
    /// Contact laws between structures s and t (laws[s * n + t]) and of structure s against walls.
    std::vector<ContactLaw> laws, wall_laws;
    std::vector<WrenchSource> wrench_sources;
    /// The DEM sub-cycle is on ([blocks] subcycle; set in blocks' configure()).
    bool subcycle = false;
    /// Per structure, a factor on the contact force between two of its blocks (empty: 1; the
    /// bonds module's mode "literal" sets 1 - alpha for its structures). Set in configure().
    std::vector<double> same_structure_contact_scale;

    const ContactLaw& law(int s, int t) const {
        return laws[std::size_t(s) * structures.size() + std::size_t(t)];
    }
    /// Index of the structure of this name, -1 if none.
    int find(const std::string& name) const {
        for (std::size_t s = 0; s < structures.size(); ++s)
            if (structures[s].name == name)
                return static_cast<int>(s);
        return -1;
    }
};

} // namespace sabo
