// The checked build (-DSABO_CHECKED=ON, with AddressSanitizer and UBSan): every access a node
// body makes to a field, a global or a shared structure is held to the node's declarations
// (NodeContext), and an access that goes around the context while a step runs (the store's
// fields, a Shared handle) throws. Other builds compile the checks out.
#pragma once
#include "core/error.hpp"

#include <atomic>
#include <string>

namespace sabo {

namespace checked {
#ifdef SABO_CHECKED
inline constexpr bool kEnabled = true;
#else
inline constexpr bool kEnabled = false;
#endif
/// Steps being executed (the checked build counts them; 0 in other builds).
inline std::atomic<int>& steps_running() {
    static std::atomic<int> n{0};
    return n;
}
inline bool in_step() {
    return kEnabled && steps_running().load(std::memory_order_relaxed) > 0;
}
/// Marks the execution of a step's graph (Simulation): direct access is refused meanwhile.
class StepScope {
public:
    StepScope() {
        if constexpr (kEnabled)
            steps_running().fetch_add(1);
    }
    ~StepScope() {
        if constexpr (kEnabled)
            steps_running().fetch_sub(1);
    }
    StepScope(const StepScope&) = delete;
    StepScope& operator=(const StepScope&) = delete;
};
/// Throws if a step runs: `what` was reached directly instead of through a node's context.
inline void outside_step(const std::string& what) {
    if (in_step())
        throw Error(what + " accessed directly during a step: a node body reaches it through its "
                           "NodeContext, as it declared");
}
} // namespace checked

} // namespace sabo
