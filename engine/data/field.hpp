// Named SoA fields: one contiguous, 64-byte aligned array per field, typed at declaration.
// Modules declare fields once and keep the FieldId; hot loops take spans, never names.
#pragma once
#include "core/error.hpp"
#include "core/types.hpp"

#include <cstddef>
#include <cstring>
#include <memory>
#include <new>
#include <span>
#include <string>

namespace sabo {

enum class FieldType : std::uint8_t { f32, f64, i32, u8, u32, u64, vec3f, vec3d };

/// Name and element size of each FieldType, indexed by its value.
struct FieldTypeInfo {
    const char* name;
    std::size_t size;
};
inline constexpr FieldTypeInfo kFieldTypes[] = {{"f32", 4},    {"f64", 8},   {"i32", 4},
                                                {"u8", 1},     {"u32", 4},   {"u64", 8},
                                                {"vec3f", 12}, {"vec3d", 24}};
constexpr std::size_t field_type_size(FieldType t) {
    return kFieldTypes[static_cast<int>(t)].size;
}
constexpr const char* field_type_name(FieldType t) {
    return kFieldTypes[static_cast<int>(t)].name;
}

template <class T> struct FieldTypeOf;
template <> struct FieldTypeOf<float> { static constexpr FieldType value = FieldType::f32; };
template <> struct FieldTypeOf<double> { static constexpr FieldType value = FieldType::f64; };
template <> struct FieldTypeOf<std::int32_t> { static constexpr FieldType value = FieldType::i32; };
template <> struct FieldTypeOf<std::uint8_t> { static constexpr FieldType value = FieldType::u8; };
template <> struct FieldTypeOf<std::uint32_t> {
    static constexpr FieldType value = FieldType::u32;
};
template <> struct FieldTypeOf<std::uint64_t> {
    static constexpr FieldType value = FieldType::u64;
};
template <> struct FieldTypeOf<Vec3f> { static constexpr FieldType value = FieldType::vec3f; };
template <> struct FieldTypeOf<Vec3d> { static constexpr FieldType value = FieldType::vec3d; };

using FieldId = std::uint32_t;

/// What a module says about a field when it declares it.
struct FieldSpec {
    FieldType type = FieldType::f32;
    KindMask kinds = kAllKinds; ///< kinds for which the values mean something
    bool state = false;  ///< carried between steps and set at start-up (may be read with no writer)
    bool output = false; ///< written to snapshots
    bool sortable = true; ///< permuted when particles are re-sorted (scratch fields need not be)
    /// Declared by a module that can fill the field for whoever reads it, and that needs it
    /// itself for nothing: the field is stored only if another module declares it without
    /// this flag (a consumer). Otherwise it holds no values and its owner skips filling it
    /// (check Field::stored()). E.g. the wall normals the boundary module sets at creation,
    /// which only rigid-block contacts read: 12 B per particle a case without blocks saves.
    bool on_demand = false;
    std::string output_name; ///< dataset name in snapshots (defaults to the field name)
};

/// One named array. Storage is raw, aligned bytes; typed access is checked against the spec.
class Field {
public:
    Field(std::string name, FieldSpec spec, std::string owner)
        : name_(std::move(name)), spec_(std::move(spec)), owner_(std::move(owner)) {}

    const std::string& name() const { return name_; }
    const FieldSpec& spec() const { return spec_; }
    /// Flags only: the type is fixed at declaration.
    void set_spec(const FieldSpec& s) { spec_ = s; }
    const std::string& owner() const { return owner_; }
    std::size_t size() const { return size_; }
    /// False for an on-demand field that no module consumes (ParticleStore::drop_unconsumed):
    /// it then never holds values, and typed access throws.
    bool stored() const { return stored_; }
    void set_unstored() {
        data_.reset();
        size_ = capacity_ = 0;
        stored_ = false;
    }
    std::size_t element_size() const { return field_type_size(spec_.type); }
    std::byte* raw() { return data_.get(); }
    const std::byte* raw() const { return data_.get(); }

    template <class T> std::span<T> as() {
        check<T>();
        return {reinterpret_cast<T*>(data_.get()), size_};
    }
    template <class T> std::span<const T> as() const {
        check<T>();
        return {reinterpret_cast<const T*>(data_.get()), size_};
    }

    /// Resizes keeping the first min(old, new) values; new values are zero bytes.
    void resize(std::size_t n) {
        if (!stored_)
            return;
        if (n > capacity_) {
            std::size_t cap = std::max(n, capacity_ + capacity_ / 2);
            Buffer next = allocate(cap * element_size());
            if (size_ > 0)
                std::memcpy(next.get(), data_.get(), size_ * element_size());
            // Only the new values are zeroed: spare capacity stays untouched (not resident).
            std::memset(next.get() + size_ * element_size(), 0, (n - size_) * element_size());
            data_ = std::move(next);
            capacity_ = cap;
        } else if (n > size_) {
            std::memset(data_.get() + size_ * element_size(), 0, (n - size_) * element_size());
        }
        size_ = n;
    }
    void swap_storage(Field& other) {
        std::swap(data_, other.data_);
        std::swap(capacity_, other.capacity_);
    }
private:
    struct Free {
        void operator()(std::byte* p) const { ::operator delete[](p, std::align_val_t{64}); }
    };
    using Buffer = std::unique_ptr<std::byte[], Free>;
    static Buffer allocate(std::size_t bytes) {
        return Buffer(static_cast<std::byte*>(
            ::operator new[](std::max<std::size_t>(bytes, 64), std::align_val_t{64})));
    }
    template <class T> void check() const {
        if (!stored_)
            throw Error("field '" + name_ + "' is not stored: it is declared on demand by '" +
                        owner_ + "' and no module reads it");
        if (FieldTypeOf<std::remove_const_t<T>>::value != spec_.type)
            throw Error("field '" + name_ + "' is " + field_type_name(spec_.type) +
                        ", accessed as another type");
    }

    std::string name_;
    FieldSpec spec_;
    std::string owner_;
    Buffer data_;
    std::size_t size_ = 0;
    std::size_t capacity_ = 0;
    bool stored_ = true;
};

} // namespace sabo
