// The boundary module (PHYSICS.md §2): dynamic boundary particles (DBC) for tanks, boxes,
// meshes and terrain on the dp lattice, with a configurable number of layers, the boundary
// density clamp >= rho0, and the modified DBC (mDBC: boundary/mdbc.hpp) as an option.
#include "boundary/mdbc.hpp"
#include "boundary/wall_geometry.hpp"
#include "core/log.hpp"
#include "io/ascii_grid.hpp"
#include "io/mesh.hpp"
#include "module/registry.hpp"
#include "runtime/simulation.hpp"
#include "sph/fields.hpp"

#include <tbb/parallel_for.h>

#include <set>

namespace sabo {
namespace {

struct Shape {
    enum { tank, box, mesh } type;
    Vec3d lo, hi;
    int layers;
    std::array<bool, 6> faces{};            // tank walls x-, x+, y-, y+, z-, z+
    std::string where;                      ///< its table, "boundary.tank[0]"
    std::string line;                       ///< "case.toml:12", for messages
    std::shared_ptr<const TriMesh> surface; ///< a mesh's triangles; lo, hi are its bounds
};

/// A terrain surface from an ESRI ASCII grid ([[boundary.terrain]]).
struct Terrain {
    AsciiGrid grid;
    Vec3d shift = Vec3d::Zero(); ///< added to the grid's x, y and elevation
    int layers = 2;
    std::string where;
    std::string line;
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
        return "DBC walls: tanks (open or closed faces), boxes, closed STL/OBJ meshes and terrain "
               "grids (.asc) on the dp lattice, layers (default 2), density clamp";
    }

    void configure(Simulation& sim, Section root) override {
        Section b = root.table("boundary");
        // Layers of wall particles: at least one; more than 20 only costs particles (the
        // kernel reaches 2 h = 3.5 dp into a wall at coefh 1).
        const Range kLayers = Range::ge(1).le(20);
        dp_ = sim.param("dp");
        rho0_ = sim.param("rho0");
        // The wall particles' density [PHYSICS.md §2]: "dbc" integrates it from the continuity
        // equation; "mdbc" extrapolates it from a ghost node mirrored into the fluid.
        mdbc_ = b.choice("condition", {"dbc", "mdbc"}, "dbc") == "mdbc";
        // mDBC walls must hold the whole kernel of the fluid beside them (a particle half a step
        // from the surface reaches 2h - dp/2 into the wall): with fewer layers the fluid's sums
        // miss the rest, and with no density of their own to push back (as DBC walls have) the
        // first fluid layer creeps into concave edges at rest. 3 layers at coefh 1. It is the
        // default layer count with mDBC; a thinner wall is a warning.
        mdbc_layers_ = static_cast<int>(std::ceil(2 * sim.param("h") / dp_ - 0.5 - 1e-9));
        const int layers =
            static_cast<int>(b.integer("layers", kLayers, mdbc_ ? std::max(2, mdbc_layers_) : 2));
        sim_ = &sim;
        if (mdbc_) {
            sim.shared<WallGeometry>("walls").density_set = true;
            mdbc_params_.kernel = WendlandC2(sim.param("h"));
            mdbc_params_.mass = sim.param("mass");
            mdbc_params_.rho0 = rho0_;
            mdbc_params_.eos_B = sim.param("eos_B");
            mdbc_params_.eos_gamma = sim.param("eos_gamma");
            mdbc_params_.penetration = b.boolean("mdbc_penetration", true);
            mdbc_params_.det_min = b.number(
                "mdbc_det_min",
                Range::gt(0).le(1).because("the corrected matrix's determinant below which a ghost "
                                           "takes the Shepard value; 1 with a full support"),
                kMdbcDetMin);
        }
        periodic_ = sim.domain().periodic;
        domain_lo_ = sim.domain().lo;
        static const std::vector<std::string> kFaces = {"x-", "x+", "y-", "y+", "z-", "z+"};
        for (auto& t : b.tables("tank")) {
            Shape s{Shape::tank,
                    t.vec3("min"),
                    t.vec3("max"),
                    static_cast<int>(t.integer("layers", kLayers, layers)),
                    {},
                    t.path()};
            for (const auto& f : t.strings("walls", {"x-", "x+", "y-", "y+", "z-"})) {
                auto it = std::find(kFaces.begin(), kFaces.end(), f);
                if (it == kFaces.end())
                    t.fail("walls", "has '" + f + "', expected faces among x-, x+, y-, y+, z-, z+");
                s.faces[it - kFaces.begin()] = true;
            }
            shapes_.push_back(check(sim, t, s));
        }
        for (auto& t : b.tables("box")) {
            Shape s{Shape::box,
                    t.vec3("min"),
                    t.vec3("max"),
                    static_cast<int>(
                        t.integer("layers", Range::ge(0).le(20).because("0 fills the box"), 0)),
                    {},
                    t.path()};
            shapes_.push_back(check(sim, t, s));
        }
        for (auto& t : b.tables("mesh")) {
            auto m = std::make_shared<const TriMesh>(load_mesh(t, "file"));
            Shape s{Shape::mesh,
                    m->lo(),
                    m->hi(),
                    static_cast<int>(
                        t.integer("layers", Range::ge(0).le(20).because("0 fills the solid"), 0)),
                    {},
                    t.path(),
                    t.where(),
                    m};
            shapes_.push_back(s);
        }
        for (auto& t : b.tables("terrain")) {
            Terrain tr{AsciiGrid::load(t.file("file")), t.vec3("shift", Vec3d::Zero()),
                       static_cast<int>(t.integer("layers", kLayers, layers)), t.path(), t.where()};
            terrains_.push_back(std::move(tr));
        }
        if (mdbc_) {
            auto thin = [&](const std::string& where, const std::string& line, int n) {
                if (n > 0 && n < mdbc_layers_)
                    log::warn("boundary: '{}' ({}) has {} layers of wall particles; mDBC walls "
                              "need {} to hold the kernel's reach (2h = {:.3g} dp): fluid at rest "
                              "creeps into thinner walls at concave edges (README, \"Walls: DBC "
                              "and mDBC\")",
                              where, line, n, mdbc_layers_, 2 * sim.param("h") / dp_);
            };
            for (const auto& sh : shapes_)
                thin(sh.where, sh.line, sh.layers);
            for (const auto& tr : terrains_)
                thin(tr.where, tr.line, tr.layers);
        }
        // One entry per wall (shapes_ and terrains_ no longer change).
        auto& walls = sim.shared<WallGeometry>("walls").walls;
        for (const auto& sh : shapes_)
            walls.push_back(
                {sh.where, [this, &sh](const Vec3d& x, double c) { return solid(sh, x, c); }});
        for (const auto& tr : terrains_)
            walls.push_back(
                {tr.where, [this, &tr](const Vec3d& x, double c) { return solid(tr, x, c); }});
    }

    void declare(Declarations& d) override {
        rho_ = sph_fields::rho(d);
        kind_ = d.store().kind_field();
        pos_ = d.store().position_field();
        // The wall's surface normal at each boundary particle (towards the fluid side), for
        // contacts against the wall's surface (blocks). Set at creation from the shape: a unit
        // normal on a face, the sum of the faces' unit normals on an edge or corner. Stored
        // only where a module reads it (on demand): a case without blocks does not pay for it.
        normal_ = d.field("wall_normal", {.type = FieldType::vec3f,
                                          .kinds = kind_bit(Kind::boundary),
                                          .state = true,
                                          .on_demand = true});
        if (mdbc_) {
            // x_g - x_b, the ghost node's offset from its wall particle, set at creation from
            // the wall's geometry.
            ghost_ = d.field(
                "wall_ghost",
                {.type = FieldType::vec3f, .kinds = kind_bit(Kind::boundary), .state = true});
            pressure_ = sph_fields::pressure(d);
            drho_ = sph_fields::drho(d);
            velocity_ = sph_fields::velocity(d);
            // Before the stage's forces, in both stages: the predictor's pressure is the one the
            // last step ended with for the fluid, and this node's for the walls; in the
            // corrector sph.eos follows and gives the walls the same pressure again.
            d.node("mdbc", stage::kEos - 1)
                .reads(struct_res("cell_list"))
                .reads(field_res("position"))
                .reads(field_res("kind"))
                .reads(field_res("wall_ghost"))
                .writes(field_res("rho"))
                .writes(field_res("pressure"))
                .writes(field_res("drho"))
                .writes(field_res("velocity"))
                .body = [this](NodeContext& c) { mdbc(c); };
        }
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

    void initialize(Simulation&) override {
        if (mdbc_)
            log::warn("boundary: condition mdbc (wall density from ghost nodes mirrored into the "
                      "fluid, first-order corrected; Shepard below |det| {:.3g}) is experimental: "
                      "README, \"Walls: DBC and mDBC\", says what it has been checked on",
                      mdbc_params_.det_min);
    }

    void report(const Simulation&, toml::table& m) override {
        if (!mdbc_)
            return;
        const auto total = double(mdbc_count_[0] + mdbc_count_[1]);
        m.insert("mdbc",
                 toml::table{{"corrected", std::int64_t(mdbc_count_[0])},
                             {"shepard", std::int64_t(mdbc_count_[1])},
                             {"shepard_fraction", total > 0 ? double(mdbc_count_[1]) / total : 0.0},
                             {"det_min", mdbc_params_.det_min}});
    }
    void save_state(const Simulation&, StateWriter& w) const override {
        if (mdbc_) {
            w.put("mdbc_corrected", double(mdbc_count_[0]));
            w.put("mdbc_shepard", double(mdbc_count_[1]));
        }
    }
    void load_state(Simulation&, const StateReader& r) override {
        if (!mdbc_)
            return;
        double a = 0, b = 0;
        r.get("mdbc_corrected", a);
        r.get("mdbc_shepard", b);
        mdbc_count_ = {std::uint64_t(a), std::uint64_t(b)};
    }

    /// Before any particle: every wall particle inside the domain, and where each terrain
    /// leaves the domain without ground (outside its grid, or on NODATA cells).
    void check_geometry(Simulation& sim) override {
        const Domain& d = sim.domain();
        for (const auto& s : shapes_) {
            if (s.type == Shape::mesh) {
                for (int a = 0; a < 3; ++a)
                    if (!periodic_[a] && (s.lo[a] < d.lo[a] || s.hi[a] > d.hi[a]))
                        throw Error(fmt::format(
                            "{}: '{}' reaches beyond the domain on axis {}: the mesh spans "
                            "{:.6g} to {:.6g} m, the domain {:.6g} to {:.6g} m (check its "
                            "scale and shift)",
                            s.line, s.where, "xyz"[a], s.lo[a], s.hi[a], d.lo[a], d.hi[a]));
                const Vec3d n = (s.hi - s.lo) / dp_;
                sim.store().check_room((n[0] + 1) * (n[1] + 1) * (n[2] + 1), "'" + s.where + "'");
                continue;
            }
            // The outermost lattice points make_tank and make_box place on each axis. A tank's
            // point is one outside its inner box: along an axis, the inner range [0, n) holds
            // points only when another axis has a wall (a floor alone spans no height).
            const auto n = counts(s, dp_);
            const bool tank = s.type == Shape::tank;
            for (int a = 0; a < 3; ++a) {
                if (periodic_[a])
                    continue;
                const bool lo_wall = tank && s.faces[2 * a], hi_wall = tank && s.faces[2 * a + 1];
                bool other_walls = !tank;
                for (int b = 0; tank && b < 3; ++b)
                    other_walls |= b != a && (s.faces[2 * b] || s.faces[2 * b + 1]);
                if (!other_walls && !lo_wall && !hi_wall)
                    continue; // no particle has a coordinate on this axis
                const long i0 = lo_wall ? -s.layers : other_walls ? 0 : n[a];
                const long i1 = hi_wall ? n[a] + s.layers - 1 : other_walls ? n[a] - 1 : -1;
                const double x0 = coord(s, n, a, i0), x1 = coord(s, n, a, i1);
                if (x0 < d.lo[a] || !(x1 < d.hi[a]))
                    throw Error(fmt::format(
                        "{}: '{}' puts wall particles outside the domain on axis {}: they reach "
                        "{:.6g} to {:.6g} m, the domain is {:.6g} to {:.6g} m{}",
                        s.line, s.where, "xyz"[a], x0, x1, d.lo[a], d.hi[a],
                        tank ? fmt::format(" (a tank's {} layers of dp lie beyond its min/max)",
                                           s.layers)
                             : std::string()));
            }
        }
        for (const auto& t : terrains_)
            check_coverage(d, t);
    }

    void create_particles(Simulation& sim) override {
        for (const auto& s : shapes_) {
            if (s.type == Shape::tank)
                make_tank(sim, s);
            else if (s.type == Shape::box)
                make_box(sim, s);
            else
                make_mesh(sim, s);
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
            long columns = 0;
            std::set<std::array<long, 3>> cells;
            for (long j = 0; j < n[1]; ++j)
                for (long i = 0; i < n[0]; ++i) {
                    const double x = d.lo[0] + (i + 0.5) * dp_, y = d.lo[1] + (j + 0.5) * dp_;
                    const auto zs = t.z(x, y);
                    const auto g = t.grid.gradient(x - t.shift[0], y - t.shift[1]);
                    if (!zs || !g)
                        continue; // reported by check_coverage()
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
                    // The ghost (mDBC): mirrored across the plane of the terrain's slope
                    // through the column's surface, half a step above its top particle (where
                    // the fluid's lattice begins).
                    const long top = std::min(k1, n[2] - 1);
                    const Vec3d up = Vec3d(-g->first, -g->second, 1.0).normalized();
                    const double surface = d.lo[2] + double(top + 1) * dp_;
                    bool any = false;
                    for (long k = std::max(k0, 0L); k <= top; ++k) {
                        cells.insert({i, j, k});
                        const double z = d.lo[2] + (k + 0.5) * dp_;
                        add(sim, Vec3d(x, y, z), Vec3d::UnitZ(), 2 * (surface - z) * up[2] * up);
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
                      "{:.4g} to {:.4g} m",
                      t.where, made, columns, t.layers, t.grid.min_value() + t.shift[2],
                      t.grid.max_value() + t.shift[2]);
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

    /// Is x inside a box or a mesh, beyond a tank's walled face (within its outer layers) or in a
    /// terrain (below dp/2 over the top particle of its lattice column), or on the fluid side
    /// closer than c to one of those surfaces? With c = dp/2 these are the fluid particles closer
    /// than dp to where wall particles sit.
    bool solid(const Vec3d& x, double c) const {
        for (const auto& s : shapes_)
            if (solid(s, x, c))
                return true;
        for (const auto& t : terrains_)
            if (solid(t, x, c))
                return true;
        return false;
    }
    bool solid(const Shape& s, const Vec3d& x, double c) const {
        const double e = 1e-9 * dp_;
        const double half = 0.5 * dp_;
        if (s.type == Shape::box)
            return (x.array() > s.lo.array() - c + e).all() &&
                   (x.array() < s.hi.array() + c - e).all();
        if (s.type == Shape::mesh)
            return s.surface->inside(x) || (c > e && s.surface->distance(x, c) < c - e);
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
        return within_outer && !in_fluid_region;
    }
    /// Terrain: the top particle of x's lattice column (below the surface, within dp of it)
    /// stands for the surface, as a tank's outer layer does for its face.
    bool solid(const Terrain& t, const Vec3d& x, double c) const {
        const auto top = top_particle(t, x);
        return top && x[2] < *top + 0.5 * dp_ + c - 1e-9 * dp_;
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
    /// boundary.mdbc: every wall particle's density, pressure and (zero) density rate from its
    /// ghost node (boundary/mdbc.hpp).
    void mdbc(NodeContext& c) {
        const auto n =
            mdbc_walls(c.read(sim_->cell_list()), c.read<Vec3d>(pos_), c.read<std::uint8_t>(kind_),
                       c.read<Vec3f>(ghost_), c.write<float>(rho_), c.write<float>(pressure_),
                       c.write<float>(drho_), c.write<Vec3f>(velocity_), mdbc_params_);
        mdbc_count_[0] += n[0];
        mdbc_count_[1] += n[1];
    }

    /// The domain's lattice columns (as make_terrains() walks them) where the terrain has no
    /// surface: outside its grid, or next to a NODATA cell. None covered is an error; NODATA
    /// holes are a warning with where they are (fluid above them falls through the terrain to
    /// the domain's floor and is excluded).
    void check_coverage(const Domain& d, const Terrain& t) const {
        const long nx = static_cast<long>(std::floor((d.hi[0] - d.lo[0]) / dp_ + 1e-9));
        const long ny = static_cast<long>(std::floor((d.hi[1] - d.lo[1]) / dp_ + 1e-9));
        struct Holes {
            long count = 0;
            double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
            void add(double x, double y) {
                ++count;
                x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y),
                y1 = std::max(y1, y);
            }
        } outside, nodata;
        for (long j = 0; j < ny; ++j)
            for (long i = 0; i < nx; ++i) {
                const double x = d.lo[0] + (i + 0.5) * dp_, y = d.lo[1] + (j + 0.5) * dp_;
                if (t.z(x, y))
                    continue;
                (t.grid.covers(x - t.shift[0], y - t.shift[1]) ? nodata : outside).add(x, y);
            }
        const long columns = nx * ny;
        const auto& g = t.grid;
        const double gx0 = g.x0() - 0.5 * g.cellsize() + t.shift[0];
        const double gy0 = g.y0() - 0.5 * g.cellsize() + t.shift[1];
        const double gx1 = gx0 + double(g.cols()) * g.cellsize();
        const double gy1 = gy0 + double(g.rows()) * g.cellsize();
        if (outside.count + nodata.count == columns)
            throw Error(fmt::format(
                "{}: '{}' gives no ground anywhere in the domain: its grid spans x {:.6g} to "
                "{:.6g}, y {:.6g} to {:.6g} m (after shift), the domain x {:.6g} to {:.6g}, y "
                "{:.6g} to {:.6g} m{} (check the grid's corner, cellsize, `shift` and [domain])",
                t.line, t.where, gx0, gx1, gy0, gy1, d.lo[0], d.hi[0], d.lo[1], d.hi[1],
                nodata.count ? ", and the part inside is NODATA" : ""));
        if (nodata.count)
            log::warn("boundary: terrain '{}' ({}): {} of the domain's {} lattice columns fall "
                      "on NODATA cells, within x {:.6g} to {:.6g}, y {:.6g} to {:.6g} m: no "
                      "ground there; fluid over them falls to the domain's floor and is "
                      "excluded (fill the holes in the grid if that is not meant)",
                      t.where, t.line, nodata.count, columns, nodata.x0, nodata.x1, nodata.y0,
                      nodata.y1);
        if (outside.count)
            log::info("boundary: terrain '{}': {} of the domain's {} lattice columns lie "
                      "outside its grid (x {:.6g} to {:.6g}, y {:.6g} to {:.6g} m): no ground "
                      "there",
                      t.where, outside.count, columns, gx0, gx1, gy0, gy1);
    }

    Shape check(const Simulation&, const Section& t, Shape s) {
        for (int a = 0; a < 3; ++a)
            if (!(s.hi[a] > s.lo[a]))
                t.fail("max", "must be greater than min on every axis");
        s.where = t.path();
        s.line = t.where();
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
                    // can land there. A periodic axis has no ends. The ghost: the point
                    // mirrored across each face it lies beyond (across an edge or a corner, the
                    // image through it).
                    const Vec3d x = point(s, n, i, j, k);
                    Vec3d nrm = Vec3d::Zero(), ghost = Vec3d::Zero();
                    for (int a = 0; a < 3; ++a) {
                        if (idx[a] < 0)
                            ghost[a] = 2 * (s.lo[a] - x[a]);
                        else if (idx[a] >= n[a])
                            ghost[a] = 2 * (s.hi[a] - x[a]);
                        nrm[a] = idx[a] < 0 ? 1.0 : idx[a] >= n[a] ? -1.0 : 0.0;
                        if (periodic_[a])
                            continue;
                        if (idx[a] == n[a] - 1 && !s.faces[2 * a + 1])
                            nrm[a] += 1.0;
                        if (idx[a] == 0 && !s.faces[2 * a])
                            nrm[a] -= 1.0;
                    }
                    add(sim, x, nrm, ghost);
                }
    }

    /// nrm: the sum of the unit normals of the faces the particle belongs to (components -1, 0,
    /// 1): a unit vector on a face, length sqrt 2 or sqrt 3 on an edge or corner (the contact
    /// law reads it that way, modules/blocks/contact.hpp).
    /// ghost: x_g - x, the particle's mirror image across its shape's surface (mDBC only;
    /// zero: none, a particle no fluid reaches). A mirror that lands in another wall (the floor
    /// under an obstacle, an obstacle's base against the floor) gives way to the nearest
    /// fluid-side points (nearest_open_ghost), for every shape alike.
    void add(Simulation& sim, const Vec3d& x, const Vec3d& nrm, Vec3d ghost) {
        const Index p = sim.store().add(Kind::boundary, x);
        if (sim.store().field(normal_).stored())
            sim.store().get<Vec3f>(normal_)[p] = nrm.cast<float>();
        if (!mdbc_)
            return;
        if (ghost != Vec3d::Zero() && solid(x + ghost, 0.0))
            ghost = nearest_open_ghost(x);
        sim.store().get<Vec3f>(ghost_)[p] = ghost.cast<float>();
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
                    const Vec3d x = point(s, n, i, j, k);
                    add(sim, x, nrm, mdbc_ ? box_ghost(s, n, idx, x) : Vec3d::Zero());
                }
    }

    /// The ghost of a box's particle at lattice index idx (position x): mirrored across its
    /// nearest face that the fluid can reach, or across two or three of them at once where they
    /// are equally near (an edge, a corner). A face that rests on another wall (a box standing
    /// on a tank's floor: the mirror point lies in the floor) faces no fluid and is passed over;
    /// no face left gives no ghost (the wall takes rho0).
    Vec3d box_ghost(const Shape& s, const std::array<long, 3>& n, const long (&idx)[3],
                    const Vec3d& x) const {
        struct Face {
            long steps;
            int axis;
            double to; ///< the mirror offset along the axis
        };
        std::array<Face, 6> faces;
        for (int a = 0; a < 3; ++a) {
            faces[2 * a] = {idx[a], a, 2 * (s.lo[a] - x[a])};
            faces[2 * a + 1] = {n[a] - 1 - idx[a], a, 2 * (s.hi[a] - x[a])};
        }
        long best = std::numeric_limits<long>::max();
        std::array<bool, 6> open{};
        for (int f = 0; f < 6; ++f) {
            Vec3d m = x;
            m[faces[f].axis] += faces[f].to;
            open[f] = !solid(m, 0.0);
            if (open[f])
                best = std::min(best, faces[f].steps);
        }
        Vec3d ghost = Vec3d::Zero();
        for (int f = 0; f < 6; ++f)
            if (open[f] && faces[f].steps == best && ghost[faces[f].axis] == 0)
                ghost[faces[f].axis] = faces[f].to;
        // No open face: add() looks for the nearest fluid-side points (an edge's or a corner's
        // combined mirror in another wall too).
        return ghost == Vec3d::Zero() ? nearest_open_ghost(x) : ghost;
    }

    /// The ghost of a wall particle whose mirror across its own faces lies in another wall (a
    /// tank's floor under an obstacle's edge, an obstacle's base against the floor): towards the
    /// nearest fluid-side points of the dp lattice around it (the mean of those equally near),
    /// mirrored across the interface half a step before them. Nothing fluid-side within three
    /// steps gives no ghost (the wall takes rho0: no fluid reaches it either).
    Vec3d nearest_open_ghost(const Vec3d& x) const {
        constexpr int R = 3;
        long best = std::numeric_limits<long>::max();
        Vec3d sum = Vec3d::Zero();
        for (int k = -R; k <= R; ++k)
            for (int j = -R; j <= R; ++j)
                for (int i = -R; i <= R; ++i) {
                    const long d2 = long(i) * i + long(j) * j + long(k) * k;
                    if (d2 == 0 || d2 > best)
                        continue;
                    if (solid(x + dp_ * Vec3d(i, j, k), 0.0))
                        continue;
                    if (d2 < best) {
                        best = d2;
                        sum.setZero();
                    }
                    sum += Vec3d(i, j, k);
                }
        if (sum == Vec3d::Zero())
            return Vec3d::Zero();
        const Vec3d dir = sum.normalized();
        return 2 * (std::sqrt(double(best)) - 0.5) * dp_ * dir;
    }

    /// A mesh's particles: the domain's dp lattice (as terrain's) inside the surface; with
    /// layers > 0 only those within `layers` lattice steps of an outside point on any axis
    /// (a Chebyshev band, as a box's shell is). Each particle's normal is the sum of the unit
    /// directions in which an outside point is nearest (a box's rule).
    void make_mesh(Simulation& sim, const Shape& s) {
        const Domain& d = sim.domain();
        std::array<long, 3> i0, n;
        for (int a = 0; a < 3; ++a) {
            const long dom = static_cast<long>(std::floor((d.hi[a] - d.lo[a]) / dp_ + 1e-9));
            i0[a] = std::clamp(static_cast<long>(std::floor((s.lo[a] - d.lo[a]) / dp_ - 0.5)), 0L,
                               dom - 1);
            const long i1 = std::clamp(
                static_cast<long>(std::ceil((s.hi[a] - d.lo[a]) / dp_ - 0.5)), 0L, dom - 1);
            n[a] = i1 - i0[a] + 1;
        }
        const Vec3d o = d.lo + dp_ * Vec3d(double(i0[0]), double(i0[1]), double(i0[2]));
        const std::vector<char> in = s.surface->sample(o, dp_, n);
        auto at = [&](long i, long j, long k) -> bool {
            if (i < 0 || j < 0 || k < 0 || i >= n[0] || j >= n[1] || k >= n[2])
                return false;
            return in[std::size_t((k * n[1] + j) * n[0] + i)] != 0;
        };
        // Steps from (i, j, k) to the first outside point along each of the 6 directions,
        // up to `cap` (cap + 1: none that near).
        const long cap = s.layers > 0 ? s.layers : 8;
        auto steps = [&](long i, long j, long k, int a, long side) {
            for (long m = 1; m <= cap; ++m) {
                std::array<long, 3> q{i, j, k};
                q[a] += side * m;
                if (!at(q[0], q[1], q[2]))
                    return m;
            }
            return cap + 1;
        };
        const bool normals = sim.store().field(normal_).stored();
        const std::size_t before = sim.store().size();
        for (long k = 0; k < n[2]; ++k)
            for (long j = 0; j < n[1]; ++j)
                for (long i = 0; i < n[0]; ++i) {
                    if (!at(i, j, k))
                        continue;
                    std::array<long, 6> m;
                    for (int a = 0; a < 3; ++a)
                        for (int sd = 0; sd < 2; ++sd)
                            m[2 * a + sd] = steps(i, j, k, a, sd ? 1 : -1);
                    const long near = *std::min_element(m.begin(), m.end());
                    if (s.layers > 0 && near > s.layers)
                        continue; // deeper than the shell
                    Vec3d nrm = Vec3d::Zero(), ghost = Vec3d::Zero();
                    if ((normals || mdbc_) && near <= cap)
                        for (int a = 0; a < 3; ++a)
                            nrm[a] =
                                (m[2 * a + 1] == near ? 1.0 : 0.0) - (m[2 * a] == near ? 1.0 : 0.0);
                    // The ghost: across the surface of the lattice's solid, which lies half a
                    // step before the first outside point (near - 1/2 steps away), along each
                    // direction in which that point is nearest. A point deeper than `cap` keeps
                    // itself (no fluid reaches its ghost).
                    if (near <= cap)
                        ghost = (2 * (double(near) - 0.5) * dp_) * nrm;
                    const Vec3d x = o + dp_ * Vec3d(i + 0.5, j + 0.5, k + 0.5);
                    add(sim, x, nrm.squaredNorm() > 0 ? nrm : Vec3d::UnitZ(), ghost);
                }
        log::info("boundary: mesh '{}': {} particles ({})", s.where, sim.store().size() - before,
                  s.layers ? std::to_string(s.layers) + " layers" : std::string("solid"));
    }

    std::vector<Shape> shapes_;
    std::vector<Terrain> terrains_;
    double dp_ = 0, rho0_ = 1000;
    // mDBC ([boundary] condition = "mdbc").
    bool mdbc_ = false;
    int mdbc_layers_ = 3; ///< the layers that hold the kernel's reach
    MdbcParams mdbc_params_;
    std::array<std::uint64_t, 2> mdbc_count_{0, 0}; ///< ghost evaluations: corrected, Shepard
    Simulation* sim_ = nullptr;
    std::array<bool, 3> periodic_{false, false, false};
    Vec3d domain_lo_ = Vec3d::Zero();
    FieldId rho_ = 0, kind_ = 0, normal_ = 0, pos_ = 0, ghost_ = 0, pressure_ = 0, drho_ = 0,
            velocity_ = 0;
};

} // namespace

void register_module_boundary(Registry& r) {
    r.add("boundary", [] { return std::make_unique<BoundaryModule>(); });
}

} // namespace sabo
