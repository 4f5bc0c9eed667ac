// The particle store: all particles of all kinds, one Field per named quantity (SoA).
// The engine owns id, kind and position; modules declare the rest.
#pragma once
#include "data/field.hpp"

#include <limits>
#include <map>
#include <vector>

namespace sabo {

class ParticleStore {
public:
    ParticleStore();

    /// Declares a field (or returns the existing one if the same name and type were declared).
    FieldId declare(const std::string& name, const FieldSpec& spec, const std::string& owner);
    /// FieldId by name; throws naming the field if absent.
    FieldId id(const std::string& name) const;
    bool has(const std::string& name) const { return by_name_.count(name) != 0; }

    Field& field(FieldId f) { return fields_[f]; }
    const Field& field(FieldId f) const { return fields_[f]; }
    template <class T> std::span<T> get(FieldId f) { return fields_[f].as<T>(); }
    template <class T> std::span<const T> get(FieldId f) const { return fields_[f].as<T>(); }
    std::size_t field_count() const { return fields_.size(); }

    std::size_t size() const { return n_; }
    /// Appends one particle; returns its index. Other fields get zero values.
    Index add(Kind kind, const Vec3d& position);
    /// Count of particles of a kind.
    std::size_t count(Kind k) const;

    /// Reorders every sortable field so that new index i holds old index order[i], and drops
    /// the particles past `keep` (order[keep..] are discarded: excluded particles).
    void permute(std::span<const Index> order, std::size_t keep);

    // Engine-owned field ids.
    FieldId id_field() const { return id_; }
    FieldId kind_field() const { return kind_; }
    FieldId position_field() const { return pos_; }
    std::span<std::uint8_t> kinds() { return get<std::uint8_t>(kind_); }
    std::span<const std::uint8_t> kinds() const { return get<std::uint8_t>(kind_); }
    std::span<Vec3d> positions() { return get<Vec3d>(pos_); }
    std::span<const Vec3d> positions() const { return get<Vec3d>(pos_); }

    /// After every module has declared its fields, before any particle exists: on-demand
    /// fields that no module declared without the flag stop being stored (FieldSpec::on_demand).
    void drop_unconsumed();
    /// For a resumed run: n particles of zero values in every stored field (the caller copies
    /// the checkpoint's values in), ids to continue from next_id.
    void reset(std::size_t n, std::uint64_t next_id);
    std::uint64_t next_id() const { return next_id_; }
    /// add() refuses a particle past this count, with `why` in the error (set-up's guard
    /// against a dp far too small for the case).
    void set_limit(std::size_t n, std::string why) {
        limit_ = n;
        limit_why_ = std::move(why);
    }
    /// Before making `count` particles (or testing as many lattice points) for `what`: refuses
    /// a count past the limit, in the words add() uses, so that a check of a shape's lattice
    /// does not start on billions of points.
    void check_room(double count, const std::string& what) const;
    /// Bytes per particle of the stored fields.
    std::size_t bytes_per_particle() const;
    /// After set-up: the sort's scratch goes, and the fields' pages past their values (of
    /// particles set-up made and removed) go back to the system (Field::release_spare). The
    /// capacity itself stays: a copy to the exact size would need the old and the new array
    /// at once, the set-up's peak.
    void release_spare();
    /// Bytes held by all fields (for memory estimates).
    std::size_t bytes() const;
    /// Changes whenever particle indices change (add, permute): a module that keeps index
    /// lists (e.g. the particles of each rigid block) rebuilds them when it differs.
    std::uint64_t generation() const { return generation_; }

private:
    std::vector<Field> fields_;
    std::vector<std::byte> scratch_; // reused by permute
    std::map<std::string, FieldId> by_name_;
    std::size_t n_ = 0;
    std::uint64_t next_id_ = 0;
    std::size_t limit_ = std::numeric_limits<std::size_t>::max();
    std::string limit_why_;
    std::uint64_t generation_ = 0;
    FieldId id_ = 0, kind_ = 0, pos_ = 0;
};

} // namespace sabo
