// Named SoA fields: one contiguous, 64-byte aligned array per field, typed at declaration.
// Modules declare fields once and keep the FieldId; hot loops take spans, never names.
#pragma once
#include "core/checked.hpp"
#include "core/error.hpp"
#include "core/types.hpp"

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <new>
#include <span>
#include <string>

#if defined(__linux__)
#include <sys/mman.h>
#include <unistd.h>
#endif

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

namespace field_detail {
/// Frees a field's array: a mapping of its own (Field::allocate) or a heap array.
struct Free {
    std::size_t mapped = 0; ///< length of the mapping, 0 for a heap array
    void operator()(std::byte* p) const {
#if defined(__linux__)
        if (mapped) {
            munmap(p, mapped);
            return;
        }
#endif
        ::operator delete[](p, std::align_val_t{64});
    }
};
} // namespace field_detail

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
    /// The values, outside a step (the checked build throws while one runs: node bodies reach
    /// fields through their NodeContext, which checks the declarations).
    std::byte* raw() {
        guard();
        return data_.get();
    }
    const std::byte* raw() const {
        guard();
        return data_.get();
    }
    template <class T> std::span<T> as() {
        guard();
        return view<T>();
    }
    template <class T> std::span<const T> as() const {
        guard();
        return view<T>();
    }

    /// Resizes keeping the first min(old, new) values; new values are zero bytes.
    void resize(std::size_t n) {
        if (!stored_)
            return;
        if (n > capacity_) {
            std::size_t cap = std::max(n, capacity_ + capacity_ / 2);
            if (!grow_mapped(cap)) {
                Buffer next = allocate(cap * element_size());
                if (size_ > 0)
                    std::memcpy(next.get(), data_.get(), size_ * element_size());
                data_ = std::move(next);
            }
            // Only the new values are zeroed: spare capacity stays untouched (not resident).
            std::memset(data_.get() + size_ * element_size(), 0, (n - size_) * element_size());
            capacity_ = cap;
        } else if (n > size_) {
            std::memset(data_.get() + size_ * element_size(), 0, (n - size_) * element_size());
        }
        size_ = n;
    }
    /// Gives the pages past the values back to the system (set-up made particles it then
    /// removed: the valley's fill below its terrain): the capacity stays reserved, without
    /// memory behind it, and a later resize finds zero pages there. No copy, so no moment with
    /// two arrays.
    void release_spare() {
#if defined(__linux__)
        if (!data_ || capacity_ == size_)
            return;
        const auto page = static_cast<std::uintptr_t>(sysconf(_SC_PAGESIZE));
        const auto base = reinterpret_cast<std::uintptr_t>(data_.get());
        const std::uintptr_t lo = (base + size_ * element_size() + page - 1) / page * page;
        const std::uintptr_t hi = (base + capacity_ * element_size()) / page * page;
        if (hi > lo)
            madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_DONTNEED);
#endif
    }
    void swap_storage(Field& other) {
        std::swap(data_, other.data_);
        std::swap(capacity_, other.capacity_);
    }
private:
    // The engine's access during a step: the node's context (after its check) and the step
    // program's zeroing and summing of accumulation buffers.
    friend class NodeContext;
    friend class PhaseProgram;
    template <class T> std::span<T> view() {
        check<T>();
        return {reinterpret_cast<T*>(data_.get()), size_};
    }
    template <class T> std::span<const T> view() const {
        check<T>();
        return {reinterpret_cast<const T*>(data_.get()), size_};
    }
    std::byte* bytes() {
        return data_.get();
    }
    void guard() const {
        if constexpr (checked::kEnabled)
            checked::outside_step("field '" + name_ + "'");
    }
    /// Arrays of 1 MiB and more are mappings of their own (Linux): freed, their pages go back
    /// to the system at once (glibc's heap would keep a field's outgrown arrays resident through
    /// set-up, 5.8 MB of the benchmark dam break's peak), and they grow by mremap, which moves
    /// pages instead of copying them, so that growing never holds the old and the new array.
    /// Smaller ones come from the heap.
    static constexpr std::size_t kMapBytes = std::size_t(1) << 20;
    using Buffer = std::unique_ptr<std::byte[], field_detail::Free>;
    static std::size_t page_round(std::size_t bytes) {
        const auto page = static_cast<std::size_t>(sysconf(_SC_PAGESIZE));
        return (bytes + page - 1) / page * page;
    }
    static Buffer allocate(std::size_t bytes) {
#if defined(__linux__)
        if (bytes >= kMapBytes) {
            const std::size_t len = page_round(bytes);
            void* p = mmap(nullptr, len, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
            if (p == MAP_FAILED)
                throw std::bad_alloc();
            return Buffer(static_cast<std::byte*>(p), field_detail::Free{len});
        }
#endif
        return Buffer(static_cast<std::byte*>(
            ::operator new[](std::max<std::size_t>(bytes, 64), std::align_val_t{64})));
    }
    /// A mapped array grown in place or moved by the kernel to room for cap values; false when
    /// the array is not a mapping (or the system has no mremap): the caller copies.
    bool grow_mapped(std::size_t cap) {
#if defined(__linux__)
        const std::size_t old = data_.get_deleter().mapped;
        if (!old)
            return false;
        const std::size_t len = page_round(cap * element_size());
        void* p = mremap(data_.get(), old, len, MREMAP_MAYMOVE);
        if (p == MAP_FAILED)
            throw std::bad_alloc();
        (void)data_.release(); // the old address is gone with the move
        data_ = Buffer(static_cast<std::byte*>(p), field_detail::Free{len});
        return true;
#else
        (void)cap;
        return false;
#endif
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
