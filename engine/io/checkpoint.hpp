// Checkpoints: the whole state of a run in one HDF5 file, so that `sabo run --resume` goes on
// bit for bit as if the run had never stopped.
//
// checkpoint.h5 holds /fields/<name> (every stored particle field, in the store's order, N or
// N x 3 typed datasets that h5py reads) and /state/<owner>/<key> (what the engine and each
// module carry between steps: named byte images, uint8 datasets with an `element_size`
// attribute). Every dataset is chunked with a Fletcher32 checksum, so a damaged byte fails
// the read with a message naming the dataset. The file is written to checkpoint.h5.tmp,
// flushed to disk and renamed: the previous checkpoint stays whole until the new one is.
#pragma once
#include "core/error.hpp"
#include "data/field.hpp"

#include <cstring>
#include <filesystem>
#include <map>
#include <string>
#include <type_traits>
#include <vector>

namespace sabo {

/// A value whose bytes are its whole state (numbers, Eigen fixed-size types, structs of
/// them): no pointers to follow, nothing to destroy. Checkpoints are read by the build that
/// wrote them (the engine checks), so the byte image is enough.
template <class T>
concept PlainState = std::is_trivially_destructible_v<T> && !std::is_pointer_v<T>;

/// One named byte image.
struct StateItem {
    std::size_t element_size = 1;
    std::vector<std::byte> bytes;
};

/// What one owner (the engine or a module) saves: Module::save_state fills it.
class StateWriter {
public:
    template <PlainState T> void put(const std::string& key, const T& v) {
        put_bytes(key, sizeof(T), &v, sizeof(T));
    }
    template <PlainState T> void put(const std::string& key, const std::vector<T>& v) {
        put_bytes(key, sizeof(T), v.data(), v.size() * sizeof(T));
    }
    void put(const std::string& key, const std::vector<bool>&) = delete;
    void put(const std::string& key, const std::string& s) {
        put_bytes(key, 1, s.data(), s.size());
    }
    void put_bytes(const std::string& key, std::size_t element_size, const void* p, std::size_t n);
    const std::map<std::string, StateItem>& items() const { return items_; }

private:
    std::map<std::string, StateItem> items_;
};

/// What one owner reads back: Module::load_state takes it. A missing key, or one of another
/// element size (another build), throws naming the checkpoint, the owner and the key.
class StateReader {
public:
    StateReader(std::string file, std::string owner, std::map<std::string, StateItem> items)
        : file_(std::move(file)), owner_(std::move(owner)), items_(std::move(items)) {}
    bool has(const std::string& key) const { return items_.count(key) != 0; }
    template <PlainState T> void get(const std::string& key, T& v) const {
        const StateItem& it = item(key, sizeof(T));
        if (it.bytes.size() != sizeof(T))
            fail(key, "holds " + std::to_string(it.bytes.size()) + " bytes, not one value");
        std::memcpy(static_cast<void*>(&v), it.bytes.data(), sizeof(T));
    }
    template <PlainState T> void get(const std::string& key, std::vector<T>& v) const {
        const StateItem& it = item(key, sizeof(T));
        v.resize(it.bytes.size() / sizeof(T));
        if (!v.empty())
            std::memcpy(static_cast<void*>(v.data()), it.bytes.data(), it.bytes.size());
    }
    void get(const std::string& key, std::string& s) const {
        const StateItem& it = item(key, 1);
        s.assign(reinterpret_cast<const char*>(it.bytes.data()), it.bytes.size());
    }
    /// Throws unless the vector's length is n (a table sized by the case, e.g. one row per body).
    template <class T>
    void expect_size(const std::string& key, const std::vector<T>& v, std::size_t n) const {
        if (v.size() != n)
            fail(key, "has " + std::to_string(v.size()) + " entries, the case makes " +
                          std::to_string(n) + " (is this the case the checkpoint was made from?)");
    }
    [[noreturn]] void fail(const std::string& key, const std::string& why) const;

private:
    const StateItem& item(const std::string& key, std::size_t element_size) const;

    std::string file_, owner_;
    std::map<std::string, StateItem> items_;
};

/// One list of members for both directions: a module writes
///   template <class IO, class Self> static void carried(IO io, Self& m) { io("k", m.k_); ... }
/// and calls carried(StateSave{w}, *this) in save_state, carried(StateLoad{r}, *this) in
/// load_state, so the two cannot drift apart.
struct StateSave {
    StateWriter& w;
    template <class T> void operator()(const std::string& key, const T& v) const { w.put(key, v); }
};
struct StateLoad {
    const StateReader& r;
    template <class T> void operator()(const std::string& key, T& v) const { r.get(key, v); }
};

/// One particle field as stored: rows values of its type, in the store's order.
struct FieldImage {
    std::string name;
    FieldType type = FieldType::f32;
    std::size_t rows = 0;
    std::vector<std::byte> bytes;
};

/// A field to write: its values stay where they are (no copy of the store for a checkpoint).
struct FieldView {
    std::string name;
    FieldType type = FieldType::f32;
    std::size_t rows = 0;
    const std::byte* data = nullptr;
};

struct CheckpointData {
    std::vector<FieldView> fields;
    std::map<std::string, StateWriter> state; ///< owner -> items
    double time = 0;                          ///< also the file's root attribute `time`
};

/// Writes path atomically (path.tmp, fsync, rename); HDF5 calls hold the library's lock.
void write_checkpoint(const std::filesystem::path& path, const CheckpointData& data);

struct LoadedCheckpoint {
    std::vector<FieldImage> fields;
    std::map<std::string, std::map<std::string, StateItem>> state;
};
/// Reads every dataset, verifying its checksum; throws a clear Error for a missing, truncated,
/// corrupt or foreign file.
LoadedCheckpoint read_checkpoint(const std::filesystem::path& path);

} // namespace sabo
