// Triangle meshes (engine/io/mesh.hpp): STL (ASCII, binary) and OBJ read the same solid; the
// inside test samples a cube and a cylinder on the dp lattice with the counts their volumes
// give; an open surface is refused.
#include "error_of.hpp"
#include "io/mesh.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>

using namespace sabo;

namespace {

std::vector<TriMesh::Triangle> cube(const Vec3d& lo, const Vec3d& hi) {
    // 8 corners, 6 faces of 2 triangles each, outward normals.
    auto c = [&](int i) {
        return Vec3d(i & 1 ? hi[0] : lo[0], i & 2 ? hi[1] : lo[1], i & 4 ? hi[2] : lo[2]);
    };
    const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                             {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    std::vector<TriMesh::Triangle> t;
    for (const auto& q : quads) {
        t.push_back({c(q[0]), c(q[1]), c(q[2])});
        t.push_back({c(q[0]), c(q[2]), c(q[3])});
    }
    return t;
}

std::vector<TriMesh::Triangle> cylinder(double r, double h, int segments) {
    std::vector<TriMesh::Triangle> t;
    for (int s = 0; s < segments; ++s) {
        const double a0 = 2 * std::numbers::pi * s / segments;
        const double a1 = 2 * std::numbers::pi * (s + 1) / segments;
        const Vec3d p0(r * std::cos(a0), r * std::sin(a0), 0),
            p1(r * std::cos(a1), r * std::sin(a1), 0);
        const Vec3d up(0, 0, h);
        t.push_back({Vec3d::Zero(), p1, p0});
        t.push_back({up, p0 + up, p1 + up});
        t.push_back({p0, p1, p1 + up});
        t.push_back({p0, p1 + up, p0 + up});
    }
    return t;
}

std::filesystem::path temp(const std::string& name) {
    return std::filesystem::temp_directory_path() / ("sabo_test_mesh_" + name);
}

void write_ascii_stl(const std::filesystem::path& p, const std::vector<TriMesh::Triangle>& t) {
    std::ofstream f(p);
    f.precision(17);
    f << "solid test\n";
    for (const auto& tri : t) {
        f << "  facet normal 0 0 0\n    outer loop\n";
        for (const auto& v : tri)
            f << "      vertex " << v[0] << " " << v[1] << " " << v[2] << "\n";
        f << "    endloop\n  endfacet\n";
    }
    f << "endsolid test\n";
}

void write_binary_stl(const std::filesystem::path& p, const std::vector<TriMesh::Triangle>& t) {
    std::ofstream f(p, std::ios::binary);
    char header[80] = "solid but binary"; // a binary header may start with "solid" too
    f.write(header, 80);
    const auto n = static_cast<std::uint32_t>(t.size());
    f.write(reinterpret_cast<const char*>(&n), 4);
    for (const auto& tri : t) {
        float rec[12] = {};
        for (int v = 0; v < 3; ++v)
            for (int a = 0; a < 3; ++a)
                rec[3 + 3 * v + a] = static_cast<float>(tri[v][a]);
        f.write(reinterpret_cast<const char*>(rec), 48);
        const std::uint16_t attr = 0;
        f.write(reinterpret_cast<const char*>(&attr), 2);
    }
}

long count(const std::vector<char>& mask) {
    long n = 0;
    for (char c : mask)
        n += c;
    return n;
}

} // namespace

TEST_CASE("mesh: a cube from ASCII STL, binary STL and OBJ") {
    const auto t = cube(Vec3d(0, 0, 0), Vec3d(1, 0.5, 0.25));
    write_ascii_stl(temp("cube.stl"), t);
    write_binary_stl(temp("cube_bin.stl"), t);
    {
        std::ofstream f(temp("cube.obj"));
        f << "# a cube in quads\n";
        for (int i = 0; i < 8; ++i)
            f << "v " << (i & 1 ? 1 : 0) << " " << (i & 2 ? 0.5 : 0) << " " << (i & 4 ? 0.25 : 0)
              << "\n";
        f << "f 1 3 4 2\nf 5/1 6/1 8/1 7/1\nf 1 2 6 5\nf 3 7 8 4\nf -8 -4 -2 -6\nf 2 4 8 6\n";
    }
    for (const auto* name : {"cube.stl", "cube_bin.stl", "cube.obj"}) {
        CAPTURE(name);
        const TriMesh m = TriMesh::load(temp(name), 2.0, Vec3d(1, 0, 0)); // x -> 2 x + (1, 0, 0)
        CHECK(m.lo().isApprox(Vec3d(1, 0, 0)));
        CHECK(m.hi().isApprox(Vec3d(3, 1, 0.5)));
        CHECK(std::abs(m.volume()) == doctest::Approx(1.0).epsilon(1e-12));
        CHECK(m.inside(Vec3d(2, 0.5, 0.25)));
        CHECK_FALSE(m.inside(Vec3d(0.9, 0.5, 0.25)));
        CHECK_FALSE(m.inside(Vec3d(2, 0.5, 0.51)));
        // dp 0.05 on a lattice from the corner: 40 x 20 x 10 points, none on a face.
        CHECK(count(m.sample(Vec3d(1, 0, 0), 0.05, {44, 24, 14})) == 40 * 20 * 10);
        // A lattice whose points lie on the faces (x = 1, 1.05, ..., 3): each face plane is
        // counted on one side only, so an axis still has L / dp points.
        CHECK(count(m.sample(Vec3d(0.975, -0.025, -0.025), 0.05, {44, 24, 14})) == 40 * 20 * 10);
        CHECK(m.distance(Vec3d(2, 0.5, 0.7), 0.3) == doctest::Approx(0.2));
        CHECK(m.distance(Vec3d(3.1, 1.1, 0.25), 0.3) == doctest::Approx(std::sqrt(0.02)));
    }
}

TEST_CASE("mesh: a cylinder's lattice count is its volume / dp^3 within 2 %") {
    // r = 0.5, h = 1, 256 segments (the polygon's area is pi r^2 (1 - 1e-4)); dp = 0.025.
    const TriMesh m = TriMesh::from(cylinder(0.5, 1.0, 256), "cylinder");
    const double dp = 0.025;
    const double expected = std::numbers::pi * 0.25 * 1.0 / (dp * dp * dp);
    const long n = count(m.sample(Vec3d(-0.5, -0.5, 0), dp, {40, 40, 40}));
    // 2 %: the bound; the lattice error of a circle of 20 dp radius is about 1 / 20 of
    // its perimeter's points over its area (0.5 %) at most.
    CHECK(std::abs(n - expected) / expected < 0.02);
    CHECK(std::abs(m.volume()) == doctest::Approx(std::numbers::pi * 0.25).epsilon(2e-4));
}

TEST_CASE("mesh: an open or empty surface, a malformed file") {
    auto t = cube(Vec3d(0, 0, 0), Vec3d(1, 1, 1));
    t.pop_back();
    CHECK(test::error_of([&] {
              TriMesh::from(t, "open.stl");
          }).find("open.stl: the surface is not closed: 3 open edges") != std::string::npos);
    {
        std::ofstream f(temp("bad.stl"));
        f << "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 zero\n";
    }
    CHECK(test::error_of([] { TriMesh::load(temp("bad.stl")); }).find("'zero' is not a number") !=
          std::string::npos);
    {
        std::ofstream f(temp("bad.obj"));
        f << "v 0 0 0\nv 1 0 0\nf 1 2 7\n";
    }
    CHECK(test::error_of([] {
              TriMesh::load(temp("bad.obj"));
          }).find("bad.obj:3: vertex 7 is not defined") != std::string::npos);
    CHECK(test::error_of([] { TriMesh::load(temp("missing.stl")); }).find("cannot open") !=
          std::string::npos);
}
