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
        // One scratch buffer for every field (the largest element size), kept across calls: no
        // allocation per sort, and no spare copy of each field size in memory.
        const std::size_t es = f.element_size();
        if (scratch_.size() < keep * es)
            scratch_.resize(keep * es);
        const std::byte* src = f.raw();
        std::byte* dst = scratch_.data();
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, keep, 4096),
                          [&](const tbb::blocked_range<std::size_t>& r) {
                              for (std::size_t i = r.begin(); i < r.end(); ++i)
                                  std::memcpy(dst + i * es, src + std::size_t(order[i]) * es, es);
                          });
        f.resize(keep);
        std::byte* back = f.raw();
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, keep * es, 1 << 16),
                          [&](const tbb::blocked_range<std::size_t>& r) {
                              std::memcpy(back + r.begin(), dst + r.begin(), r.size());
                          });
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
