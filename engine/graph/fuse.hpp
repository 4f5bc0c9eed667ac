// Fusion of pair nodes: nodes that declare a pass (NodeSpec::pair) and could share one candidate
// search become one node, named after its members joined by '+', that runs their passes in one
// traversal (neighbor/pair_pass.hpp), with the same results to the bit as the nodes apart.
//
// Nodes fuse when they run in the same phases, have the same cut-off, do not conflict with each
// other (neither writes what the other touches, neither accumulates what the other reads or
// accumulates) and no node between them in the sequential order (stage, then registration)
// conflicts with the later one: the fused node stands where the first member stood, so the
// sequential meaning of the step, and with it the DAG's edges, is unchanged.
#pragma once
#include "graph/node.hpp"

namespace sabo {

class CellList;

/// Gives every pair node without a body one that runs its pass alone over the cell list (which
/// the node reads as it declared, "struct:cell_list"); with fuse, first merges the nodes that may
/// share a search (at most PairPass::kMaxFused each). Each member's pass is made on a context
/// with the member's own declarations (NodeContext::narrowed). Returns the fused nodes' names.
std::vector<std::string> prepare_pair_nodes(std::vector<NodeSpec>& specs,
                                            const Shared<const CellList>& cells, bool fuse);

/// Whether two nodes' accesses conflict (see above): fusing or reordering them would change
/// what one of them sees.
bool accesses_conflict(const std::vector<Access>& a, const std::vector<Access>& b);

} // namespace sabo
