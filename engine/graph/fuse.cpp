// Pair-node fusion (see fuse.hpp).
#include "graph/fuse.hpp"

#include "neighbor/pair_pass.hpp"

#include <algorithm>
#include <numeric>

namespace sabo {

bool accesses_conflict(const std::vector<Access>& a, const std::vector<Access>& b) {
    for (const auto& x : a)
        for (const auto& y : b) {
            if (x.resource != y.resource)
                continue;
            const bool xr = x.mode == AccessMode::read, yr = y.mode == AccessMode::read;
            if (!(xr && yr))
                return true; // a write or an accumulation against anything but a plain pair of reads
        }
    return false;
}

namespace {

NodeBody alone(PairFactory f, Shared<const CellList> cells) {
    return [f = std::move(f), cells = std::move(cells)](NodeContext& c) {
        const std::unique_ptr<PairPass> p = f(c);
        p->run_alone(c.read(cells));
        p->finish();
    };
}

/// A fused member: its pass's factory, name and declarations.
struct Member {
    PairFactory pair;
    std::string name;
    std::vector<Access> access;
};

NodeBody fused(std::vector<Member> ms, Shared<const CellList> cells) {
    return [ms = std::move(ms), cells = std::move(cells)](NodeContext& c) {
        std::unique_ptr<PairPass> owned[PairPass::kMaxFused];
        PairPass* raw[PairPass::kMaxFused];
        // The checked build's members see only their own declarations; their contexts live
        // as long as their passes.
        std::vector<NodeContext> own;
        if constexpr (checked::kEnabled)
            own.reserve(ms.size());
        for (std::size_t m = 0; m < ms.size(); ++m) {
            NodeContext* ctx = &c;
            if constexpr (checked::kEnabled)
                ctx = &own.emplace_back(c.narrowed(ms[m].name, ms[m].access));
            owned[m] = ms[m].pair(*ctx);
            raw[m] = owned[m].get();
        }
        gather_fused(c.read(cells), std::span<PairPass* const>(raw, ms.size()));
    };
}

} // namespace

std::vector<std::string> prepare_pair_nodes(std::vector<NodeSpec>& specs,
                                            const Shared<const CellList>& cells, bool fuse) {
    std::vector<std::string> names;
    if (fuse) {
        // The sequential order derive_dag uses: by stage, then registration.
        std::vector<int> seq(specs.size());
        std::iota(seq.begin(), seq.end(), 0);
        std::stable_sort(seq.begin(), seq.end(),
                         [&](int a, int b) { return specs[a].stage < specs[b].stage; });
        std::vector<int> group_of(specs.size(), -1);
        std::vector<std::vector<int>> groups; // positions in seq
        for (std::size_t pc = 0; pc < seq.size(); ++pc) {
            const NodeSpec& cand = specs[seq[pc]];
            if (!cand.pair || cand.body)
                continue;
            int joined = -1;
            for (std::size_t g = 0; g < groups.size() && joined < 0; ++g) {
                const NodeSpec& first = specs[seq[groups[g][0]]];
                if (groups[g].size() >= std::size_t(PairPass::kMaxFused) ||
                    first.phases != cand.phases || first.pair_radius2 != cand.pair_radius2)
                    continue;
                bool ok = true;
                for (int pm : groups[g])
                    ok = ok && !accesses_conflict(specs[seq[pm]].access, cand.access);
                // Nothing between the first member and the candidate may conflict with it.
                for (std::size_t px = std::size_t(groups[g][0]) + 1; ok && px < pc; ++px) {
                    const NodeSpec& x = specs[seq[px]];
                    if (group_of[seq[px]] == int(g) || !(x.phases & cand.phases))
                        continue;
                    ok = !accesses_conflict(x.access, cand.access);
                }
                if (ok)
                    joined = int(g);
            }
            if (joined < 0) {
                joined = int(groups.size());
                groups.emplace_back();
            }
            groups[joined].push_back(int(pc));
            group_of[seq[pc]] = joined;
        }
        std::vector<char> drop(specs.size(), 0);
        for (const auto& g : groups) {
            if (g.size() < 2)
                continue;
            NodeSpec& head = specs[seq[g[0]]];
            std::vector<Member> ms{{head.pair, head.name, head.access}};
            for (std::size_t m = 1; m < g.size(); ++m) {
                NodeSpec& mem = specs[seq[g[m]]];
                head.name += "+" + mem.name;
                head.access.insert(head.access.end(), mem.access.begin(), mem.access.end());
                ms.push_back({mem.pair, mem.name, mem.access});
                drop[seq[g[m]]] = 1;
            }
            head.body = fused(std::move(ms), cells);
            head.pair = nullptr;
            names.push_back(head.name);
        }
        std::size_t k = 0;
        for (std::size_t i = 0; i < specs.size(); ++i)
            if (!drop[i]) {
                if (k != i)
                    specs[k] = std::move(specs[i]);
                ++k;
            }
        specs.resize(k);
    }
    for (auto& s : specs)
        if (s.pair && !s.body)
            s.body = alone(s.pair, cells);
    return names;
}

} // namespace sabo
