// Triangle meshes: STL / OBJ reading and inside tests (see mesh.hpp).
#include "io/mesh.hpp"

#include "core/error.hpp"
#include "core/log.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>

namespace sabo {

namespace {

std::string read_all(const std::filesystem::path& file) {
    std::ifstream in(file, std::ios::binary);
    if (!in)
        throw Error(file.string() + ": cannot open the mesh file");
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

double number(const std::string& word, const std::string& where) {
    char* end = nullptr;
    const double v = std::strtod(word.c_str(), &end);
    if (word.empty() || end != word.c_str() + word.size() || !std::isfinite(v))
        throw Error(where + ": '" + word + "' is not a number");
    return v;
}

/// Binary STL: an 80-byte header, a uint32 triangle count, then 50 bytes per triangle (normal,
/// three vertices as float32, a uint16 attribute). Recognised by its size, since an ASCII
/// header word "solid" is common in binary files too.
bool is_binary_stl(const std::string& data) {
    if (data.size() < 84)
        return false;
    std::uint32_t n = 0;
    std::memcpy(&n, data.data() + 80, 4);
    return data.size() == 84 + 50 * std::uint64_t(n);
}

std::vector<TriMesh::Triangle> read_binary_stl(const std::string& data) {
    std::uint32_t n = 0;
    std::memcpy(&n, data.data() + 80, 4);
    std::vector<TriMesh::Triangle> t(n);
    for (std::uint32_t i = 0; i < n; ++i)
        for (int v = 0; v < 3; ++v) {
            float xyz[3];
            std::memcpy(xyz, data.data() + 84 + 50 * std::size_t(i) + 12 * (v + 1), 12);
            t[i][v] = Vec3d(xyz[0], xyz[1], xyz[2]);
        }
    return t;
}

std::vector<TriMesh::Triangle> read_ascii_stl(const std::string& data, const std::string& name) {
    std::istringstream in(data);
    std::string word;
    if (!(in >> word) || word != "solid")
        throw Error(name + ": neither a binary STL (its size does not match its triangle count) "
                           "nor an ASCII one (it does not start with 'solid')");
    std::vector<TriMesh::Triangle> t;
    std::vector<Vec3d> facet;
    long line_vertices = 0;
    while (in >> word) {
        if (word == "vertex") {
            Vec3d v;
            for (int a = 0; a < 3; ++a) {
                std::string w;
                if (!(in >> w))
                    throw Error(name + ": the file ends inside a vertex");
                v[a] = number(w, name + ": vertex " + std::to_string(line_vertices + 1));
            }
            facet.push_back(v);
            ++line_vertices;
        } else if (word == "endfacet") {
            if (facet.size() != 3)
                throw Error(name + ": facet " + std::to_string(t.size() + 1) + " has " +
                            std::to_string(facet.size()) + " vertices, not 3");
            t.push_back({facet[0], facet[1], facet[2]});
            facet.clear();
        }
    }
    return t;
}

/// OBJ: "v x y z" vertices and "f i j k ..." faces (1-based, negative from the end, "i/t/n"
/// forms allowed); a polygon becomes a fan of triangles. Other records are ignored.
std::vector<TriMesh::Triangle> read_obj(const std::string& data, const std::string& name) {
    std::istringstream in(data);
    std::string line;
    std::vector<Vec3d> v;
    std::vector<TriMesh::Triangle> t;
    long ln = 0;
    while (std::getline(in, line)) {
        ++ln;
        std::istringstream ls(line);
        std::string tag;
        if (!(ls >> tag) || tag[0] == '#')
            continue;
        const std::string where = name + ":" + std::to_string(ln);
        if (tag == "v") {
            Vec3d x;
            for (int a = 0; a < 3; ++a) {
                std::string w;
                if (!(ls >> w))
                    throw Error(where + ": a vertex needs 3 coordinates");
                x[a] = number(w, where);
            }
            v.push_back(x);
        } else if (tag == "f") {
            std::vector<long> idx;
            std::string w;
            while (ls >> w) {
                const std::string first = w.substr(0, w.find('/'));
                char* end = nullptr;
                const long i = std::strtol(first.c_str(), &end, 10);
                if (first.empty() || *end != '\0' || i == 0)
                    throw Error(where + ": '" + w + "' is not a vertex index");
                const long k = i > 0 ? i - 1 : long(v.size()) + i;
                if (k < 0 || k >= long(v.size()))
                    throw Error(where + ": vertex " + std::to_string(i) + " is not defined (" +
                                std::to_string(v.size()) + " so far)");
                idx.push_back(k);
            }
            if (idx.size() < 3)
                throw Error(where + ": a face needs at least 3 vertices");
            for (std::size_t k = 1; k + 1 < idx.size(); ++k)
                t.push_back({v[idx[0]], v[idx[k]], v[idx[k + 1]]});
        }
    }
    return t;
}

/// Closest point of triangle (a, b, c) to p (Ericson, Real-Time Collision Detection, 5.1.5).
Vec3d closest_on_triangle(const Vec3d& p, const Vec3d& a, const Vec3d& b, const Vec3d& c) {
    const Vec3d ab = b - a, ac = c - a, ap = p - a;
    const double d1 = ab.dot(ap), d2 = ac.dot(ap);
    if (d1 <= 0 && d2 <= 0)
        return a;
    const Vec3d bp = p - b;
    const double d3 = ab.dot(bp), d4 = ac.dot(bp);
    if (d3 >= 0 && d4 <= d3)
        return b;
    const double vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0)
        return a + d1 / (d1 - d3) * ab;
    const Vec3d cp = p - c;
    const double d5 = ab.dot(cp), d6 = ac.dot(cp);
    if (d6 >= 0 && d5 <= d6)
        return c;
    const double vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0)
        return a + d2 / (d2 - d6) * ac;
    const double va = d3 * d6 - d5 * d4;
    if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
        return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b);
    const double denom = 1 / (va + vb + vc);
    return a + ab * (vb * denom) + ac * (vc * denom);
}

} // namespace

TriMesh TriMesh::load(const std::filesystem::path& file, double scale, const Vec3d& shift) {
    const std::string name = file.string();
    const std::string data = read_all(file);
    std::string ext = file.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    std::vector<Triangle> t;
    if (ext == ".stl")
        t = is_binary_stl(data) ? read_binary_stl(data) : read_ascii_stl(data, name);
    else if (ext == ".obj")
        t = read_obj(data, name);
    else
        throw Error(name + ": unknown mesh format '" + ext + "' (expected .stl or .obj)");
    for (auto& tri : t)
        for (auto& v : tri) {
            if (!v.allFinite())
                throw Error(name + ": a vertex is not finite");
            v = scale * v + shift;
        }
    return from(std::move(t), name);
}

TriMesh TriMesh::from(std::vector<Triangle> triangles, const std::string& name) {
    TriMesh m;
    m.name_ = name;
    // Degenerate triangles (no area) bound nothing.
    for (auto& t : triangles)
        if ((t[1] - t[0]).cross(t[2] - t[0]).squaredNorm() > 0)
            m.tri_.push_back(t);
    if (m.tri_.empty())
        throw Error(name + ": the mesh has no triangle with an area");
    m.lo_ = m.hi_ = m.tri_[0][0];
    for (const auto& t : m.tri_)
        for (const auto& v : t) {
            m.lo_ = m.lo_.cwiseMin(v);
            m.hi_ = m.hi_.cwiseMax(v);
        }
    // Closed: every edge is shared by an even number of triangles (two, on a manifold), its
    // ends compared on a grid of 1e-9 of the mesh's size (a CAD export may round a shared
    // vertex differently in its triangles).
    const double q = 1e-9 * std::max((m.hi_ - m.lo_).norm(), 1e-300);
    auto key = [q](const Vec3d& a, const Vec3d& b) {
        std::array<long long, 6> k;
        for (int i = 0; i < 3; ++i) {
            k[i] = std::llround(a[i] / q);
            k[i + 3] = std::llround(b[i] / q);
        }
        if (std::lexicographical_compare(k.begin() + 3, k.end(), k.begin(), k.begin() + 3))
            std::rotate(k.begin(), k.begin() + 3, k.end());
        return k;
    };
    std::map<std::array<long long, 6>, int> edges;
    for (const auto& t : m.tri_)
        for (int e = 0; e < 3; ++e)
            ++edges[key(t[e], t[(e + 1) % 3])];
    long open = 0;
    Vec3d at = Vec3d::Zero();
    for (const auto& [k, n] : edges)
        if (n % 2) {
            if (!open)
                at = q * Vec3d(double(k[0]), double(k[1]), double(k[2]));
            ++open;
        }
    if (open) {
        char buf[320];
        std::snprintf(buf, sizeof buf,
                      ": the surface is not closed: %ld open edges (one at %.6g, %.6g, %.6g); the "
                      "inside of a mesh is defined only for a closed one",
                      open, at[0], at[1], at[2]);
        throw Error(name + buf);
    }
    m.index();
    return m;
}

void TriMesh::index() {
    const double n = double(tri_.size());
    const Vec3d size = (hi_ - lo_).cwiseMax(1e-12 * (hi_ - lo_).norm());
    // (y, z) bins: about one triangle shadow per bin on a surface of n triangles.
    ny_ = nz_ = std::clamp(static_cast<long>(std::ceil(std::sqrt(n))), 1L, 1024L);
    cy_ = size[1] / double(ny_);
    cz_ = size[2] / double(nz_);
    yz_.assign(std::size_t(ny_ * nz_), {});
    auto bin = [](double v, double lo, double c, long n) {
        return std::clamp(static_cast<long>(std::floor((v - lo) / c)), 0L, n - 1);
    };
    for (std::uint32_t i = 0; i < tri_.size(); ++i) {
        const auto& t = tri_[i];
        const Vec3d a = t[0].cwiseMin(t[1]).cwiseMin(t[2]);
        const Vec3d b = t[0].cwiseMax(t[1]).cwiseMax(t[2]);
        for (long iz = bin(a[2], lo_[2], cz_, nz_); iz <= bin(b[2], lo_[2], cz_, nz_); ++iz)
            for (long iy = bin(a[1], lo_[1], cy_, ny_); iy <= bin(b[1], lo_[1], cy_, ny_); ++iy)
                yz_[std::size_t(iz * ny_ + iy)].push_back(i);
    }
    // 3-D bins for distance(): cubes of about the mean triangle's extent.
    double extent = 0;
    for (const auto& t : tri_)
        extent +=
            (t[0].cwiseMax(t[1]).cwiseMax(t[2]) - t[0].cwiseMin(t[1]).cwiseMin(t[2])).maxCoeff();
    c3_ = std::max(extent / n, size.maxCoeff() / 256);
    for (int a = 0; a < 3; ++a)
        n3_[a] = std::max(1L, static_cast<long>(std::ceil(size[a] / c3_)));
    xyz_.assign(std::size_t(n3_[0] * n3_[1] * n3_[2]), {});
    for (std::uint32_t i = 0; i < tri_.size(); ++i) {
        const auto& t = tri_[i];
        const Vec3d a = t[0].cwiseMin(t[1]).cwiseMin(t[2]);
        const Vec3d b = t[0].cwiseMax(t[1]).cwiseMax(t[2]);
        std::array<long, 3> i0, i1;
        for (int d = 0; d < 3; ++d) {
            i0[d] = bin(a[d], lo_[d], c3_, n3_[d]);
            i1[d] = bin(b[d], lo_[d], c3_, n3_[d]);
        }
        for (long z = i0[2]; z <= i1[2]; ++z)
            for (long y = i0[1]; y <= i1[1]; ++y)
                for (long x = i0[0]; x <= i1[0]; ++x)
                    xyz_[std::size_t((z * n3_[1] + y) * n3_[0] + x)].push_back(i);
    }
}

double TriMesh::volume() const {
    double v = 0;
    for (const auto& t : tri_)
        v += t[0].dot(t[1].cross(t[2]));
    return v / 6;
}

const std::vector<std::uint32_t>& TriMesh::column(double y, double z) const {
    static const std::vector<std::uint32_t> none;
    if (y < lo_[1] || y > hi_[1] || z < lo_[2] || z > hi_[2])
        return none;
    const long iy = std::clamp(static_cast<long>(std::floor((y - lo_[1]) / cy_)), 0L, ny_ - 1);
    const long iz = std::clamp(static_cast<long>(std::floor((z - lo_[2]) / cz_)), 0L, nz_ - 1);
    return yz_[std::size_t(iz * ny_ + iy)];
}

std::vector<double> TriMesh::crossings(double y, double z) const {
    // The fixed offset that keeps the ray off edges and vertices: irrational-looking multiples
    // of 1e-7 of the mesh's size, so that no lattice or drawing coordinate meets it.
    const double s = (hi_ - lo_).norm();
    y += 1.2345678e-7 * s;
    z += 0.8765432e-7 * s;
    std::vector<double> xs;
    for (const std::uint32_t i : column(y, z)) {
        const auto& t = tri_[i];
        // 2-D barycentric coordinates of (y, z) in the triangle's (y, z) shadow.
        const double y0 = t[0][1], z0 = t[0][2];
        const double e1y = t[1][1] - y0, e1z = t[1][2] - z0;
        const double e2y = t[2][1] - y0, e2z = t[2][2] - z0;
        const double det = e1y * e2z - e2y * e1z;
        if (det == 0)
            continue; // parallel to the ray
        const double py = y - y0, pz = z - z0;
        const double u = (py * e2z - e2y * pz) / det;
        const double v = (e1y * pz - py * e1z) / det;
        if (u < 0 || v < 0 || u + v > 1)
            continue;
        xs.push_back(t[0][0] + u * (t[1][0] - t[0][0]) + v * (t[2][0] - t[0][0]));
    }
    std::sort(xs.begin(), xs.end());
    return xs;
}

bool TriMesh::inside(const Vec3d& x) const {
    if ((x.array() < lo_.array()).any() || (x.array() > hi_.array()).any())
        return false;
    const auto xs = crossings(x[1], x[2]);
    return (std::lower_bound(xs.begin(), xs.end(), x[0]) - xs.begin()) % 2 == 1;
}

std::vector<char> TriMesh::sample(const Vec3d& o, double dp, const std::array<long, 3>& n) const {
    std::vector<char> in(std::size_t(n[0] * n[1] * n[2]), 0);
    for (long k = 0; k < n[2]; ++k)
        for (long j = 0; j < n[1]; ++j) {
            const auto xs = crossings(o[1] + (j + 0.5) * dp, o[2] + (k + 0.5) * dp);
            std::size_t c = 0; // crossings left of the point
            for (long i = 0; i < n[0]; ++i) {
                const double x = o[0] + (i + 0.5) * dp;
                while (c < xs.size() && xs[c] < x)
                    ++c;
                in[std::size_t((k * n[1] + j) * n[0] + i)] = c % 2;
            }
        }
    return in;
}

std::string TriMesh::summary() const {
    char buf[256];
    std::snprintf(buf, sizeof buf,
                  "%zu triangles, closed, x %.6g to %.6g, y %.6g to %.6g, z %.6g to %.6g m, "
                  "volume %.6g m^3",
                  tri_.size(), lo_[0], hi_[0], lo_[1], hi_[1], lo_[2], hi_[2], std::abs(volume()));
    return buf;
}

double TriMesh::distance(const Vec3d& x, double reach) const {
    std::array<long, 3> i0, i1;
    for (int a = 0; a < 3; ++a) {
        i0[a] = static_cast<long>(std::floor((x[a] - reach - lo_[a]) / c3_));
        i1[a] = static_cast<long>(std::floor((x[a] + reach - lo_[a]) / c3_));
        if (i1[a] < 0 || i0[a] >= n3_[a])
            return std::numeric_limits<double>::infinity();
        i0[a] = std::max(i0[a], 0L);
        i1[a] = std::min(i1[a], n3_[a] - 1);
    }
    double best = std::numeric_limits<double>::infinity();
    for (long z = i0[2]; z <= i1[2]; ++z)
        for (long y = i0[1]; y <= i1[1]; ++y)
            for (long xx = i0[0]; xx <= i1[0]; ++xx)
                for (const std::uint32_t i : xyz_[std::size_t((z * n3_[1] + y) * n3_[0] + xx)]) {
                    const auto& t = tri_[i];
                    best = std::min(best, (x - closest_on_triangle(x, t[0], t[1], t[2])).norm());
                }
    return best;
}

TriMesh load_mesh(const Section& t, const std::string& key) {
    const auto path = t.file(key);
    const double scale = t.number("scale", Range::gt(0).because("1 for metres, 0.001 for mm"), 1.0);
    TriMesh m = TriMesh::load(path, scale, t.vec3("shift", Vec3d::Zero()));
    log::info("{}: mesh {} (scale {:g}): {}", t.path(), path.string(), scale, m.summary());
    return m;
}

} // namespace sabo
