// Particle store implementation: declaration, growth, and the stable permutation used for sorting.
#include "data/particle_store.hpp"

#include <tbb/parallel_for.h>

namespace sabo {

ParticleStore::ParticleStore() {
    id_ = declare("id", {.type = FieldType::u64, .state = true, .output = true}, "engine");
    kind_ = declare("kind", {.type = FieldType::u8, .state = true, .output = true}, "engine");
    pos_ = declare("position", {.type = FieldType::vec3d, .state = true, .output = true}, "engine");
}

FieldId ParticleStore::declare(const std::string& name, const FieldSpec& spec,
                               const std::string& owner) {
    if (auto it = by_name_.find(name); it != by_name_.end()) {
        Field& f = fields_[it->second];
        if (f.spec().type != spec.type)
            throw Error("field '" + name + "' declared as " + field_type_name(spec.type) + " by '" +
                        owner + "' but as " + field_type_name(f.spec().type) + " by '" + f.owner() +
                        "'");
        FieldSpec merged = f.spec();
        if (merged.sortable != spec.sortable)
            throw Error("field '" + name + "' declared sortable by one of '" + owner + "', '" +
                        f.owner() + "' and not by the other");
        merged.state |= spec.state;
        merged.output |= spec.output;
        if (merged.output_name.empty())
            merged.output_name = spec.output_name;
        f.set_spec(merged);
        return it->second;
    }
    if (spec.state && !spec.sortable)
        throw Error("field '" + name + "' (" + owner +
                    ") is state but not sortable: its values would be scrambled by re-sorting");
    FieldId fid = static_cast<FieldId>(fields_.size());
    fields_.emplace_back(name, spec, owner);
    fields_.back().resize(n_);
    by_name_[name] = fid;
    return fid;
}

FieldId ParticleStore::id(const std::string& name) const {
    auto it = by_name_.find(name);
    if (it == by_name_.end())
        throw Error("no field named '" + name + "'");
    return it->second;
}

Index ParticleStore::add(Kind kind, const Vec3d& position) {
    const std::size_t i = n_++;
    ++generation_;
    for (auto& f : fields_)
        f.resize(n_);
    get<std::uint64_t>(id_)[i] = next_id_++;
    get<std::uint8_t>(kind_)[i] = static_cast<std::uint8_t>(kind);
    get<Vec3d>(pos_)[i] = position;
    return static_cast<Index>(i);
}

std::size_t ParticleStore::count(Kind k) const {
    std::size_t c = 0;
    for (auto v : kinds())
        c += (v == static_cast<std::uint8_t>(k));
    return c;
}

void ParticleStore::permute(std::span<const Index> order, std::size_t keep) {
    for (auto& f : fields_) {
        if (!f.spec().sortable) {
            f.resize(keep);
            continue;
        }
        // Component by component (a vector field is three scalars of 4 or 8 bytes): reading
        // component c of the old rows and writing component c of the new ones touch no other
        // component, so one scratch of a scalar per particle (8 B, kept across calls) serves
        // every field, in place.
        const std::size_t es = f.element_size();
        const bool vec = f.spec().type == FieldType::vec3d || f.spec().type == FieldType::vec3f;
        const std::size_t cs = vec ? es / 3 : es, nc = vec ? 3 : 1;
        if (scratch_.size() < keep * cs)
            scratch_.resize(keep * cs);
        std::byte* base = f.raw();
        std::byte* tmp = scratch_.data();
        for (std::size_t c = 0; c < nc; ++c) {
            const std::byte* src = base + c * cs;
            tbb::parallel_for(tbb::blocked_range<std::size_t>(0, keep, 4096),
                              [&](const tbb::blocked_range<std::size_t>& r) {
                                  for (std::size_t i = r.begin(); i < r.end(); ++i)
                                      std::memcpy(tmp + i * cs, src + std::size_t(order[i]) * es,
                                                  cs);
                              });
            std::byte* dst = base + c * cs;
            tbb::parallel_for(tbb::blocked_range<std::size_t>(0, keep, 4096),
                              [&](const tbb::blocked_range<std::size_t>& r) {
                                  for (std::size_t i = r.begin(); i < r.end(); ++i)
                                      std::memcpy(dst + i * es, tmp + i * cs, cs);
                              });
        }
        f.resize(keep);
    }
    n_ = keep;
    ++generation_;
}

void ParticleStore::shrink_to_fit() {
    for (auto& f : fields_)
        f.shrink_to_fit();
    scratch_ = {};
}

std::size_t ParticleStore::bytes() const {
    std::size_t b = 0;
    for (const auto& f : fields_)
        b += f.size() * f.element_size();
    return b;
}

} // namespace sabo
