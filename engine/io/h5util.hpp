// Internal to engine/io: the HDF5 pieces the snapshot writer and the checkpoints share. Every
// HDF5 call in sabo holds an h5::Lock (one at a time, whatever the library's build).
#pragma once
#include "core/error.hpp"
#include "data/field.hpp"

#include <hdf5.h>

#include <filesystem>
#include <functional>
#include <mutex>
#include <string>

namespace sabo::h5 {

/// Holds the HDF5 lock, with the library's printing of its error stack off for this thread
/// (every status is checked and reported as an Error; the settings are per thread where the
/// library is built thread-safe).
class Lock {
public:
    Lock();

private:
    std::lock_guard<std::mutex> lock_;
};

/// Writes an HDF5 file atomically: creates path.tmp, fill(file, tmp) writes into it, the close
/// is checked (it writes the last metadata; every object fill opened must be closed by then,
/// or the close fails), the file is flushed to disk and renamed over path, and the rename is
/// flushed. On failure the .tmp is removed and the error rethrown: path keeps its previous
/// content. Holds the HDF5 lock.
void write_file(const std::filesystem::path& path,
                const std::function<void(hid_t file, const std::string& tmp)>& fill);

/// Closes an HDF5 id on scope exit; a negative id (a failed create or open) throws `what`.
class Id {
public:
    Id(hid_t id, herr_t (*close)(hid_t), const std::string& what) : id_(id), close_(close) {
        if (id_ < 0)
            throw Error(what);
    }
    ~Id() {
        if (id_ >= 0)
            close_(id_);
    }
    /// Closes now, throwing `what` if that fails (a file's close writes its last metadata).
    void close(const std::string& what) {
        const herr_t r = close_(id_);
        id_ = -1;
        if (r < 0)
            throw Error(what);
    }
    Id(const Id&) = delete;
    Id& operator=(const Id&) = delete;
    operator hid_t() const { return id_; }

private:
    hid_t id_;
    herr_t (*close_)(hid_t);
};

/// HDF5 and XDMF names of a scalar field type (f32, f64, i32, u8, u32, u64).
struct ScalarType {
    FieldType type;
    hid_t (*h5)(); // the H5T_NATIVE_* ids are run-time values, so they are looked up on use
    const char* xdmf;
    int precision;
};
/// Throws for vector types.
const ScalarType& scalar_type(FieldType t);
inline hid_t native(FieldType t) {
    return scalar_type(t).h5();
}

/// Creates and writes a rows x comps dataset (rank 1 when comps is 1) of scalar type `type`
/// under `loc`: chunked, with a Fletcher32 checksum per chunk (a read of a damaged chunk
/// fails), without object timestamps (identical inputs give byte-identical files). Every call
/// is checked; a failure throws naming `file` and the dataset. With a fill (SnapshotArray's),
/// the values come from it, one chunk at a time, instead of from data.
void write_dataset(hid_t loc, const std::string& name, FieldType type, std::size_t rows,
                   std::size_t comps, const void* data, const std::string& file,
                   const std::function<void(std::size_t, std::size_t, std::byte*)>* fill = nullptr);
/// Writes a scalar double attribute.
void write_attribute(hid_t loc, const std::string& name, double v, const std::string& file);

} // namespace sabo::h5
