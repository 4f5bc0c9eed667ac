// Node specifications: a named piece of step work with its declared data access.
// The engine derives the step DAG from these declarations; nobody wires edges by hand.
#pragma once
#include "data/particle_store.hpp"
#include "graph/shared.hpp"

#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace sabo {

/// Half-steps of the symplectic scheme. A node runs in one or both.
enum class Phase : std::uint8_t { predictor = 1, corrector = 2 };
using PhaseMask = std::uint8_t;
constexpr PhaseMask kBothPhases = 3;
constexpr PhaseMask phase_bit(Phase p) {
    return static_cast<PhaseMask>(p);
}
inline const char* phase_name(Phase p) {
    return p == Phase::predictor ? "predictor" : "corrector";
}

/// Read: needs the latest value. Write: replaces it. Accumulate: adds a contribution into a
/// private buffer; the engine sums all contributions in registration order.
enum class AccessMode : std::uint8_t { read, write, accumulate };
inline const char* access_name(AccessMode m) {
    return m == AccessMode::read ? "reads" : m == AccessMode::write ? "writes" : "accumulates";
}

/// A resource is "field:<name>", "global:<name>" or "struct:<name>".
struct Access {
    std::string resource;
    AccessMode mode;
};

/// Stages give the sequential meaning of a step; the DAG keeps only the order that data needs.
namespace stage {
constexpr int kNeighbors = 0;
constexpr int kEos = 10;
constexpr int kRates = 20; ///< strain rate, viscosity, other per-particle prerequisites
constexpr int kForces = 30;
constexpr int kSums = 40; ///< per-body sums
constexpr int kIntegrate = 50;
constexpr int kPost = 60;   ///< clamps, exclusion checks
constexpr int kReduce = 70; ///< CFL and other reductions
} // namespace stage

struct StepInfo {
    Phase phase = Phase::predictor;
    double time = 0; ///< time at the start of the step
    double dt = 0;   ///< the step's dt
    std::int64_t step = 0;
};

class NodeContext;
class PairPass;
using NodeBody = std::function<void(NodeContext&)>;
/// A pair node's pass on the node's context (neighbor/pair_pass.hpp).
using PairFactory = std::function<std::unique_ptr<PairPass>(NodeContext&)>;

struct NodeSpec {
    std::string name;   ///< module.verb
    std::string module; ///< owning module
    int stage = 0;
    PhaseMask phases = kBothPhases;
    std::vector<Access> access;
    NodeBody body;
    /// A pair node: its pass over the cell list instead of a body. The engine runs it alone, or
    /// fused with other pair nodes of the same cut-off into one candidate search (graph/fuse.hpp),
    /// with the same results to the bit. pair_radius2 is the pass's radius2().
    PairFactory pair;
    float pair_radius2 = 0;

    NodeSpec& reads(const std::string& r) { return add(r, AccessMode::read); }
    NodeSpec& writes(const std::string& r) { return add(r, AccessMode::write); }
    NodeSpec& accumulates(const std::string& r) { return add(r, AccessMode::accumulate); }
    NodeSpec& pair_pass(float radius2, PairFactory f) {
        pair_radius2 = radius2;
        pair = std::move(f);
        return *this;
    }
    NodeSpec& add(const std::string& r, AccessMode m) {
        access.push_back({r, m});
        return *this;
    }
};

inline std::string field_res(const std::string& n) {
    return "field:" + n;
}
inline std::string global_res(const std::string& n) {
    return "global:" + n;
}
inline std::string struct_res(const std::string& n) {
    return "struct:" + n;
}

/// What a node body sees: the phase and step, and typed access to the fields, globals and shared
/// structures it declared. Accumulated fields resolve to the node's own (zeroed) buffer. The
/// checked build (SABO_CHECKED) throws, naming the node and the resource, on an access the node
/// did not declare; a read is allowed of anything read or written. There is no way to the whole
/// store from here: what a body touches is what it declared.
class NodeContext {
public:
    const StepInfo& step() const { return *step_; }
    Phase phase() const { return step_->phase; }
    /// Particle count (the length of every field's span).
    std::size_t size() const { return store_->size(); }
    /// ParticleStore::generation(): changes when particle indices change (the re-sort).
    std::uint64_t generation() const { return store_->generation(); }
    const std::string& name() const { return name_; }

    template <class T> std::span<const T> read(FieldId f) const {
        check(f, AccessMode::read);
        return std::as_const(store_->field(f)).template view<T>();
    }
    template <class T> std::span<T> write(FieldId f) {
        check(f, AccessMode::write);
        return store_->field(f).template view<T>();
    }
    template <class T> std::span<T> accum(FieldId f) {
        for (auto& entry : accum_)
            if (entry.first == f)
                return entry.second->template view<T>();
        throw Error("node '" + name_ + "' accumulates into field '" + store_->field(f).name() +
                    "' without declaring it");
    }
    template <class T> const T& read(const Shared<T>& h) const {
        check(h.resource_, AccessMode::read);
        return *h.object_;
    }
    template <class T> T& write(const Shared<T>& h) {
        check(h.resource_, AccessMode::write);
        return *h.object_;
    }

    /// The context of one member of a fused pair node (graph/fuse.hpp): the node's buffers,
    /// with only the member's own declarations, so that the checked build holds each member to
    /// its own (other builds, which check nothing, need not make one).
    NodeContext narrowed(const std::string& name, const std::vector<Access>& access) const {
        NodeContext n = *this;
        n.name_ = name;
        n.declared_.clear();
        n.resources_.clear();
        for (const auto& a : access)
            n.declare(a);
        return n;
    }

private:
    friend class PhaseProgram;
    void declare(const Access& a) {
        if (a.resource.rfind("field:", 0) != 0)
            resources_.push_back(a);
        else if (a.mode != AccessMode::accumulate) // those resolve to buffers (accum_)
            declared_.push_back({store_->id(a.resource.substr(6)), a.mode});
    }
    void check(FieldId f, AccessMode m) const {
        if constexpr (checked::kEnabled) {
            for (auto [id, mode] : declared_)
                if (id == f && allows(mode, m))
                    return;
            throw Error("node '" + name_ + "' " + access_name(m) + " field '" +
                        store_->field(f).name() + "' without declaring it");
        } else {
            (void)f;
            (void)m;
        }
    }
    void check(const std::string& resource, AccessMode m) const {
        if constexpr (checked::kEnabled) {
            for (const auto& a : resources_)
                if (a.resource == resource && allows(a.mode, m))
                    return;
            throw Error("node '" + name_ + "' " + access_name(m) + " '" + resource +
                        "' without declaring it");
        } else {
            (void)resource;
            (void)m;
        }
    }
    static bool allows(AccessMode declared, AccessMode m) {
        return declared == m || (m == AccessMode::read && declared == AccessMode::write);
    }
    const StepInfo* step_ = nullptr;
    ParticleStore* store_ = nullptr;
    std::string name_;
    std::vector<std::pair<FieldId, AccessMode>> declared_;
    std::vector<Access> resources_; ///< "struct:" and "global:" declarations
    std::vector<std::pair<FieldId, Field*>> accum_;
};

} // namespace sabo
