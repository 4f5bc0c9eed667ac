// The boundary module (PHYSICS.md §2): dynamic boundary particles (DBC) for tanks and boxes on
// the dp lattice, with a configurable number of layers, and the boundary density clamp >= rho0.
#include "boundary/wall_geometry.hpp"
#include "core/log.hpp"
#include "io/ascii_grid.hpp"
#include "module/registry.hpp"
#include "runtime/simulation.hpp"
#include "sph/fields.hpp"

#include <tbb/parallel_for.h>

#include <set>

namespace sabo {
namespace {

struct Shape {
    enum { tank, box } type;
    Vec3d lo, hi;
    int layers;
    std::array<bool, 6> faces{}; // tank walls x-, x+, y-, y+, z-, z+
    std::string where;
};

/// A terrain surface from an ESRI ASCII grid ([[boundary.terrain]]).
struct Terrain {
    AsciiGrid grid;
    Vec3d shift = Vec3d::Zero(); ///< added to the grid's x, y and elevation
    int layers = 2;
    std::string where;
    /// World elevation at (x, y); nullopt outside the grid or next to NODATA.
    std::optional<double> z(double x, double y) const {
        const auto e = grid.elevation(x - shift[0], y - shift[1]);
        return e ? std::optional<double>(*e + shift[2]) : std::nullopt;
    }
};

class BoundaryModule final : public Module {
public:
    std::string name() const override { return "boundary"; }
    /// Reads the sph module's parameters (dp, h, ...) in configure().
    std::vector<std::string> dependencies() const override { return {"sph"}; }
    std::string description() const override {
        return "DBC walls: tanks (open or closed faces), boxes and terrain grids (.asc) on the dp "
               "lattice, layers (default 2), density clamp";
    }

    void configure(Simulation& sim, Section root) override {
        Section b = root.table("boundary");
        const int layers = static_cast<int>(b.integer("layers", 2));
        if (layers < 1)
            b.fail("layers", "must be >= 1");
        dp_ = sim.param("dp");
        rho0_ = sim.param("rho0");
        periodic_ = sim.domain().periodic;
        domain_lo_ = sim.domain().lo;
        static const std::vector<std::string> kFaces = {"x-", "x+", "y-", "y+", "z-", "z+"};
        for (auto& t : b.tables("tank")) {
            Shape s{Shape::tank,
                    t.vec3("min"),
                    t.vec3("max"),
                    static_cast<int>(t.integer("layers", layers)),
                    {},
                    t.path()};
            if (s.layers < 1)
                t.fail("layers", "must be >= 1");
            for (const auto& f : t.strings("walls", {"x-", "x+", "y-", "y+", "z-"})) {
                auto it = std::find(kFaces.begin(), kFaces.end(), f);
                if (it == kFaces.end())
                    t.fail("walls", "has '" + f + "', expected faces among x-, x+, y-, y+, z-, z+");
                s.faces[it - kFaces.begin()] = true;
            }
            shapes_.push_back(check(sim, t, s));
        }
        for (auto& t : b.tables("box")) {
            Shape s{
                Shape::box, t.vec3("min"), t.vec3("max"), static_cast<int>(t.integer("layers", 0)),
                {},         t.path()};
            if (s.layers < 0)
                t.fail("layers", "must be >= 0 (0 fills the box)");
            shapes_.push_back(check(sim, t, s));
        }
        for (auto& t : b.tables("terrain")) {
            const std::string file = t.string("file");
            const auto path = sim.config().dir() / file;
            if (!std::filesystem::exists(path)) {
                std::string msg = path.string(); // (built in steps: GCC 12's -Wrestrict misfires)
                msg += " does not exist";
                t.fail("file", msg);
            }
            Terrain tr{AsciiGrid::load(path), t.vec3("shift", Vec3d::Zero()),
                       static_cast<int>(t.integer("layers", layers)), t.path()};
            if (tr.layers < 1)
                t.fail("layers", "must be >= 1");
            terrains_.push_back(std::move(tr));
        }
        sim.shared<WallGeometry>("walls").inside.push_back(
            [this](const Vec3d& x, double c) { return solid(x, c); });
    }

    void declare(Declarations& d) override {
        rho_ = sph_fields::rho(d);
        kind_ = d.store().kind_field();
        // The wall's surface normal at each boundary particle (towards the fluid side), for
        // contacts against the wall's surface (blocks). Set at creation from the shape: a unit
        // normal on a face, the sum of the faces' unit normals on an edge or corner. Stored
        // only where a module reads it (on demand): a case without blocks does not pay for it.
        normal_ = d.field("wall_normal", {.type = FieldType::vec3f,
                                          .kinds = kind_bit(Kind::boundary),
                                          .state = true,
                                          .on_demand = true});
        // DBC density clamp of every solid particle that carries a continuity density: walls
        // and the particles of rigid blocks (PHYSICS.md §2, §4).
        d.node("clamp", stage::kPost).reads(field_res("kind")).writes(field_res("rho")).body =
            [this](NodeContext& c) {
                auto kind = c.read<std::uint8_t>(kind_);
                auto rho = c.write<float>(rho_);
                const float r0 = static_cast<float>(rho0_);
                constexpr auto kB = static_cast<std::uint8_t>(Kind::boundary);
                constexpr auto kS = static_cast<std::uint8_t>(Kind::block);
                tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rho.size(), 4096),
                                  [&](const auto& r) {
                                      for (std::size_t i = r.begin(); i < r.end(); ++i)
                                          if ((kind[i] == kB || kind[i] == kS) && rho[i] < r0)
                                              rho[i] = r0;
                                  });
            };
    }

    void create_particles(Simulation& sim) override {
        for (const auto& s : shapes_) {
            const std::size_t before = sim.store().size();
            if (s.type == Shape::tank)
                make_tank(sim, s);
            else
                make_box(sim, s);
            for (std::size_t i = before; i < sim.store().size(); ++i)
                if (!sim.domain().inside(sim.store().positions()[i]))
                    throw Error(
                        sim.config().file() + ": '" + s.where +
                        "' puts wall particles outside the domain (its outer layers need room: " +
                        std::to_string(s.layers) + " x dp beyond min/max)");
        }
        make_terrains(sim);
    }

    /// z of the top terrain particle of the domain lattice column that holds (x, y).
    std::optional<double> top_particle(const Terrain& t, const Vec3d& x) const {
        const Vec3d lo = domain_lo_;
        const double xc = lo[0] + (std::floor((x[0] - lo[0]) / dp_) + 0.5) * dp_;
        const double yc = lo[1] + (std::floor((x[1] - lo[1]) / dp_) + 0.5) * dp_;
        const auto zs = t.z(xc, yc);
        if (!zs)
            return std::nullopt;
        return lo[2] + (std::floor((*zs - lo[2]) / dp_ - 0.5) + 0.5) * dp_;
    }

    /// Terrain particles fill the domain's dp lattice (x = domain min + (i + 1/2) dp on each
    /// axis) below the surface, to a vertical depth of layers dp sqrt(1 + |grad z|^2), i.e.
    /// `layers` particles across the surface however steep it is, and at least layers dp below
    /// the lowest of the four neighbouring columns' surfaces. Columns outside the grid or
    /// next to NODATA get none (a hole the fluid falls through); the domain crops the rest.
    void make_terrains(Simulation& sim) {
        const Domain& d = sim.domain();
        std::array<long, 3> n;
        for (int a = 0; a < 3; ++a)
            n[a] = static_cast<long>(std::floor((d.hi[a] - d.lo[a]) / dp_ + 1e-9));
        for (const auto& t : terrains_) {
            const std::size_t before = sim.store().size();
            long columns = 0, missing = 0;
            std::set<std::array<long, 3>> cells;
            for (long j = 0; j < n[1]; ++j)
                for (long i = 0; i < n[0]; ++i) {
                    const double x = d.lo[0] + (i + 0.5) * dp_, y = d.lo[1] + (j + 0.5) * dp_;
                    const auto zs = t.z(x, y);
                    const auto g = t.grid.gradient(x - t.shift[0], y - t.shift[1]);
                    if (!zs || !g) {
                        ++missing;
                        continue;
                    }
                    // Also at least `layers` below the lowest neighbour column's surface, so
                    // that no step between columns opens a gap.
                    double step = 0;
                    for (const auto& [ox, oy] : {std::pair{dp_, 0.0}, std::pair{-dp_, 0.0},
                                                 std::pair{0.0, dp_}, std::pair{0.0, -dp_}})
                        if (const auto zn = t.z(x + ox, y + oy))
                            step = std::max(step, *zs - *zn);
                    const double depth = std::max(
                        t.layers * dp_ * std::sqrt(1 + g->first * g->first + g->second * g->second),
                        t.layers * dp_ + step);
                    // Lattice levels z_k in (zs - depth, zs].
                    const long k1 = static_cast<long>(std::floor((*zs - d.lo[2]) / dp_ - 0.5));
                    const long k0 =
                        static_cast<long>(std::floor((*zs - depth - d.lo[2]) / dp_ - 0.5)) + 1;
                    bool any = false;
                    for (long k = std::max(k0, 0L); k <= std::min(k1, n[2] - 1); ++k) {
                        cells.insert({i, j, k});
                        add(sim, Vec3d(x, y, d.lo[2] + (k + 0.5) * dp_), Vec3d::UnitZ());
                        any = true;
                    }
                    columns += any;
                }
            const std::size_t made = sim.store().size() - before;
            if (made == 0)
                throw Error(sim.config().file() + ": '" + t.where +
                            "' makes no particle: the grid does not overlap the domain (check "
                            "the grid's corner, cellsize, `shift` and [domain])");
            log::info("boundary: terrain '{}': {} particles in {} columns ({} layers), elevation "
                      "{:.4g} to {:.4g} m; {} lattice columns outside the grid or at NODATA",
                      t.where, made, columns, t.layers, t.grid.min_value() + t.shift[2],
                      t.grid.max_value() + t.shift[2], missing);
            if (!sim.store().field(normal_).stored())
                continue;
            // The surface a block meets is the staircase of the particles' lattice cells: each
            // particle's normal is the sum of the unit normals of its cell faces open to the
            // air (a lattice neighbour that is neither terrain nor under the surface), as on a
            // tank's edges, so that a block resting on a step touches it at dp (the cube rule
            // of the contact law); a buried particle keeps +z.
            auto normal = sim.store().get<Vec3f>(normal_);
            const auto pos = sim.store().positions();
            for (std::size_t p = before; p < sim.store().size(); ++p) {
                const Vec3d c = ((pos[p] - d.lo) / dp_).array() - 0.5;
                const std::array<long, 3> at{std::lround(c[0]), std::lround(c[1]),
                                             std::lround(c[2])};
                Vec3d nrm = Vec3d::Zero();
                for (int a = 0; a < 3; ++a)
                    for (long side : {-1L, 1L}) {
                        auto o = at;
                        o[a] += side;
                        const Vec3d xo = pos[p] + double(side) * dp_ * Vec3d::Unit(a);
                        const auto zo = t.z(xo[0], xo[1]);
                        if (!cells.count(o) && zo && xo[2] > *zo)
                            nrm[a] += double(side);
                    }
                normal[p] = (nrm.squaredNorm() > 0 ? nrm : Vec3d::UnitZ()).cast<float>();
            }
        }
    }

    /// Is x inside a box, beyond a tank's walled face (within its outer layers) or in a terrain
    /// (below dp/2 over the top particle of its lattice column), or on the fluid side closer
    /// than c to one of those surfaces? With c = dp/2 these are the fluid particles closer than
    /// dp to where wall particles sit.
    bool solid(const Vec3d& x, double c) const {
        const double e = 1e-9 * dp_;
        const double half = 0.5 * dp_;
        for (const auto& s : shapes_) {
            if (s.type == Shape::box) {
                if ((x.array() > s.lo.array() - c + e).all() &&
                    (x.array() < s.hi.array() + c - e).all())
                    return true;
                continue;
            }
            bool within_outer = true, in_fluid_region = true;
            for (int a = 0; a < 3; ++a) {
                const double lo = s.lo[a] - (s.faces[2 * a] ? s.layers * dp_ : 0.0);
                const double hi = s.hi[a] + (s.faces[2 * a + 1] ? s.layers * dp_ : 0.0);
                if (s.faces[2 * a] || s.faces[2 * a + 1])
                    within_outer &= x[a] > lo - half && x[a] < hi + half;
                if (s.faces[2 * a] && x[a] < s.lo[a] + c - e)
                    in_fluid_region = false;
                if (s.faces[2 * a + 1] && x[a] > s.hi[a] - c + e)
                    in_fluid_region = false;
            }
            if (within_outer && !in_fluid_region)
                return true;
        }
        // Terrain: the top particle of x's lattice column (below the surface, within dp of
        // it) stands for the surface, as a tank's outer layer does for its face.
        for (const auto& t : terrains_) {
            const auto top = top_particle(t, x);
            if (top && x[2] < *top + half + c - e)
                return true;
        }
        return false;
    }

    /// Fluid particles closer than dp to where this module's wall particles sit (inside a box,
    /// or beyond a tank's walled face) are removed, as a pre-processor would: fills may then
    /// overlap obstacles and walls. Counted in the log.
    void resolve_overlaps(Simulation& sim) override {
        const auto& st = sim.store();
        const auto kind = st.kinds();
        const auto pos = st.positions();
        const std::size_t removed = sim.remove_particles([&](Index i) {
            return kind[i] == static_cast<std::uint8_t>(Kind::fluid) && solid(pos[i], 0.5 * dp_);
        });
        if (removed)
            log::info("boundary: removed {} fluid particles that overlapped walls", removed);
    }

private:
    Shape check(const Simulation&, const Section& t, Shape s) {
        for (int a = 0; a < 3; ++a)
            if (!(s.hi[a] > s.lo[a]))
                t.fail("max", "must be greater than min on every axis");
        s.where = t.path();
        return s;
    }

    static std::array<long, 3> counts(const Shape& s, double dp) {
        std::array<long, 3> n;
        for (int a = 0; a < 3; ++a)
            n[a] = std::max(1L, std::lround((s.hi[a] - s.lo[a]) / dp));
        return n;
    }

    /// Lattice coordinate i on axis a: inside [lo, hi] the n points are spread evenly so that
    /// the shape's faces sit exactly at its bounds (spacing within dp/2n of dp); layers outside
    /// are at exact dp offsets from the face they belong to.
    double coord(const Shape& s, const std::array<long, 3>& n, int a, long i) const {
        if (i < 0)
            return s.lo[a] + (double(i) + 0.5) * dp_;
        if (i >= n[a])
            return s.hi[a] + (double(i - n[a]) + 0.5) * dp_;
        return s.lo[a] + (double(i) + 0.5) * (s.hi[a] - s.lo[a]) / double(n[a]);
    }
    Vec3d point(const Shape& s, const std::array<long, 3>& n, long i, long j, long k) const {
        return {coord(s, n, 0, i), coord(s, n, 1, j), coord(s, n, 2, k)};
    }

    /// Lattice points outside the inner box, within `layers` of a present wall face, including
    /// edges and corners between present faces.
    void make_tank(Simulation& sim, const Shape& s) {
        const auto n = counts(s, dp_);
        const int L = s.layers;
        std::array<long, 3> lo, hi;
        for (int a = 0; a < 3; ++a) {
            lo[a] = s.faces[2 * a] ? -L : 0;
            hi[a] = s.faces[2 * a + 1] ? n[a] + L : n[a];
        }
        for (long k = lo[2]; k < hi[2]; ++k)
            for (long j = lo[1]; j < hi[1]; ++j)
                for (long i = lo[0]; i < hi[0]; ++i) {
                    const long idx[3] = {i, j, k};
                    bool outside = false;
                    for (int a = 0; a < 3; ++a)
                        outside |= idx[a] < 0 || idx[a] >= n[a];
                    if (!outside)
                        continue;
                    // Towards the inside across every face the point lies beyond, and out of
                    // the open end of a wall (the top of a side wall of an open tank): a block
                    // can land there. A periodic axis has no ends.
                    Vec3d nrm = Vec3d::Zero();
                    for (int a = 0; a < 3; ++a) {
                        nrm[a] = idx[a] < 0 ? 1.0 : idx[a] >= n[a] ? -1.0 : 0.0;
                        if (periodic_[a])
                            continue;
                        if (idx[a] == n[a] - 1 && !s.faces[2 * a + 1])
                            nrm[a] += 1.0;
                        if (idx[a] == 0 && !s.faces[2 * a])
                            nrm[a] -= 1.0;
                    }
                    add(sim, point(s, n, i, j, k), nrm);
                }
    }

    /// nrm: the sum of the unit normals of the faces the particle belongs to (components -1, 0,
    /// 1): a unit vector on a face, length sqrt 2 or sqrt 3 on an edge or corner (the contact
    /// law reads it that way, modules/blocks/contact.hpp).
    void add(Simulation& sim, const Vec3d& x, const Vec3d& nrm) {
        const Index p = sim.store().add(Kind::boundary, x);
        if (sim.store().field(normal_).stored())
            sim.store().get<Vec3f>(normal_)[p] = nrm.cast<float>();
    }

    /// Lattice points inside the box; with layers > 0 only those within `layers` of its surface.
    void make_box(Simulation& sim, const Shape& s) {
        const auto n = counts(s, dp_);
        for (long k = 0; k < n[2]; ++k)
            for (long j = 0; j < n[1]; ++j)
                for (long i = 0; i < n[0]; ++i) {
                    const long idx[3] = {i, j, k};
                    bool shell = s.layers == 0;
                    for (int a = 0; a < 3; ++a)
                        shell |= idx[a] < s.layers || idx[a] >= n[a] - s.layers;
                    if (!shell)
                        continue;
                    // Outwards through the nearest face(s).
                    long dmin = std::numeric_limits<long>::max();
                    for (int a = 0; a < 3; ++a)
                        dmin = std::min({dmin, idx[a], n[a] - 1 - idx[a]});
                    Vec3d nrm = Vec3d::Zero();
                    for (int a = 0; a < 3; ++a)
                        nrm[a] =
                            (idx[a] == dmin ? -1.0 : 0.0) + (n[a] - 1 - idx[a] == dmin ? 1.0 : 0.0);
                    if (nrm.squaredNorm() == 0)
                        nrm = Vec3d::UnitZ(); // a box one particle thick on every axis
                    add(sim, point(s, n, i, j, k), nrm);
                }
    }

    std::vector<Shape> shapes_;
    std::vector<Terrain> terrains_;
    double dp_ = 0, rho0_ = 1000;
    std::array<bool, 3> periodic_{false, false, false};
    Vec3d domain_lo_ = Vec3d::Zero();
    FieldId rho_ = 0, kind_ = 0, normal_ = 0;
};

} // namespace

void register_module_boundary(Registry& r) {
    r.add("boundary", [] { return std::make_unique<BoundaryModule>(); });
}

} // namespace sabo
