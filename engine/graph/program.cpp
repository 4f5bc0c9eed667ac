// PhaseProgram, StagedExecutor, StepGraph (see program.hpp).
#include "graph/program.hpp"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <chrono>
#include <cstring>
#include <map>

namespace sabo {

std::int64_t now_ns() {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(
               std::chrono::steady_clock::now().time_since_epoch())
        .count();
}

namespace {
FieldId field_of(const ParticleStore& store, const std::string& resource) {
    return store.id(resource.substr(6)); // strip "field:"
}
bool is_field(const std::string& r) {
    return r.rfind("field:", 0) == 0;
}

/// out[i] = terms[0][i] + terms[1][i] + ..., in the terms' order (the registration order).
template <class T>
void sum_into(std::byte* out_bytes, const std::vector<std::byte*>& term_bytes, std::size_t n) {
    T* out = reinterpret_cast<T*>(out_bytes);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 4096),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          for (std::size_t i = r.begin(); i < r.end(); ++i) {
                              T s = reinterpret_cast<const T*>(term_bytes[0])[i];
                              for (std::size_t k = 1; k < term_bytes.size(); ++k)
                                  s += reinterpret_cast<const T*>(term_bytes[k])[i];
                              out[i] = s;
                          }
                      });
}
using SumFn = void (*)(std::byte*, const std::vector<std::byte*>&, std::size_t);
/// The summation for a field type, or nullptr if the type cannot be summed.
SumFn sum_for(FieldType t) {
    switch (t) {
    case FieldType::f32:
        return sum_into<float>;
    case FieldType::f64:
        return sum_into<double>;
    case FieldType::vec3f:
        return sum_into<Vec3f>;
    case FieldType::vec3d:
        return sum_into<Vec3d>;
    default:
        return nullptr;
    }
}
} // namespace

PhaseProgram::PhaseProgram(Dag dag, const std::vector<NodeSpec>& specs, ParticleStore& store,
                           NodeObserver* observer)
    : dag_(std::move(dag)), store_(store), observer_(observer) {
    bound_.resize(dag_.nodes.size());
    // Accumulator buffers first, so sum nodes can refer to them.
    std::vector<std::map<std::string, Field*>> buffer_of(dag_.nodes.size());
    for (std::size_t k = 0; k < dag_.nodes.size(); ++k) {
        const DagNode& dn = dag_.nodes[k];
        Bound& b = bound_[k];
        b.ctx.store_ = &store_;
        b.ctx.name_ = dn.name;
        if (observer_)
            b.slot = observer_->slot(dn.name);
        if (dn.spec < 0)
            continue;
        b.spec = &specs[dn.spec];
        for (const auto& a : b.spec->access)
            b.ctx.declare(a);
        for (const auto& [res, direct] : dn.accum) {
            if (!is_field(res))
                continue;
            const FieldId f = field_of(store_, res);
            Field* buf = &store_.field(f);
            if (!direct) {
                FieldSpec s = buf->spec();
                s.sortable = false;
                buffers_.push_back(std::make_unique<Field>(res + "@" + dn.name, s, dn.name));
                buf = buffers_.back().get();
                buffer_of[k][res] = buf;
            }
            b.ctx.accum_.push_back({f, buf});
            b.zero.push_back(buf);
        }
    }
    for (std::size_t k = 0; k < dag_.nodes.size(); ++k) {
        const DagNode& dn = dag_.nodes[k];
        if (dn.spec >= 0 || !is_field(dn.sum_resource))
            continue;
        Bound& b = bound_[k];
        b.target = &store_.field(field_of(store_, dn.sum_resource));
        b.sum = sum_for(b.target->spec().type);
        if (!b.sum)
            throw Error("field '" + b.target->name() + "' is accumulated by several nodes but is " +
                        field_type_name(b.target->spec().type) +
                        ": only float fields can be summed");
        for (int t : dn.sum_terms)
            b.terms.push_back(buffer_of[t].at(dn.sum_resource));
    }
}

void PhaseProgram::begin() {
    failed_.store(false);
    error_ = nullptr;
    error_node_.clear();
}

void PhaseProgram::finish() {
    if (!error_)
        return;
    std::exception_ptr e = error_;
    const std::string node = error_node_;
    begin();
    try {
        std::rethrow_exception(e);
    } catch (const ParticleError& ex) {
        throw ParticleError("node '" + node + "': " + ex.what(), ex.id());
    } catch (const std::exception& ex) {
        // A context's own refusal already names the node (or the fused node's member).
        const std::string what = ex.what();
        if (what.rfind("node '" + node + "' ", 0) == 0)
            throw Error(what);
        throw Error("node '" + node + "': " + what);
    } catch (...) {
        throw Error("node '" + node + "': unknown exception");
    }
}

void PhaseProgram::run_sum(Bound& b) {
    std::vector<std::byte*> terms;
    for (Field* t : b.terms) {
        t->resize(store_.size());
        terms.push_back(t->bytes());
    }
    b.sum(b.target->bytes(), terms, store_.size());
}

void PhaseProgram::execute(int k, const StepInfo& step) {
    Bound& b = bound_[k];
    if (!b.spec) {
        if (b.target)
            run_sum(b);
        return;
    }
    for (Field* z : b.zero) {
        z->resize(store_.size());
        std::byte* p = z->bytes();
        const std::size_t bytes = z->size() * z->element_size();
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, bytes, 1 << 16),
                          [&](const tbb::blocked_range<std::size_t>& r) {
                              std::memset(p + r.begin(), 0, r.size());
                          });
    }
    b.ctx.step_ = &step;
    if (b.spec->body)
        b.spec->body(b.ctx);
}

void PhaseProgram::run_node(int k, const StepInfo& step) noexcept {
    if (failed_.load(std::memory_order_relaxed))
        return;
    const std::int64_t t0 = observer_ ? now_ns() : 0;
    try {
        execute(k, step);
    } catch (...) {
        std::lock_guard lock(error_mutex_);
        if (!error_) {
            error_ = std::current_exception();
            error_node_ = dag_.nodes[k].name;
        }
        failed_.store(true);
    }
    if (observer_)
        observer_->record(bound_[k].slot, t0, now_ns(),
                          tbb::this_task_arena::current_thread_index());
}

void StagedExecutor::run(const StepInfo& step) {
    p_.begin();
    for (std::size_t k = 0; k < p_.size(); ++k)
        p_.run_node(static_cast<int>(k), step);
    p_.finish();
}

StepGraph::StepGraph(PhaseProgram& p) : p_(p), start_(graph_) {
    using tbb::flow::continue_msg;
    const Dag& dag = p_.dag();
    for (std::size_t k = 0; k < dag.nodes.size(); ++k) {
        const int idx = static_cast<int>(k);
        nodes_.push_back(std::make_unique<tbb::flow::continue_node<continue_msg>>(
            graph_, [this, idx](const continue_msg&) { p_.run_node(idx, *step_); }));
    }
    for (std::size_t k = 0; k < dag.nodes.size(); ++k)
        if (dag.preds[k].empty())
            tbb::flow::make_edge(start_, *nodes_[k]);
    for (const auto& e : dag.edges)
        tbb::flow::make_edge(*nodes_[e.from], *nodes_[e.to]);
}

void StepGraph::run(const StepInfo& step) {
    step_ = &step;
    p_.begin();
    start_.try_put(tbb::flow::continue_msg());
    graph_.wait_for_all();
    p_.finish();
}

} // namespace sabo
