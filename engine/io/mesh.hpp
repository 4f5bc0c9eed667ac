// Triangle meshes from CAD (STL, ASCII or binary, and Wavefront OBJ) for walls and structures:
// read, scaled and shifted into the case's frame, and asked which points lie inside. Modules
// sample them on the dp lattice (boundary: [[boundary.mesh]]; blocks: [[structure]] mesh).
//
// Inside test: a ray along +x from the point crosses the surface an odd number of times. The
// triangles are binned on a grid over (y, z), so a query touches only the triangles over its
// (y, z); a ray that would graze an edge or a vertex (a lattice point level with a face of a
// box-shaped mesh, say) is moved by a tiny fixed offset in (y, z), far below any dp. The test
// needs a closed surface: load() refuses a mesh with an open edge, naming how many.
#pragma once
#include "core/types.hpp"
#include "io/config.hpp"

#include <array>
#include <filesystem>
#include <string>
#include <vector>

namespace sabo {

class TriMesh {
public:
    using Triangle = std::array<Vec3d, 3>;

    /// Reads `file` (.stl or .obj, by its extension; STL as ASCII or binary by content), then
    /// applies x -> scale x + shift (scale 0.001 for a drawing in mm). Throws naming the file
    /// and the problem (unreadable, malformed, empty, not closed).
    static TriMesh load(const std::filesystem::path& file, double scale = 1.0,
                        const Vec3d& shift = Vec3d::Zero());
    /// From triangles already in the case's frame (tests, generated shapes).
    static TriMesh from(std::vector<Triangle> triangles, const std::string& name);

    const std::vector<Triangle>& triangles() const { return tri_; }
    const std::string& name() const { return name_; }
    Vec3d lo() const { return lo_; }
    Vec3d hi() const { return hi_; }
    /// Enclosed volume (divergence theorem; its sign says which way the normals point).
    double volume() const;

    /// Is x inside the closed surface?
    bool inside(const Vec3d& x) const;
    /// The x of every crossing of the line {(t, y, z)} with the surface, ascending: the line
    /// is inside between crossings 0 and 1, 2 and 3, ... (the same offset rule as inside()).
    std::vector<double> crossings(double y, double z) const;
    /// Which of the lattice points o + (i + 1/2) dp (0 <= i[a] < n[a]) lie inside: a mask,
    /// x fastest, from one ray per (y, z) row.
    std::vector<char> sample(const Vec3d& o, double dp, const std::array<long, 3>& n) const;
    /// "12 triangles, x 0 to 1, y ... m, volume 0.5 m^3", for the log.
    std::string summary() const;
    /// Distance from x to the surface (for points within `reach` of it; farther ones may get
    /// any value above reach).
    double distance(const Vec3d& x, double reach) const;

private:
    void index();
    /// Triangles whose (y, z) shadow overlaps cell (iy, iz) of the (y, z) grid.
    const std::vector<std::uint32_t>& column(double y, double z) const;

    std::string name_;
    std::vector<Triangle> tri_;
    Vec3d lo_ = Vec3d::Zero(), hi_ = Vec3d::Zero();
    // (y, z) bins of the triangles, for the ray casts.
    long ny_ = 1, nz_ = 1;
    double cy_ = 1, cz_ = 1;
    std::vector<std::vector<std::uint32_t>> yz_;
    // 3-D bins, for distance().
    std::array<long, 3> n3_{1, 1, 1};
    double c3_ = 1;
    std::vector<std::vector<std::uint32_t>> xyz_;
};

/// The mesh a case table names: `key` (a file relative to the case file), `scale` [1] and
/// `shift` [0, 0, 0] (x -> scale x + shift); logs what it read (triangles, bounds, volume).
TriMesh load_mesh(const Section& t, const std::string& key);

} // namespace sabo
