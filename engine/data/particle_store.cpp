// Particle store implementation: declaration, growth, and the stable permutation used for sorting.
#include "data/particle_store.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstdio>
#include <limits>

namespace sabo {

ParticleStore::ParticleStore() {
    id_ = declare("id", {.type = FieldType::u32, .state = true, .output = true}, "engine");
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
        merged.on_demand &= spec.on_demand; // a consumer's declaration makes it stored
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

void ParticleStore::check_room(double count, const std::string& what) const {
    if (!(count <= double(limit_) - double(n_))) {
        char n[32]; // %.4g: the count may be far beyond any integer type
        std::snprintf(n, sizeof n, "%.4g", count);
        throw Error(what + " would make " + n + " particles, more than the case's limit of " +
                    std::to_string(limit_) + " (" + limit_why_ +
                    "): check sph.dp and the sizes of the fills and structures");
    }
}

Index ParticleStore::add(Kind kind, const Vec3d& position) {
    if (n_ >= limit_)
        throw Error("the case makes more than " + std::to_string(limit_) + " particles (" +
                    limit_why_ + "): check sph.dp and the sizes of the fills and structures");
    if (next_id_ > std::numeric_limits<ParticleId>::max())
        throw Error("too many particles: ids are 32-bit (at most 4,294,967,296 particles)");
    const std::size_t i = n_++;
    ++generation_;
    for (auto& f : fields_)
        f.resize(n_);
    get<ParticleId>(id_)[i] = static_cast<ParticleId>(next_id_++);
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
        if (!f.stored())
            continue;
        if (!f.spec().sortable) {
            f.resize(keep);
            continue;
        }
        // Four bytes at a time (a double is two such words, a vector of doubles six): reading
        // word c of the old rows and writing word c of the new ones touch no other word, so
        // one scratch of 4 B per particle (kept across calls) serves every field, in place.
        const std::size_t es = f.element_size();
        const std::size_t cs = std::min<std::size_t>(es, 4), nc = es / cs;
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

void ParticleStore::reset(std::size_t n, std::uint64_t next_id) {
    for (auto& f : fields_) {
        f.resize(0);
        f.resize(n);
    }
    n_ = n;
    next_id_ = next_id;
    ++generation_;
}

void ParticleStore::drop_unconsumed() {
    if (n_ != 0)
        throw Error("drop_unconsumed: particles exist already");
    for (auto& f : fields_)
        if (f.spec().on_demand)
            f.set_unstored();
}

void ParticleStore::release_spare() {
    for (auto& f : fields_)
        f.release_spare();
    scratch_ = {};
}

std::size_t ParticleStore::bytes_per_particle() const {
    std::size_t b = 0;
    for (const auto& f : fields_)
        if (f.stored())
            b += f.element_size();
    return b;
}

std::size_t ParticleStore::bytes() const {
    std::size_t b = 0;
    for (const auto& f : fields_)
        b += f.size() * f.element_size();
    return b;
}

} // namespace sabo
