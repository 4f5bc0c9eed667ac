// ESRI ASCII grids (.asc): the terrain format a user with a real DEM already has (GIS tools
// export it; gdal_translate -of AAIGrid converts a GeoTIFF). Header keys (any case, any order
// before the data): ncols, nrows, xllcorner | xllcenter, yllcorner | yllcenter, cellsize,
// optionally nodata_value; then nrows rows of ncols values, the first row the northernmost
// (largest y). Values are cell centres; elevation() interpolates bilinearly between them.
#pragma once
#include "core/types.hpp"

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace sabo {

class AsciiGrid {
public:
    /// Reads a file; any malformed header, missing or extra value throws naming the file and
    /// what is wrong.
    static AsciiGrid load(const std::filesystem::path& file);
    static AsciiGrid parse(const std::string& text, const std::string& name);

    long cols() const { return ncols_; }
    long rows() const { return nrows_; }
    double cellsize() const { return cell_; }
    /// Centre of the south-west cell (column 0, last row).
    double x0() const { return x0_; }
    double y0() const { return y0_; }
    /// Value of column c (west to east) and row r counted from the south (0 = southernmost);
    /// nullopt for NODATA.
    std::optional<double> at(long c, long r) const;
    /// Bilinear elevation between cell centres, clamped to the outer cell centres within half
    /// a cell of the grid's edge; nullopt outside the grid or next to a NODATA cell.
    std::optional<double> elevation(double x, double y) const;
    /// Is (x, y) within the grid's extent (the cells' outer edges)? elevation() there is
    /// nullopt only next to NODATA.
    bool covers(double x, double y) const;
    /// Its gradient (dz/dx, dz/dy) on the bilinear patch at (x, y) (zero in a clamped margin).
    std::optional<std::pair<double, double>> gradient(double x, double y) const;
    /// Lowest and highest values (NODATA excluded).
    double min_value() const { return zmin_; }
    double max_value() const { return zmax_; }

private:
    struct Patch {
        long c0, r0;
        double fx, fy;
        double z00, z10, z01, z11;
    };
    std::optional<Patch> patch(double x, double y) const;

    long ncols_ = 0, nrows_ = 0;
    double x0_ = 0, y0_ = 0, cell_ = 1, zmin_ = 0, zmax_ = 0;
    std::optional<double> nodata_;
    std::vector<double> z_; ///< row-major from the south: z_[r * ncols + c]
};

} // namespace sabo
