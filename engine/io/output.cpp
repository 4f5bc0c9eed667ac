// Output implementation: atomic writes, CSV, JSON, HDF5 snapshots and the XDMF index.
#include "io/output.hpp"

#include "core/error.hpp"

#include "io/h5util.hpp"

#include <fcntl.h>
#include <sys/resource.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <cstdio>
#include <sstream>

namespace sabo {

void sync_file(const std::filesystem::path& path) {
    const int fd = ::open(path.c_str(), O_RDONLY);
    if (fd < 0 || ::fsync(fd) != 0) {
        const int e = errno;
        if (fd >= 0)
            ::close(fd);
        throw Error(path.string() + ": cannot flush to disk: " + std::strerror(e));
    }
    ::close(fd);
}

void write_file_atomic(const std::filesystem::path& path, const std::string& text) {
    const auto tmp = path.string() + ".tmp";
    {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        if (!out)
            throw Error(tmp + ": cannot write");
        out << text;
        out.flush();
        out.close();
        if (!out)
            throw Error(tmp + ": write failed (disk full?)");
    }
    sync_file(tmp);
    std::filesystem::rename(tmp, path);
}

std::string to_json(const toml::table& t) {
    std::ostringstream o;
    o << toml::json_formatter{t} << "\n";
    return o.str();
}

std::size_t peak_rss_bytes() {
    // VmHWM: the high-water mark of this program's own memory. getrusage()'s ru_maxrss is kept
    // across exec, so it would report the peak of the process that started sabo (a Python
    // test driver: 47 MB) when that is larger.
    std::ifstream status("/proc/self/status");
    std::string line;
    while (std::getline(status, line))
        if (line.rfind("VmHWM:", 0) == 0)
            return static_cast<std::size_t>(std::stoull(line.substr(6))) * 1024; // "... kB"
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return static_cast<std::size_t>(u.ru_maxrss) * 1024;
}

CsvWriter::CsvWriter(const std::filesystem::path& path, const std::vector<std::string>& columns,
                     int digits, std::optional<double> resume_time)
    : path_(path), ncol_(columns.size()), digits_(digits) {
    std::string header;
    for (std::size_t i = 0; i < columns.size(); ++i)
        header += (i ? "," : "") + columns[i];
    if (resume_time && std::filesystem::exists(path)) {
        std::ifstream in(path);
        std::string line, kept;
        if (!std::getline(in, line) || line != header)
            throw Error(path.string() + ": its columns are not this run's; cannot resume it");
        kept = line + "\n";
        // Rows are in time order; the first past the checkpoint's time ends what is kept. The
        // time column is printed with `digits` digits, so the checkpoint's time is compared as
        // printed: a row sampled in the checkpoint's own step can read up to half a unit in the
        // last digit later than the exact time, and must be kept (its sample is not repeated).
        char printed[32];
        std::snprintf(printed, sizeof printed, "%.*g", digits_, *resume_time);
        const double limit = std::strtod(printed, nullptr);
        while (std::getline(in, line)) {
            char* end = nullptr;
            const double t = std::strtod(line.c_str(), &end);
            if (end == line.c_str() || t > limit)
                break;
            kept += line + "\n";
        }
        in.close();
        write_file_atomic(path, kept);
        out_.open(path, std::ios::app);
        if (!out_)
            throw Error(path.string() + ": cannot write");
        return;
    }
    out_.open(path, std::ios::trunc);
    if (!out_)
        throw Error(path.string() + ": cannot write");
    out_ << header << "\n";
    out_.flush();
    if (!out_)
        throw Error(path.string() + ": write failed (disk full?)");
}

void CsvWriter::row(const std::vector<double>& v) {
    char buf[32];
    for (std::size_t i = 0; i < v.size(); ++i) {
        std::snprintf(buf, sizeof buf, "%.*g", digits_, v[i]);
        out_ << (i ? "," : "") << buf;
    }
    out_ << "\n";
    out_.flush();
    if (!out_)
        throw Error(path_.string() + ": write failed (disk full?)");
}

namespace h5 {
namespace {
std::mutex& hdf5_mutex() {
    static std::mutex m;
    return m;
}
} // namespace

Lock::Lock() : lock_(hdf5_mutex()) {
    // Before the library's first call: no clean-up at exit. After a failed close (a full disk)
    // HDF5 keeps a half-closed file that its exit handler then crashes on; the process's
    // files are closed by the system anyway, and every successful write closed its own.
    static const bool no_atexit = (H5dont_atexit(), true);
    (void)no_atexit;
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
}

void write_file(const std::filesystem::path& path,
                const std::function<void(hid_t file, const std::string& tmp)>& fill) {
    Lock lock;
    const std::string tmp = path.string() + ".tmp";
    try {
        // H5F_CLOSE_SEMI: a close with an object still open fails instead of leaving the file
        // open, to be written after the rename (a truncated file under the final name).
        Id fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "H5Pcreate failed");
        if (H5Pset_fclose_degree(fapl, H5F_CLOSE_SEMI) < 0)
            throw Error("H5Pset_fclose_degree failed");
        Id file(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl), H5Fclose,
                tmp + ": cannot create HDF5 file (disk full?)");
        fill(file, tmp);
        file.close(tmp + ": cannot close (disk full?)");
        sync_file(tmp);
    } catch (...) {
        std::error_code ec;
        std::filesystem::remove(tmp, ec);
        throw;
    }
    std::filesystem::rename(tmp, path);
    sync_file(path.parent_path().empty() ? std::filesystem::path(".") : path.parent_path());
}

const ScalarType& scalar_type(FieldType t) {
    static const ScalarType kScalarTypes[] = {
        {FieldType::f32, [] { return H5T_NATIVE_FLOAT; }, "Float", 4},
        {FieldType::f64, [] { return H5T_NATIVE_DOUBLE; }, "Float", 8},
        {FieldType::i32, [] { return H5T_NATIVE_INT32; }, "Int", 4},
        {FieldType::u8, [] { return H5T_NATIVE_UINT8; }, "UChar", 1},
        {FieldType::u32, [] { return H5T_NATIVE_UINT32; }, "UInt", 4},
        {FieldType::u64, [] { return H5T_NATIVE_UINT64; }, "UInt", 8},
    };
    for (const auto& s : kScalarTypes)
        if (s.type == t)
            return s;
    throw Error(std::string("HDF5 arrays must be scalar typed, got ") + field_type_name(t));
}

void write_dataset(hid_t loc, const std::string& name, FieldType type, std::size_t rows,
                   std::size_t comps, const void* data, const std::string& file,
                   const std::function<void(std::size_t, std::size_t, std::byte*)>* fill) {
    hsize_t dims[2] = {rows, comps};
    const int rank = comps == 1 ? 1 : 2;
    Id sp(H5Screate_simple(rank, dims, nullptr), H5Sclose, "H5Screate_simple failed");
    Id dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, "H5Pcreate failed");
    if (H5Pset_obj_track_times(dcpl, false) < 0)
        throw Error("H5Pset_obj_track_times failed");
    // Chunks of about 256 KiB (whole rows): the write's buffers (a chunk of ours, a chunk of
    // the checksum filter's) stay small beside the particle fields (with 1 MiB chunks they
    // raised the benchmark dam break's peak by 2 MB). An empty dataset stays contiguous (it has
    // no data to checksum, and a chunk may not exceed a fixed zero extent).
    const std::size_t row_bytes = comps * H5Tget_size(native(type));
    const std::size_t chunk_rows =
        rows > 0 ? std::clamp<std::size_t>((1u << 18) / row_bytes, 1, rows) : 0;
    if (rows > 0) {
        hsize_t chunk[2] = {chunk_rows, comps};
        if (H5Pset_chunk(dcpl, rank, chunk) < 0 || H5Pset_fletcher32(dcpl) < 0)
            throw Error(file + ": cannot set the chunking and checksum of dataset " + name);
    }
    Id ds(H5Dcreate2(loc, name.c_str(), native(type), sp, H5P_DEFAULT, dcpl, H5P_DEFAULT), H5Dclose,
          file + ": cannot create dataset " + name);
    if (rows == 0)
        return;
    if (!fill || !*fill) {
        if (H5Dwrite(ds, native(type), H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0)
            throw Error(file + ": cannot write dataset " + name + " (disk full?)");
        return;
    }
    // From fill(), one chunk at a time: each chunk is written (and checksummed) once, and the
    // only buffer is one chunk.
    std::vector<std::byte> buf(chunk_rows * row_bytes);
    for (std::size_t r0 = 0; r0 < rows; r0 += chunk_rows) {
        const std::size_t n = std::min(chunk_rows, rows - r0);
        (*fill)(r0, n, buf.data());
        hsize_t start[2] = {r0, 0}, count[2] = {n, comps};
        Id mem(H5Screate_simple(rank, count, nullptr), H5Sclose, "H5Screate_simple failed");
        if (H5Sselect_hyperslab(sp, H5S_SELECT_SET, start, nullptr, count, nullptr) < 0)
            throw Error("H5Sselect_hyperslab failed");
        if (H5Dwrite(ds, native(type), mem, sp, H5P_DEFAULT, buf.data()) < 0)
            throw Error(file + ": cannot write dataset " + name + " (disk full?)");
    }
}

void write_attribute(hid_t loc, const std::string& name, double v, const std::string& file) {
    Id sp(H5Screate(H5S_SCALAR), H5Sclose, "H5Screate failed");
    Id at(H5Acreate2(loc, name.c_str(), H5T_NATIVE_DOUBLE, sp, H5P_DEFAULT, H5P_DEFAULT), H5Aclose,
          file + ": cannot create attribute " + name);
    if (H5Awrite(at, H5T_NATIVE_DOUBLE, &v) < 0)
        throw Error(file + ": cannot write attribute " + name);
}
} // namespace h5

extern const char* const kParaviewScript; // scripts/open_in_paraview.py, compiled in

SnapshotWriter::SnapshotWriter(std::filesystem::path dir) : dir_(std::move(dir)) {
    // The viewer of these snapshots, beside them: `pvpython open_in_paraview.py`.
    write_file_atomic(dir_ / "open_in_paraview.py", kParaviewScript);
    thread_ = std::thread([this] { loop(); });
}

SnapshotWriter::~SnapshotWriter() {
    {
        std::lock_guard l(m_);
        stop_ = true;
    }
    cv_.notify_all();
    thread_.join();
}

void SnapshotWriter::submit(Snapshot s) {
    std::unique_lock l(m_);
    cv_.wait(l, [&] { return queue_.size() < 2 || error_; });
    if (error_)
        std::rethrow_exception(error_);
    queue_.push_back(std::move(s));
    cv_.notify_all();
}

void SnapshotWriter::write_now(const Snapshot& s) {
    flush(); // the queued snapshots first: the index keeps the order of the times
    write(s);
}

void SnapshotWriter::flush() {
    std::unique_lock l(m_);
    cv_.wait(l, [&] { return (queue_.empty() && !busy_) || error_; });
    if (error_)
        std::rethrow_exception(error_);
}

void SnapshotWriter::loop() {
    while (true) {
        Snapshot s;
        {
            std::unique_lock l(m_);
            cv_.wait(l, [&] { return stop_ || !queue_.empty(); });
            if (queue_.empty())
                return;
            s = std::move(queue_.front());
            queue_.pop_front();
            busy_ = true;
        }
        try {
            write(s);
        } catch (...) {
            std::lock_guard l(m_);
            error_ = std::current_exception();
        }
        {
            std::lock_guard l(m_);
            busy_ = false;
        }
        cv_.notify_all();
    }
}

void write_h5_arrays(const std::filesystem::path& path, double time,
                     const std::vector<SnapshotArray>& arrays) {
    h5::write_file(path, [&](hid_t file, const std::string& tmp) {
        h5::write_attribute(file, "time", time, tmp);
        for (const auto& a : arrays)
            h5::write_dataset(file, a.name, a.type, a.rows, a.comps, a.data.data(), tmp, &a.fill);
    });
}

void SnapshotWriter::write(const Snapshot& s) {
    char name[64];
    std::snprintf(name, sizeof name, "particles_%05d.h5", s.index);
    write_h5_arrays(dir_ / name, s.time, s.arrays);
    Written w{s.time, name, 0, {}};
    for (const auto& a : s.arrays) {
        w.rows = a.rows;
        w.arrays.emplace_back(a.name, a.type, a.comps);
    }
    written_.push_back(std::move(w));
    write_xdmf();
}

std::string SnapshotWriter::index() const {
    // One line per snapshot: time, file, rows, then name:type:comps per array (dataset names
    // have no spaces or colons).
    std::ostringstream o;
    for (const auto& w : written_) {
        char t[40];
        std::snprintf(t, sizeof t, "%.17g", w.time);
        o << t << ' ' << w.file << ' ' << w.rows;
        for (const auto& [name, type, comps] : w.arrays)
            o << ' ' << name << ':' << static_cast<int>(type) << ':' << comps;
        o << '\n';
    }
    return o.str();
}

void SnapshotWriter::restore_index(const std::string& text) {
    std::istringstream in(text);
    std::string line;
    written_.clear();
    while (std::getline(in, line)) {
        std::istringstream l(line);
        Written w{};
        if (!(l >> w.time >> w.file >> w.rows))
            throw Error("checkpoint: bad snapshot index line '" + line + "'");
        std::string a;
        while (l >> a) {
            const auto c1 = a.find(':'), c2 = a.rfind(':');
            if (c1 == std::string::npos || c2 == c1)
                throw Error("checkpoint: bad snapshot index entry '" + a + "'");
            w.arrays.emplace_back(a.substr(0, c1),
                                  static_cast<FieldType>(std::stoi(a.substr(c1 + 1, c2 - c1 - 1))),
                                  std::stoul(a.substr(c2 + 1)));
        }
        if (std::filesystem::exists(dir_ / w.file))
            written_.push_back(std::move(w));
    }
    write_xdmf();
}

std::string xdmf_points(const std::vector<XdmfPoints>& sets, const std::string& collection) {
    std::ostringstream o;
    o << "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n <Domain>\n";
    const std::string in = collection.empty() ? "  " : "   "; // a grid's indentation
    if (!collection.empty())
        o << "  <Grid Name=\"" << collection
          << "\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
    for (const auto& w : sets) {
        o << in << "<Grid Name=\"" << w.name << "\" GridType=\"Uniform\">\n";
        if (w.time) {
            char t[40];
            std::snprintf(t, sizeof t, "%.17g", *w.time); // the .h5 attribute exactly
            o << in << " <Time Value=\"" << t << "\"/>\n";
        }
        o << in << " <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << w.rows
          << "\" NodesPerElement=\"1\">\n"
          << in << "  <DataItem Dimensions=\"" << w.rows
          << "\" NumberType=\"Int\" Precision=\"4\" Format=\"HDF\">" << w.file
          << ":/connectivity</DataItem>\n"
          << in << " </Topology>\n"
          << in << " <Geometry GeometryType=\"XYZ\">\n"
          << in << "  <DataItem Dimensions=\"" << w.rows
          << " 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">" << w.file
          << ":/position</DataItem>\n"
          << in << " </Geometry>\n";
        for (const auto& [name, type, comps] : w.attributes) {
            if (name == "position" || name == "connectivity")
                continue;
            const auto& st = h5::scalar_type(type);
            o << in << " <Attribute Name=\"" << name << "\" AttributeType=\""
              << (comps == 3 ? "Vector" : "Scalar") << "\" Center=\"Node\">\n"
              << in << "  <DataItem Dimensions=\"" << w.rows;
            if (comps > 1)
                o << " " << comps;
            o << "\" NumberType=\"" << st.xdmf << "\" Precision=\"" << st.precision
              << "\" Format=\"HDF\">" << w.file << ":/" << name << "</DataItem>\n"
              << in << " </Attribute>\n";
        }
        o << in << "</Grid>\n";
    }
    if (!collection.empty())
        o << "  </Grid>\n";
    o << " </Domain>\n</Xdmf>\n";
    return o.str();
}

void SnapshotWriter::write_xdmf() {
    std::vector<XdmfPoints> sets;
    for (const auto& w : written_)
        sets.push_back({w.file, w.file, w.rows, w.time, w.arrays});
    write_file_atomic(dir_ / "particles.xdmf", xdmf_points(sets, "particles"));
}

} // namespace sabo
