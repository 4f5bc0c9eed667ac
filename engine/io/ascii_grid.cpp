// ESRI ASCII grids (see ascii_grid.hpp).
#include "io/ascii_grid.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>

namespace sabo {

AsciiGrid AsciiGrid::load(const std::filesystem::path& file) {
    std::ifstream in(file);
    if (!in)
        throw Error(file.string() + ": cannot open the terrain grid");
    std::stringstream s;
    s << in.rdbuf();
    return parse(s.str(), file.string());
}

AsciiGrid AsciiGrid::parse(const std::string& text, const std::string& name) {
    std::istringstream in(text);
    std::map<std::string, double> head;
    std::string word;
    // Header: "key value" pairs until the first token that is a number.
    std::streampos data = 0;
    while (true) {
        data = in.tellg();
        if (!(in >> word))
            throw Error(name + ": no data values after the header");
        if (!std::isalpha(static_cast<unsigned char>(word[0])))
            break;
        std::transform(word.begin(), word.end(), word.begin(),
                       [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
        static const char* kKeys[] = {"ncols",     "nrows",     "xllcorner", "xllcenter",
                                      "yllcorner", "yllcenter", "cellsize",  "nodata_value"};
        if (std::find_if(std::begin(kKeys), std::end(kKeys),
                         [&](const char* k) { return word == k; }) == std::end(kKeys))
            throw Error(name + ": unknown header key '" + word +
                        "' (expected ncols, nrows, xllcorner/xllcenter, yllcorner/yllcenter, "
                        "cellsize, nodata_value)");
        std::string v;
        if (!(in >> v))
            throw Error(name + ": header key '" + word + "' has no value");
        char* end = nullptr;
        const double x = std::strtod(v.c_str(), &end);
        if (end == v.c_str() || *end != '\0' || !std::isfinite(x))
            throw Error(name + ": header key '" + word + "': '" + v + "' is not a number");
        if (head.count(word))
            throw Error(name + ": header key '" + word + "' appears twice");
        head[word] = x;
    }
    auto need = [&](const std::string& k) {
        if (!head.count(k))
            throw Error(name + ": the header has no '" + k + "'");
        return head[k];
    };
    AsciiGrid g;
    const double nc = need("ncols"), nr = need("nrows");
    if (nc < 2 || nr < 2 || nc != std::floor(nc) || nr != std::floor(nr) || nc * nr > 1e9)
        throw Error(name + ": ncols and nrows must be integers >= 2");
    g.ncols_ = static_cast<long>(nc);
    g.nrows_ = static_cast<long>(nr);
    g.cell_ = need("cellsize");
    if (!(g.cell_ > 0))
        throw Error(name + ": cellsize must be > 0");
    for (const char* axis : {"x", "y"}) {
        const std::string corner = std::string(axis) + "llcorner";
        const std::string centre = std::string(axis) + "llcenter";
        if (head.count(corner) == head.count(centre))
            throw Error(name + ": the header needs exactly one of " + corner + " and " + centre);
        const double v = head.count(corner) ? head[corner] + 0.5 * g.cell_ : head[centre];
        (axis[0] == 'x' ? g.x0_ : g.y0_) = v;
    }
    if (head.count("nodata_value"))
        g.nodata_ = head["nodata_value"];

    in.clear();
    in.seekg(data);
    g.z_.assign(std::size_t(g.ncols_ * g.nrows_), 0.0);
    g.zmin_ = std::numeric_limits<double>::infinity();
    g.zmax_ = -g.zmin_;
    for (long r = g.nrows_ - 1; r >= 0; --r) // the file's first row is the northernmost
        for (long c = 0; c < g.ncols_; ++c) {
            std::string v;
            if (!(in >> v))
                throw Error(name + ": " + std::to_string(g.ncols_ * g.nrows_) +
                            " values expected (ncols x nrows), the file ends after " +
                            std::to_string((g.nrows_ - 1 - r) * g.ncols_ + c));
            char* end = nullptr;
            const double x = std::strtod(v.c_str(), &end);
            if (end == v.c_str() || *end != '\0' || !std::isfinite(x))
                throw Error(name + ": value '" + v + "' (row " + std::to_string(g.nrows_ - r) +
                            ", column " + std::to_string(c + 1) + ") is not a number");
            g.z_[std::size_t(r * g.ncols_ + c)] = x;
            if (!g.nodata_ || x != *g.nodata_) {
                g.zmin_ = std::min(g.zmin_, x);
                g.zmax_ = std::max(g.zmax_, x);
            }
        }
    if (in >> word)
        throw Error(name + ": more values than ncols x nrows (" + word + "...)");
    if (!(g.zmax_ >= g.zmin_))
        throw Error(name + ": every value is NODATA");
    return g;
}

std::optional<double> AsciiGrid::at(long c, long r) const {
    if (c < 0 || r < 0 || c >= ncols_ || r >= nrows_)
        return std::nullopt;
    const double v = z_[std::size_t(r * ncols_ + c)];
    if (nodata_ && v == *nodata_)
        return std::nullopt;
    return v;
}

std::optional<AsciiGrid::Patch> AsciiGrid::patch(double x, double y) const {
    // Within half a cell beyond the outer centres: clamped to them.
    if (!covers(x, y))
        return std::nullopt;
    const double u = (x - x0_) / cell_, v = (y - y0_) / cell_;
    const double uc = std::clamp(u, 0.0, double(ncols_ - 1));
    const double vc = std::clamp(v, 0.0, double(nrows_ - 1));
    Patch p;
    p.c0 = std::min(static_cast<long>(std::floor(uc)), ncols_ - 2);
    p.r0 = std::min(static_cast<long>(std::floor(vc)), nrows_ - 2);
    p.fx = uc - double(p.c0);
    p.fy = vc - double(p.r0);
    const auto a = at(p.c0, p.r0), b = at(p.c0 + 1, p.r0), c = at(p.c0, p.r0 + 1),
               d = at(p.c0 + 1, p.r0 + 1);
    if (!a || !b || !c || !d)
        return std::nullopt;
    p.z00 = *a;
    p.z10 = *b;
    p.z01 = *c;
    p.z11 = *d;
    return p;
}

bool AsciiGrid::covers(double x, double y) const {
    const double u = (x - x0_) / cell_, v = (y - y0_) / cell_;
    return u >= -0.5 && v >= -0.5 && u <= double(ncols_) - 0.5 && v <= double(nrows_) - 0.5;
}

std::optional<double> AsciiGrid::elevation(double x, double y) const {
    const auto p = patch(x, y);
    if (!p)
        return std::nullopt;
    return (1 - p->fy) * ((1 - p->fx) * p->z00 + p->fx * p->z10) +
           p->fy * ((1 - p->fx) * p->z01 + p->fx * p->z11);
}

std::optional<std::pair<double, double>> AsciiGrid::gradient(double x, double y) const {
    const auto p = patch(x, y);
    if (!p)
        return std::nullopt;
    const double u = (x - x0_) / cell_, v = (y - y0_) / cell_;
    const bool clamped_x = u < 0 || u > double(ncols_ - 1);
    const bool clamped_y = v < 0 || v > double(nrows_ - 1);
    const double gx = ((1 - p->fy) * (p->z10 - p->z00) + p->fy * (p->z11 - p->z01)) / cell_;
    const double gy = ((1 - p->fx) * (p->z01 - p->z00) + p->fx * (p->z11 - p->z10)) / cell_;
    return std::pair<double, double>{clamped_x ? 0.0 : gx, clamped_y ? 0.0 : gy};
}

} // namespace sabo
