// Output implementation: atomic writes, CSV, JSON, HDF5 snapshots and the XDMF index.
#include "io/output.hpp"

#include "core/error.hpp"

#include <hdf5.h>
#include <sys/resource.h>

#include <cstdio>
#include <sstream>

namespace sabo {

void write_file_atomic(const std::filesystem::path& path, const std::string& text) {
    const auto tmp = path.string() + ".tmp";
    {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        if (!out)
            throw Error(tmp + ": cannot write");
        out << text;
        out.flush();
        if (!out)
            throw Error(tmp + ": write failed");
    }
    std::filesystem::rename(tmp, path);
}

std::string to_json(const toml::table& t) {
    std::ostringstream o;
    o << toml::json_formatter{t} << "\n";
    return o.str();
}

std::size_t peak_rss_bytes() {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return static_cast<std::size_t>(u.ru_maxrss) * 1024;
}

CsvWriter::CsvWriter(const std::filesystem::path& path, const std::vector<std::string>& columns,
                     int digits)
    : out_(path, std::ios::trunc), ncol_(columns.size()), digits_(digits) {
    if (!out_)
        throw Error(path.string() + ": cannot write");
    for (std::size_t i = 0; i < columns.size(); ++i)
        out_ << (i ? "," : "") << columns[i];
    out_ << "\n";
    out_.flush();
}

void CsvWriter::row(const std::vector<double>& v) {
    char buf[32];
    for (std::size_t i = 0; i < v.size(); ++i) {
        std::snprintf(buf, sizeof buf, "%.*g", digits_, v[i]);
        out_ << (i ? "," : "") << buf;
    }
    out_ << "\n";
    out_.flush();
}

namespace {
/// HDF5 and XDMF names of the scalar types snapshots store.
struct ScalarType {
    FieldType type;
    hid_t (*h5)(); // the H5T_NATIVE_* ids are run-time values, so they are looked up on use
    const char* xdmf;
    int precision;
};
const ScalarType kScalarTypes[] = {
    {FieldType::f32, [] { return H5T_NATIVE_FLOAT; }, "Float", 4},
    {FieldType::f64, [] { return H5T_NATIVE_DOUBLE; }, "Float", 8},
    {FieldType::i32, [] { return H5T_NATIVE_INT32; }, "Int", 4},
    {FieldType::u8, [] { return H5T_NATIVE_UINT8; }, "UChar", 1},
    {FieldType::u32, [] { return H5T_NATIVE_UINT32; }, "UInt", 4},
    {FieldType::u64, [] { return H5T_NATIVE_UINT64; }, "UInt", 8},
};
const ScalarType& scalar_type(FieldType t) {
    for (const auto& s : kScalarTypes)
        if (s.type == t)
            return s;
    throw Error(std::string("snapshot arrays must be scalar typed, got ") + field_type_name(t));
}
hid_t h5_type(FieldType t) {
    return scalar_type(t).h5();
}
} // namespace

SnapshotWriter::SnapshotWriter(std::filesystem::path dir) : dir_(std::move(dir)) {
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

namespace {
/// Closes an HDF5 id on scope exit; a negative id (a failed create) throws naming what failed.
class H5Id {
public:
    H5Id(hid_t id, herr_t (*close)(hid_t), const std::string& what) : id_(id), close_(close) {
        if (id_ < 0)
            throw Error(what);
    }
    ~H5Id() { close_(id_); }
    H5Id(const H5Id&) = delete;
    H5Id& operator=(const H5Id&) = delete;
    operator hid_t() const { return id_; }

private:
    hid_t id_;
    herr_t (*close_)(hid_t);
};
} // namespace

void write_h5_arrays(const std::filesystem::path& path, double time,
                     const std::vector<SnapshotArray>& arrays) {
    static std::mutex hdf5;
    std::lock_guard lock(hdf5);
    const auto tmp = path.string() + ".tmp";
    try {
        H5Id file(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose,
                  tmp + ": cannot create HDF5 file");
        // No object timestamps: identical inputs give byte-identical files.
        H5Id dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, "H5Pcreate failed");
        H5Pset_obj_track_times(dcpl, false);
        {
            H5Id sp(H5Screate(H5S_SCALAR), H5Sclose, "H5Screate failed");
            H5Id at(H5Acreate2(file, "time", H5T_NATIVE_DOUBLE, sp, H5P_DEFAULT, H5P_DEFAULT),
                    H5Aclose, tmp + ": cannot create attribute time");
            if (H5Awrite(at, H5T_NATIVE_DOUBLE, &time) < 0)
                throw Error(tmp + ": cannot write attribute time");
        }
        for (const auto& a : arrays) {
            hsize_t dims[2] = {a.rows, a.comps};
            H5Id sp(H5Screate_simple(a.comps == 1 ? 1 : 2, dims, nullptr), H5Sclose,
                    "H5Screate_simple failed");
            H5Id ds(H5Dcreate2(file, a.name.c_str(), h5_type(a.type), sp, H5P_DEFAULT, dcpl,
                               H5P_DEFAULT),
                    H5Dclose, tmp + ": cannot create dataset " + a.name);
            if (a.rows > 0 &&
                H5Dwrite(ds, h5_type(a.type), H5S_ALL, H5S_ALL, H5P_DEFAULT, a.data.data()) < 0)
                throw Error(tmp + ": cannot write dataset " + a.name);
        }
    } catch (...) {
        std::error_code ec;
        std::filesystem::remove(tmp, ec);
        throw;
    }
    std::filesystem::rename(tmp, path);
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

void SnapshotWriter::write_xdmf() {
    std::ostringstream o;
    o << "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n <Domain>\n"
         "  <Grid Name=\"particles\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
    for (const auto& w : written_) {
        char t[40];
        std::snprintf(t, sizeof t, "%.9g", w.time);
        o << "   <Grid Name=\"" << w.file << "\" GridType=\"Uniform\">\n"
          << "    <Time Value=\"" << t << "\"/>\n"
          << "    <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << w.rows
          << "\" NodesPerElement=\"1\">\n"
          << "     <DataItem Dimensions=\"" << w.rows
          << "\" NumberType=\"Int\" Precision=\"4\" Format=\"HDF\">" << w.file
          << ":/connectivity</DataItem>\n    </Topology>\n"
          << "    <Geometry GeometryType=\"XYZ\">\n     <DataItem Dimensions=\"" << w.rows
          << " 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">" << w.file
          << ":/position</DataItem>\n    </Geometry>\n";
        for (const auto& [name, type, comps] : w.arrays) {
            if (name == "position" || name == "connectivity")
                continue;
            const auto& st = scalar_type(type);
            const char* nt = st.xdmf;
            const int prec = st.precision;
            o << "    <Attribute Name=\"" << name << "\" AttributeType=\""
              << (comps == 3 ? "Vector" : "Scalar")
              << "\" Center=\"Node\">\n     <DataItem Dimensions=\"" << w.rows;
            if (comps > 1)
                o << " " << comps;
            o << "\" NumberType=\"" << nt << "\" Precision=\"" << prec << "\" Format=\"HDF\">"
              << w.file << ":/" << name << "</DataItem>\n    </Attribute>\n";
        }
        o << "   </Grid>\n";
    }
    o << "  </Grid>\n </Domain>\n</Xdmf>\n";
    write_file_atomic(dir_ / "particles.xdmf", o.str());
}

} // namespace sabo
