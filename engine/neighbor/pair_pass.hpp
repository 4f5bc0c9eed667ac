// Pair passes that share one candidate search. Two SPH pair nodes of different modules that
// could run side by side (sph.forces and hbp.strain_rate: the same particles, the same radius)
// each test every candidate of 27 cells; on a debris step that test is most of both nodes. A
// node that declares its pass (NodeSpec::pair) instead of only a body can be fused by the engine
// with others into one node (engine/graph/fuse.hpp) whose traversal hands each pass exactly the
// neighbour batches gather_batched would hand it alone: the same pieces, in the same order, with
// the same padding, so every result is the same to the bit, fused or not.
//
// A pass is a gather_batched kernel (neighbor/pair_loop.hpp) behind a virtual interface with its
// accumulator in caller-provided storage; make_pass wraps a kernel and what follows the loop.
#pragma once
#include "neighbor/pair_loop.hpp"

#include <cstddef>
#include <memory>
#include <new>
#include <span>
#include <utility>

namespace sabo {

class PairPass {
public:
    /// Room for one pass's accumulator in the fused traversal (per particle, on the stack).
    static constexpr std::size_t kAccBytes = 1024;
    static constexpr int kMaxFused = 4;

    virtual ~PairPass() = default;
    /// The cut-off (r2 < radius2, in float), as the kernel's radius2().
    virtual float radius2() const = 0;
    /// -1: particle i is not active; 1: it sees only fluid neighbours; 0: it sees all.
    virtual int query(Index i) const = 0;
    /// Begin and end of particle i with no neighbours (a wall with no fluid near), in one call.
    virtual void idle(Index i) const = 0;
    /// Constructs the accumulator in acc (kAccBytes, 64-byte aligned) and begins particle i.
    virtual void begin(Index i, void* acc) const = 0;
    virtual void batch(Index i, void* acc, const NeighborBatch::Part& part, int which) const = 0;
    /// Ends particle i and destroys the accumulator.
    virtual void end(Index i, void* acc) const = 0;
    /// The pass alone: gather_batched over the kernel, inlined as a node body runs it.
    virtual void run_alone(const CellList& cl) const = 0;
    /// After the traversal (alone or fused): the node's work that follows its pair loop.
    virtual void finish() {}
};

namespace pair_pass_detail {
template <class Kernel, class Finish> class KernelPass final : public PairPass {
public:
    using Acc = typename Kernel::Acc;
    static_assert(sizeof(Acc) <= kAccBytes && alignof(Acc) <= 64,
                  "a fused pass's accumulator must fit PairPass::kAccBytes");
    KernelPass(Kernel k, Finish f) : k_(std::move(k)), finish_(std::move(f)) {}
    float radius2() const override { return k_.radius2(); }
    int query(Index i) const override { return k_.active(i) ? int(k_.fluid_only(i)) : -1; }
    void idle(Index i) const override {
        Acc a;
        k_.begin(i, a);
        k_.end(i, a);
    }
    void begin(Index i, void* acc) const override { k_.begin(i, *::new (acc) Acc); }
    void batch(Index i, void* acc, const NeighborBatch::Part& part, int which) const override {
        k_.batch(i, *std::launder(static_cast<Acc*>(acc)), part, which);
    }
    void end(Index i, void* acc) const override {
        Acc* a = std::launder(static_cast<Acc*>(acc));
        k_.end(i, *a);
        a->~Acc();
    }
    void run_alone(const CellList& cl) const override { gather_batched(cl, k_); }
    void finish() override { finish_(); }

private:
    Kernel k_;
    Finish finish_;
};
} // namespace pair_pass_detail

/// A pass of kernel k; finish() (what the node does after its pair loop) runs after the traversal.
template <class Kernel, class Finish = void (*)()>
std::unique_ptr<PairPass> make_pass(Kernel k, Finish finish = [] {}) {
    return std::make_unique<pair_pass_detail::KernelPass<Kernel, Finish>>(std::move(k),
                                                                          std::move(finish));
}

namespace pair_pass_detail {
/// The passes seen as one gather_batched kernel (its start/idle form, see for_active_particles):
/// a particle is active if any pass wants it; it sees only fluid neighbours if every pass that
/// wants it does; each pass gets the batches of its own kind (the fluid part always, the other
/// part only if it asked for it). A pass that sees only fluid neighbours in a cell with no fluid
/// near gets no batch, as alone.
struct Fused {
    std::span<PairPass* const> passes;
    float r2;
    struct Acc {
        unsigned active = 0, fluid_only = 0; // bit m: pass m
        alignas(64) std::byte buf[PairPass::kMaxFused][PairPass::kAccBytes];
    };
    float radius2() const { return r2; }
    /// Asks each pass once; false if none wants particle i.
    bool start(Index i, Acc& a, bool& fluid_only) const {
        a.active = a.fluid_only = 0;
        for (std::size_t m = 0; m < passes.size(); ++m)
            if (const int q = passes[m]->query(i); q >= 0) {
                a.active |= 1u << m;
                a.fluid_only |= unsigned(q) << m;
            }
        fluid_only = a.fluid_only == a.active;
        return a.active != 0;
    }
    void idle(Index i, Acc& a) const {
        for (std::size_t m = 0; m < passes.size(); ++m)
            if ((a.active >> m) & 1u)
                passes[m]->idle(i);
    }
    void begin(Index i, Acc& a) const {
        for (std::size_t m = 0; m < passes.size(); ++m)
            if ((a.active >> m) & 1u)
                passes[m]->begin(i, a.buf[m]);
    }
    void batch(Index i, Acc& a, const NeighborBatch::Part& part, int which) const {
        for (std::size_t m = 0; m < passes.size(); ++m)
            if (((a.active >> m) & 1u) && (which == 0 || !((a.fluid_only >> m) & 1u)))
                passes[m]->batch(i, a.buf[m], part, which);
    }
    void end(Index i, Acc& a) const {
        for (std::size_t m = 0; m < passes.size(); ++m)
            if ((a.active >> m) & 1u)
                passes[m]->end(i, a.buf[m]);
    }
};
} // namespace pair_pass_detail

/// Runs the passes over one candidate search, then each one's finish() in order. All passes must
/// have the same radius2 (the engine fuses only such nodes).
void gather_fused(const CellList& cl, std::span<PairPass* const> passes);

} // namespace sabo
