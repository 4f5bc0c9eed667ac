// gather_fused (see pair_pass.hpp).
#include "neighbor/pair_pass.hpp"

#include "core/error.hpp"

namespace sabo {

void gather_fused(const CellList& cl, std::span<PairPass* const> passes) {
    if (passes.empty())
        return;
    if (passes.size() > std::size_t(PairPass::kMaxFused))
        throw Error("gather_fused: " + std::to_string(passes.size()) + " passes, at most " +
                    std::to_string(PairPass::kMaxFused));
    const float r2 = passes[0]->radius2();
    for (const PairPass* p : passes)
        if (p->radius2() != r2)
            throw Error("gather_fused: the passes' cut-offs differ (" + std::to_string(r2) +
                        " and " + std::to_string(p->radius2()) + " m^2)");
    gather_batched(cl, pair_pass_detail::Fused{passes, r2});
    for (PairPass* p : passes)
        p->finish();
}

} // namespace sabo
