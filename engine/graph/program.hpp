// A phase's DAG bound to the particle store: node bodies, accumulation buffers, sum nodes, error
// capture. Two executors run it: StepGraph (a oneTBB flow graph, overlapping independent nodes)
// and StagedExecutor (one node at a time, in sequential order). Both give identical results.
#pragma once
#include "graph/dag.hpp"

#include <tbb/flow_graph.h>

#include <atomic>
#include <exception>
#include <memory>
#include <mutex>

namespace sabo {

/// Sees every node run (profiling, tracing). Called from worker threads: implementations keep
/// per-node slots (one node never runs twice at once) and thread-local event lists.
class NodeObserver {
public:
    virtual ~NodeObserver() = default;
    /// Returns the slot for a node name; called at build time only.
    virtual int slot(const std::string& name) = 0;
    virtual void record(int slot, std::int64_t t0_ns, std::int64_t t1_ns, int thread) = 0;
};

class PhaseProgram {
public:
    PhaseProgram(Dag dag, const std::vector<NodeSpec>& specs, ParticleStore& store,
                 NodeObserver* observer);
    const Dag& dag() const { return dag_; }
    std::size_t size() const { return dag_.nodes.size(); }

    /// Runs node k (body or sum). Exceptions are captured; after one, later nodes are skipped.
    void run_node(int k, const StepInfo& step) noexcept;
    /// Clears the captured error before a run.
    void begin();
    /// Rethrows a captured error as sabo::Error naming the node.
    void finish();

private:
    struct Bound {
        const NodeSpec* spec = nullptr;
        NodeContext ctx;
        std::vector<Field*> zero; // buffers zeroed before the body
        // sum node
        Field* target = nullptr;
        std::vector<Field*> terms;
        void (*sum)(std::byte*, const std::vector<std::byte*>&, std::size_t) = nullptr; // by type
        int slot = -1;
    };
    void run_sum(Bound& b);
    void execute(int k, const StepInfo& step);

    Dag dag_;
    ParticleStore& store_;
    NodeObserver* observer_;
    std::vector<Bound> bound_;
    std::vector<std::unique_ptr<Field>> buffers_;
    std::atomic<bool> failed_{false};
    std::mutex error_mutex_;
    std::exception_ptr error_;
    std::string error_node_;
};

/// Runs a program node by node in sequential order.
class StagedExecutor {
public:
    explicit StagedExecutor(PhaseProgram& p) : p_(p) {}
    void run(const StepInfo& step);

private:
    PhaseProgram& p_;
};

/// The program as a oneTBB flow graph of continue_nodes, built once, fired per half-step with
/// try_put + wait_for_all. Construct it inside the run's task_arena.
class StepGraph {
public:
    explicit StepGraph(PhaseProgram& p);
    void run(const StepInfo& step);

private:
    PhaseProgram& p_;
    const StepInfo* step_ = nullptr;
    tbb::flow::graph graph_;
    tbb::flow::broadcast_node<tbb::flow::continue_msg> start_;
    std::vector<std::unique_ptr<tbb::flow::continue_node<tbb::flow::continue_msg>>> nodes_;
};

/// Monotonic clock in nanoseconds, shared by profiling and tracing.
std::int64_t now_ns();

} // namespace sabo
