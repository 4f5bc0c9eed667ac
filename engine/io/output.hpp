// Output files: atomic whole-file writes, CSV series, run.json, and HDF5 + XDMF particle
// snapshots written by one background writer thread (HDF5 is not thread-safe; the step goes on).
#pragma once
#include "data/field.hpp"

#include <toml++/toml.h>

#include <condition_variable>
#include <deque>
#include <exception>
#include <filesystem>
#include <fstream>
#include <functional>
#include <mutex>
#include <optional>
#include <thread>
#include <tuple>
#include <vector>

namespace sabo {

/// Writes to PATH.tmp, flushes it to the disk (fsync) and renames it over PATH, so readers
/// never see a partial file and a crash leaves the previous one whole. Every write is checked.
void write_file_atomic(const std::filesystem::path& path, const std::string& text);
/// fsync of a written file (and of its directory after a rename); throws naming it.
void sync_file(const std::filesystem::path& path);
/// JSON text of a TOML table (run.json is built as a table).
std::string to_json(const toml::table& t);
/// Peak resident set size of this process in bytes.
std::size_t peak_rss_bytes();

/// A CSV series: a header line with units in the column names, one row per sample, flushed.
class CsvWriter {
public:
    CsvWriter() = default;
    /// digits: significant digits per value (9 keeps a float exactly, 17 a double).
    /// resume_time (a resumed run, Simulation::resumed_at()): an existing file with the same
    /// header keeps its rows up to that time (the first column) and is appended to; rows past
    /// it (written after the checkpoint, before the stop) are dropped.
    CsvWriter(const std::filesystem::path& path, const std::vector<std::string>& columns,
              int digits = 9, std::optional<double> resume_time = std::nullopt);
    void row(const std::vector<double>& values);
    bool is_open() const { return out_.is_open(); }

private:
    std::filesystem::path path_;
    std::ofstream out_;
    std::size_t ncol_ = 0;
    int digits_ = 9;
};

/// One array of a snapshot (or of any HDF5 file of arrays): rows x comps values of `type` in the
/// file. The values are either `data` (owned bytes of `type`) or, when `fill` is set,
/// fill(row0, n, out), which writes rows [row0, row0 + n) as `type` to out: the writer calls it
/// one chunk (about 1 MiB) at a time, so an array can come from another layout or precision
/// (a particle field through a row list) without a copy of the whole array.
using RowFill = std::function<void(std::size_t row0, std::size_t n, std::byte* out)>;
struct SnapshotArray {
    std::string name;
    FieldType type = FieldType::f64; ///< scalar element type (f32, f64, i32, u8, u32, u64)
    std::size_t rows = 0, comps = 1;
    std::vector<std::byte> data;
    RowFill fill;
};

struct Snapshot {
    double time = 0;
    int index = 0;
    std::vector<SnapshotArray> arrays;
};

/// Writes an HDF5 file of arrays (N or N x comps datasets at the root) and a root attribute
/// `time`, atomically (PATH.tmp renamed over PATH). HDF5 is not thread-safe: every HDF5 call
/// in sabo goes through here under one lock, so modules may write their own files (e.g.
/// bonds.h5) from the main thread while the snapshot writer works.
void write_h5_arrays(const std::filesystem::path& path, double time,
                     const std::vector<SnapshotArray>& arrays);

/// An array of rows x comps values of scalar type T (float, double, int32, uint8, uint32,
/// uint64): value(r, k) gives component k of row r. For the files of arrays modules write
/// themselves (bonds.h5, excluded.h5).
template <class T, class F>
SnapshotArray make_array(std::string name, std::size_t rows, std::size_t comps, F value) {
    SnapshotArray a{std::move(name),
                    FieldTypeOf<T>::value,
                    rows,
                    comps,
                    std::vector<std::byte>(rows * comps * sizeof(T)),
                    {}};
    auto* p = reinterpret_cast<T*>(a.data.data());
    for (std::size_t r = 0; r < rows; ++r)
        for (std::size_t k = 0; k < comps; ++k)
            p[r * comps + k] = static_cast<T>(value(r, k));
    return a;
}

/// One set of points in an XDMF file: `rows` points whose position (rows x 3, f64) and
/// attributes are datasets of an HDF5 file `file` (named relative to the .xdmf), with a
/// `connectivity` dataset 0 .. rows - 1 (the Polyvertex topology); optionally at a time.
struct XdmfPoints {
    std::string name;
    std::string file;
    std::size_t rows = 0;
    std::optional<double> time;
    /// name, scalar type, components (3: a vector); "position" and "connectivity" are skipped.
    std::vector<std::tuple<std::string, FieldType, std::size_t>> attributes;
};
/// The XDMF 3 text of point sets (ParaView's reader: "XDMF Reader"): one uniform grid, or, with
/// a collection name, a temporal collection of them.
std::string xdmf_points(const std::vector<XdmfPoints>& sets, const std::string& collection = {});

/// Writes particles_NNNNN.h5 files and keeps particles.xdmf (a temporal collection) current.
/// submit() hands a snapshot (one that owns its values) to the writer thread and returns; at
/// most two wait in the queue. write_now() writes one on the calling thread, after the queued
/// ones: its arrays may read the particle store (their fill), which must not change meanwhile.
class SnapshotWriter {
public:
    explicit SnapshotWriter(std::filesystem::path dir);
    ~SnapshotWriter();
    void submit(Snapshot s);
    void write_now(const Snapshot& s);
    /// Waits for all queued snapshots; rethrows a writer error.
    void flush();
    /// The snapshots written so far, as text (for checkpoints; call after flush()).
    std::string index() const;
    /// A resumed run's writer: takes over a checkpoint's index (the snapshots whose files are
    /// in this directory) and rewrites particles.xdmf to list only those.
    void restore_index(const std::string& text);

private:
    void loop();
    void write(const Snapshot& s);
    void write_xdmf();

    std::filesystem::path dir_;
    std::mutex m_;
    std::condition_variable cv_;
    std::deque<Snapshot> queue_;
    bool stop_ = false, busy_ = false;
    std::exception_ptr error_;
    struct Written {
        double time;
        std::string file;
        std::size_t rows;
        std::vector<std::tuple<std::string, FieldType, std::size_t>> arrays; // name, type, comps
    };
    std::vector<Written> written_;
    std::thread thread_;
};

} // namespace sabo
