// The Module interface: how physics enters the engine. A module reads its case keys, declares
// fields and nodes (with their data access), creates particles, sets initial values, writes its
// series at output times and adds its metrics to run.json. The engine never names a module.
#pragma once
#include "graph/node.hpp"
#include "io/checkpoint.hpp"
#include "io/config.hpp"

#include <deque>
#include <limits>
#include <memory>
#include <set>

namespace sabo {

class Simulation;

/// Collects field and node declarations; the engine derives the step DAG from them.
class Declarations {
public:
    explicit Declarations(ParticleStore& store) : store_(store) {}

    /// Declares (or joins) a field owned by the current module.
    FieldId field(const std::string& name, const FieldSpec& spec) {
        FieldId f = store_.declare(name, spec, module_);
        if (store_.field(f).spec().state)
            external_.insert(field_res(name));
        return f;
    }
    /// Adds the node "<module>.<verb>". The reference stays valid through later calls (a
    /// module may add declarations to a node after declaring others); a name declared twice is
    /// an error.
    NodeSpec& node(const std::string& verb, int stage, PhaseMask phases = kBothPhases) {
        NodeSpec s;
        s.name = module_ + "." + verb;
        for (const auto& n : nodes_)
            if (n.name == s.name)
                throw Error("module '" + module_ + "' declares the node '" + s.name + "' twice");
        s.module = module_;
        s.stage = stage;
        s.phases = phases;
        nodes_.push_back(std::move(s));
        return nodes_.back();
    }
    /// A resource set outside the step graph (e.g. a global the module fills at start-up).
    void provides(const std::string& resource) { external_.insert(resource); }

    void set_module(std::string m) { module_ = std::move(m); }
    const std::deque<NodeSpec>& nodes() const { return nodes_; }
    const std::set<std::string>& external() const { return external_; }
    ParticleStore& store() { return store_; }

private:
    ParticleStore& store_;
    std::string module_;
    std::deque<NodeSpec> nodes_; // a deque: node() hands out references that must outlive the next
    std::set<std::string> external_;
};

/// A physics module. All hooks have empty defaults except name().
class Module {
public:
    virtual ~Module() = default;
    virtual std::string name() const = 0;
    virtual std::string description() const { return {}; }
    /// Modules this one needs in the case (e.g. bonds needs blocks). The engine orders the case's
    /// modules so that these come first (every hook runs in that order) and names a missing one.
    virtual std::vector<std::string> dependencies() const { return {}; }

    /// Reads the module's case keys (sections it owns) and publishes parameters others need.
    virtual void configure(Simulation&, Section /*root*/) {}
    /// After every module's configure() and declare(), before any particle exists (the
    /// store's particle limit is set: ParticleStore::check_room): checks the case's shapes
    /// against the domain and against what other modules share of theirs (a fill in a wall, a
    /// structure through another, a terrain with holes). Throws for what set-up cannot make
    /// sense of; logs what set-up will trim. `sabo info` shows both without making a particle
    /// of a case that fails them.
    virtual void check_geometry(Simulation&) {}
    /// Declares fields and nodes. Also called without a case by `sabo modules`.
    virtual void declare(Declarations&) {}
    /// Creates particles (fills, walls, structures).
    virtual void create_particles(Simulation&) {}
    /// After every module created its particles, before initialize(): remove particles that
    /// overlap this module's (e.g. fluid inside a wall) with Simulation::remove_particles.
    virtual void resolve_overlaps(Simulation&) {}
    /// Sets initial values once all particles exist.
    virtual void initialize(Simulation&) {}
    /// Upper bound on the first step's dt (e.g. from c0 and h).
    virtual double initial_dt(const Simulation&) const {
        return std::numeric_limits<double>::infinity();
    }
    /// Writes series (probes, CSV) at t = 0 and every case.sample_interval; called between steps
    /// on the main thread.
    virtual void sample(Simulation&) {}
    /// Adds this module's results to run.json "metrics" at the end.
    virtual void report(const Simulation&, toml::table& /*metrics*/) {}
    /// Checkpoints: saves what this module carries from one step to the next besides particle
    /// fields and globals, which the engine saves (body tables, bond states, contact springs,
    /// running maxima). Whatever a later step reads and the case does not set up again must be
    /// here, or a resumed run drifts from the uninterrupted one (tests/regression/test_restart.py).
    virtual void save_state(const Simulation&, StateWriter&) const {}
    /// Restores it in a resumed run: called after setup() (so tables sized by the case exist)
    /// and after the engine restored the fields, globals and time.
    virtual void load_state(Simulation&, const StateReader&) {}
};

/// Plugin ABI: bump when Module, Declarations, NodeSpec or ParticleStore change layout, or the
/// shared objects modules publish (BlockSystem, WallGeometry). 4: WrenchSource sub-cycle hooks.
/// 5: FieldSpec::on_demand, Field::stored(), 32-bit particle ids (ParticleId), save_state and
/// load_state. 6: check_geometry, Section::number/integer take a Range, WallGeometry::walls,
/// Structure::mesh and line, ParticleStore::check_room. 7: NodeContext without store() and with
/// read / write of Shared handles, Simulation::global / add_dt_limit / cell_list as handles,
/// Declarations' nodes in a deque, SABO_CHECKED's checks.
constexpr int kPluginAbi = 7;

} // namespace sabo
