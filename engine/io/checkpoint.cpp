// Checkpoint files: writing (atomic, checksummed) and reading (every checksum verified).
#include "io/checkpoint.hpp"

#include "io/h5util.hpp"
#include "io/output.hpp"

#include <array>

namespace sabo {

void StateWriter::put_bytes(const std::string& key, std::size_t element_size, const void* p,
                            std::size_t n) {
    StateItem& it = items_[key];
    it.element_size = element_size;
    it.bytes.resize(n);
    if (n)
        std::memcpy(it.bytes.data(), p, n);
}

void StateReader::fail(const std::string& key, const std::string& why) const {
    throw Error(file_ + ": state '" + owner_ + "/" + key + "' " + why);
}

const StateItem& StateReader::item(const std::string& key, std::size_t element_size) const {
    auto it = items_.find(key);
    if (it == items_.end())
        fail(key, "is missing (a checkpoint of another case, module set or version?)");
    if (it->second.element_size != element_size || it->second.bytes.size() % element_size != 0)
        fail(key, "has elements of " + std::to_string(it->second.element_size) +
                      " bytes, this build's are " + std::to_string(element_size) +
                      " (a checkpoint of another build?)");
    return it->second;
}

namespace {

/// Scalar type and component count of a field type as stored.
std::pair<FieldType, std::size_t> stored_as(FieldType t) {
    if (t == FieldType::vec3f)
        return {FieldType::f32, 3};
    if (t == FieldType::vec3d)
        return {FieldType::f64, 3};
    return {t, 1};
}

/// The field type of a dataset's scalar type and shape, if it is one.
bool field_type_of(hid_t ds, FieldType& out, std::size_t& rows) {
    h5::Id type(H5Dget_type(ds), H5Tclose, "H5Dget_type failed");
    h5::Id sp(H5Dget_space(ds), H5Sclose, "H5Dget_space failed");
    const int rank = H5Sget_simple_extent_ndims(sp);
    if (rank < 1 || rank > 2)
        return false;
    std::array<hsize_t, 2> dims{0, 1};
    H5Sget_simple_extent_dims(sp, dims.data(), nullptr);
    rows = dims[0];
    for (FieldType t : {FieldType::f32, FieldType::f64, FieldType::i32, FieldType::u8,
                        FieldType::u32, FieldType::u64}) {
        if (H5Tequal(type, h5::native(t)) <= 0)
            continue;
        if (rank == 1) {
            out = t;
            return true;
        }
        if (dims[1] == 3 && (t == FieldType::f32 || t == FieldType::f64)) {
            out = t == FieldType::f32 ? FieldType::vec3f : FieldType::vec3d;
            return true;
        }
    }
    return false;
}

/// Names of the links in a group, in name order.
std::vector<std::string> members(hid_t g) {
    H5G_info_t info{};
    if (H5Gget_info(g, &info) < 0)
        throw Error("H5Gget_info failed");
    std::vector<std::string> names;
    for (hsize_t i = 0; i < info.nlinks; ++i) {
        const ssize_t n =
            H5Lget_name_by_idx(g, ".", H5_INDEX_NAME, H5_ITER_INC, i, nullptr, 0, H5P_DEFAULT);
        if (n < 0)
            throw Error("H5Lget_name_by_idx failed");
        std::string s(std::size_t(n), '\0');
        H5Lget_name_by_idx(g, ".", H5_INDEX_NAME, H5_ITER_INC, i, s.data(), s.size() + 1,
                           H5P_DEFAULT);
        names.push_back(std::move(s));
    }
    return names;
}

/// Reads a whole dataset into bytes (HDF5 verifies each chunk's Fletcher32 checksum).
void read_all(hid_t ds, hid_t mem_type, std::vector<std::byte>& bytes, const std::string& file,
              const std::string& name) {
    if (bytes.empty())
        return;
    if (H5Dread(ds, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, bytes.data()) < 0)
        throw Error(file + ": dataset " + name +
                    " cannot be read or fails its checksum: the checkpoint is damaged");
}

} // namespace

void write_checkpoint(const std::filesystem::path& path, const CheckpointData& data) {
    h5::write_file(path, [&](hid_t file, const std::string& tmp) {
        h5::write_attribute(file, "time", data.time, tmp);
        {
            h5::Id g(H5Gcreate2(file, "fields", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
                     tmp + ": cannot create group fields");
            for (const auto& f : data.fields) {
                const auto [scalar, comps] = stored_as(f.type);
                h5::write_dataset(g, f.name, scalar, f.rows, comps, f.data, tmp);
            }
        }
        h5::Id st(H5Gcreate2(file, "state", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
                  tmp + ": cannot create group state");
        for (const auto& [owner, w] : data.state) {
            h5::Id g(H5Gcreate2(st, owner.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
                     tmp + ": cannot create group state/" + owner);
            for (const auto& [key, item] : w.items()) {
                h5::write_dataset(g, key, FieldType::u8, item.bytes.size(), 1, item.bytes.data(),
                                  tmp);
                h5::Id ds(H5Dopen2(g, key.c_str(), H5P_DEFAULT), H5Dclose,
                          tmp + ": cannot reopen dataset " + key);
                h5::write_attribute(ds, "element_size", double(item.element_size), tmp);
            }
        }
    }); // the groups close at the end of fill, before the file
}

LoadedCheckpoint read_checkpoint(const std::filesystem::path& path) {
    const std::string file = path.string();
    if (!std::filesystem::exists(path))
        throw Error(file + ": no such checkpoint");
    h5::Lock lock;
    h5::Id f(H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose,
             file + ": not a readable HDF5 file (truncated or damaged?)");
    if (H5Lexists(f, "fields", H5P_DEFAULT) <= 0 || H5Lexists(f, "state", H5P_DEFAULT) <= 0)
        throw Error(file + ": not a sabo checkpoint (no /fields and /state groups)");
    LoadedCheckpoint out;
    {
        h5::Id g(H5Gopen2(f, "fields", H5P_DEFAULT), H5Gclose, file + ": cannot open /fields");
        for (const auto& name : members(g)) {
            h5::Id ds(H5Dopen2(g, name.c_str(), H5P_DEFAULT), H5Dclose,
                      file + ": cannot open /fields/" + name + " (damaged?)");
            FieldImage img;
            img.name = name;
            if (!field_type_of(ds, img.type, img.rows))
                throw Error(file + ": /fields/" + name + " has a type or shape no field has");
            img.bytes.resize(img.rows * field_type_size(img.type));
            read_all(ds, h5::native(stored_as(img.type).first), img.bytes, file, "/fields/" + name);
            out.fields.push_back(std::move(img));
        }
    }
    h5::Id st(H5Gopen2(f, "state", H5P_DEFAULT), H5Gclose, file + ": cannot open /state");
    for (const auto& owner : members(st)) {
        h5::Id g(H5Gopen2(st, owner.c_str(), H5P_DEFAULT), H5Gclose,
                 file + ": cannot open /state/" + owner);
        auto& items = out.state[owner];
        for (const auto& key : members(g)) {
            const std::string where = "/state/" + owner + "/" + key;
            h5::Id ds(H5Dopen2(g, key.c_str(), H5P_DEFAULT), H5Dclose,
                      file + ": cannot open " + where + " (damaged?)");
            FieldType t{};
            std::size_t rows = 0;
            if (!field_type_of(ds, t, rows) || t != FieldType::u8)
                throw Error(file + ": " + where + " is not a byte array");
            StateItem item;
            double es = 0;
            {
                h5::Id at(H5Aopen(ds, "element_size", H5P_DEFAULT), H5Aclose,
                          file + ": " + where + " has no element_size");
                if (H5Aread(at, H5T_NATIVE_DOUBLE, &es) < 0 || !(es >= 1))
                    throw Error(file + ": " + where + " has a bad element_size");
            }
            item.element_size = static_cast<std::size_t>(es);
            item.bytes.resize(rows);
            read_all(ds, H5T_NATIVE_UINT8, item.bytes, file, where);
            items.emplace(key, std::move(item));
        }
    }
    return out;
}

} // namespace sabo
