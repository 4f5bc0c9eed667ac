// ESRI ASCII terrain grids (engine/io/ascii_grid.hpp): header forms, the row order (first row
// north), NODATA, bilinear elevation and its gradient, and the errors a bad file gives.
#include "io/ascii_grid.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <sstream>

using namespace sabo;

namespace {
/// A grid of z = a + b x + c y sampled at cell centres (so bilinear interpolation is exact).
std::string plane(double a, double b, double c, bool centre_header, const char* nodata = nullptr) {
    std::ostringstream s;
    s << "NCOLS 4\nnrows 3\n"
      << (centre_header ? "xllcenter 11.0\nyllcenter 21.0\n" : "xllcorner 10.0\nyllcorner 20.0\n")
      << "cellsize 2.0\n";
    if (nodata)
        s << "nodata_value " << nodata << "\n";
    for (int r = 0; r < 3; ++r) {
        const double y = 21.0 + 2.0 * (2 - r); // first row = northernmost
        for (int col = 0; col < 4; ++col)
            s << (a + b * (11.0 + 2.0 * col) + c * y) << (col < 3 ? " " : "\n");
    }
    return s.str();
}
} // namespace

TEST_CASE("ascii grid: corner and centre headers give the same cell centres") {
    for (bool centre : {false, true}) {
        const auto g = AsciiGrid::parse(plane(1.0, 0.5, -0.25, centre), "plane.asc");
        CHECK(g.cols() == 4);
        CHECK(g.rows() == 3);
        CHECK(g.x0() == doctest::Approx(11.0));
        CHECK(g.y0() == doctest::Approx(21.0));
        // Row 0 is the south: z(11, 21) = 1 + 5.5 - 5.25.
        CHECK(*g.at(0, 0) == doctest::Approx(1.25));
        CHECK(*g.at(3, 2) == doctest::Approx(1.0 + 0.5 * 17.0 - 0.25 * 25.0));
    }
}

TEST_CASE("ascii grid: bilinear elevation and gradient are exact on a plane") {
    const auto g = AsciiGrid::parse(plane(1.0, 0.5, -0.25, false), "plane.asc");
    for (double x : {11.0, 12.3, 15.9, 17.0})
        for (double y : {21.0, 22.7, 25.0}) {
            const auto z = g.elevation(x, y);
            REQUIRE(z);
            CHECK(*z == doctest::Approx(1.0 + 0.5 * x - 0.25 * y).epsilon(1e-12));
            const auto d = g.gradient(x, y);
            REQUIRE(d);
            CHECK(d->first == doctest::Approx(0.5));
            CHECK(d->second == doctest::Approx(-0.25));
        }
    // Within half a cell of the edge: clamped to the outer centres (flat there).
    CHECK(*g.elevation(10.2, 21.0) == doctest::Approx(*g.elevation(11.0, 21.0)));
    CHECK(g.gradient(10.2, 22.0)->first == 0.0);
    // Beyond the grid: nothing.
    CHECK_FALSE(g.elevation(9.9, 22.0));
    CHECK_FALSE(g.elevation(12.0, 26.1));
    CHECK(g.min_value() == doctest::Approx(1.0 + 5.5 - 6.25));
    CHECK(g.max_value() == doctest::Approx(1.0 + 8.5 - 5.25));
}

TEST_CASE("ascii grid: NODATA cells make holes") {
    std::string t = "ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\nNODATA_value -9999\n"
                    "1 2 -9999\n4 5 6\n";
    const auto g = AsciiGrid::parse(t, "holes.asc");
    CHECK_FALSE(g.at(2, 1));
    CHECK(*g.at(2, 0) == 6.0);
    CHECK(g.elevation(0.7, 1.0)); // the patch of columns 0-1 has no NODATA
    CHECK_FALSE(g.elevation(2.2, 1.0));
    CHECK(g.max_value() == 6.0);
}

TEST_CASE("ascii grid: malformed files name the problem") {
    auto fails = [](const std::string& text, const std::string& what) {
        try {
            AsciiGrid::parse(text, "bad.asc");
            FAIL("parsed: " << text);
        } catch (const std::exception& e) {
            const std::string msg = e.what();
            CHECK_MESSAGE(msg.find("bad.asc") != std::string::npos, msg);
            CHECK_MESSAGE(msg.find(what) != std::string::npos, msg);
        }
    };
    const std::string head = "ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n";
    fails(head + "1 2 3\n", "4 values expected");
    fails(head + "1 2\n3 4\n5\n", "more values");
    fails(head + "1 x\n3 4\n", "'x'");
    fails("ncols 2\nnrows 2\nxllcorner 0\ncellsize 1\n1 2\n3 4\n", "yllcorner");
    fails("ncols 2\nnrows 2\nxllcorner 0\nxllcenter 0\nyllcorner 0\ncellsize 1\n1 2\n3 4\n",
          "exactly one of xllcorner and xllcenter");
    fails("ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 0\n1 2\n3 4\n", "cellsize");
    fails("ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\nbanana 3\n1 2\n3 4\n",
          "unknown header key 'banana'");
    fails(head + "nodata_value 7\n", "no data values");
}
