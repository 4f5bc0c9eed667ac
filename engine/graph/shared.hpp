// Shared resources: the structures and global scalars that node bodies share ("struct:<name>",
// "global:<name>"), as handles that name the resource. A node body reaches the object only
// through its NodeContext (read / write), which the checked build (SABO_CHECKED) holds to the
// node's declarations; the hooks outside the step graph (set-up, sample, report, checkpoints)
// through the handle itself, which the checked build refuses while a step runs. So an access
// that bypasses the declarations stops the run instead of racing silently.
#pragma once
#include "core/checked.hpp"

#include <string>

namespace sabo {

class NodeContext;

/// A handle on an object that nodes share, under its resource name ("struct:blocks.bodies",
/// "global:dt"). The object is owned elsewhere (a module, the Simulation); the handle does not
/// own it and copies of it name the same object.
template <class T> class Shared {
public:
    Shared() = default;
    Shared(std::string resource, T& object) : resource_(std::move(resource)), object_(&object) {}

    const std::string& resource() const { return resource_; }
    explicit operator bool() const { return object_ != nullptr; }
    /// Outside the step graph only (set-up, sample, report, checkpoints): node bodies use
    /// NodeContext::read / write. The checked build throws if a step runs.
    T& get() const {
        if constexpr (checked::kEnabled)
            checked::outside_step("'" + resource_ + "'");
        return *object_;
    }
    T* operator->() const { return &get(); }
    T& operator*() const { return get(); }

private:
    friend class NodeContext;
    std::string resource_;
    T* object_ = nullptr;
};

} // namespace sabo
