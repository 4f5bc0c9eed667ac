#include "blocks/blocks_setup.hpp"
#include "boundary/wall_geometry.hpp"

#include "core/log.hpp"
#include "runtime/simulation.hpp"

#include <algorithm>
#include <set>
#include <unordered_map>

namespace sabo::blocks {

Structure read_structure(const Simulation& sim, Section& t, int k, const BlockSystem& sys) {
    Structure S;
    S.name = t.string("name", "structure" + std::to_string(k));
    S.line = t.where();
    if (t.has("mesh")) {
        // A closed STL / OBJ surface: its inside on the lattice from its bounds' minimum.
        if (t.has("min") || t.has("max"))
            t.fail("mesh", "replaces min and max: give one or the other");
        S.mesh = std::make_shared<const TriMesh>(load_mesh(t, "mesh"));
        S.lo = S.mesh->lo();
        S.hi = S.mesh->hi();
    } else {
        S.lo = t.vec3("min");
        S.hi = t.vec3("max");
    }
    for (int a = 0; a < 3; ++a)
        if (!(S.hi[a] > S.lo[a]))
            t.fail("max", "must be greater than min on every axis");
    const Domain& d = sim.domain();
    for (int a = 0; a < 3; ++a)
        if (S.lo[a] < d.lo[a] - 1e-12 || S.hi[a] > d.hi[a] + 1e-12)
            t.fail(S.lo[a] < d.lo[a] - 1e-12 ? "min" : "max",
                   "lies outside the domain on axis " + std::string(1, "xyz"[a]));
    const Vec3d split = t.vec3("split", Vec3d(1, 1, 1));
    for (int a = 0; a < 3; ++a) {
        if (!(split[a] >= 1) || split[a] != std::floor(split[a]))
            t.fail("split", "must be 3 integers >= 1 (blocks along x, y, z)");
        S.split[a] = static_cast<long>(split[a]);
    }
    S.density = t.number("density", Range::gt(0).because("kg/m^3"));
    S.E = t.number("E", Range::gt(0).because("Young's modulus, Pa"));
    S.nu = t.number("nu", Range::ge(0).lt(0.5).because("Poisson's ratio"));
    S.restitution = t.number("restitution", Range::gt(0).le(1), 0.5);
    S.floor_restitution = t.number("floor_restitution", Range::gt(0).le(1), S.restitution);
    S.friction = t.number("friction", Range::ge(0).because("Coulomb coefficient"), 0.5);
    S.floor_friction =
        t.number("floor_friction", Range::ge(0).because("Coulomb coefficient"), S.friction);
    S.velocity = t.vec3("velocity", Vec3d::Zero());
    S.angular_velocity = t.vec3("angular_velocity", Vec3d::Zero());
    S.cut_by_walls = t.boolean("cut_by_walls", false);
    S.flow = t.vec3("flow_direction", Vec3d::UnitX());
    if (!(S.flow.norm() > 0))
        t.fail("flow_direction", "must be a non-zero vector (the direction of the flow)");
    S.flow.normalize();
    if (sys.find(S.name) >= 0)
        t.fail("name", "'" + S.name + "' is used by another structure");
    return S;
}

std::optional<LoadSpec> read_structure_load(Section& t, int structure) {
    LoadSpec l;
    l.structure = structure;
    l.force = t.vec3("load", Vec3d::Zero());
    l.start = t.number("load_start", Range::ge(0).because("s"), 0.0);
    if (l.force == Vec3d::Zero())
        return std::nullopt;
    return l;
}

LoadSpec read_load(Section& t, const BlockSystem& sys) {
    LoadSpec l;
    const std::string name = t.string("structure");
    l.structure = sys.find(name);
    if (l.structure < 0)
        t.fail("structure", "no [[structure]] is named '" + name + "'");
    const auto& S = sys.structures[l.structure];
    if (t.has("block")) {
        const Vec3d c = t.vec3("block");
        std::array<long, 3> cell;
        for (int a = 0; a < 3; ++a) {
            if (c[a] != std::floor(c[a]) || c[a] < 0 || c[a] >= double(S.split[a]))
                t.fail("block", "must be 3 integers, the block's place in the structure's "
                                "split grid (0 <= i < split)");
            cell[a] = static_cast<long>(c[a]);
        }
        l.cell = cell;
    }
    l.force = t.vec3("force", Vec3d::Zero());
    l.rate = t.vec3("rate", Vec3d::Zero());
    l.start = t.number("start", Range::ge(0).because("s"), 0.0);
    if (t.has("point"))
        l.point = t.vec3("point");
    if (l.force == Vec3d::Zero() && l.rate == Vec3d::Zero())
        t.fail("force", "a [[load]] needs a non-zero force or rate");
    return l;
}

std::array<long, 3> lattice(const Structure& S, double dp) {
    std::array<long, 3> n;
    for (int a = 0; a < 3; ++a)
        n[a] = static_cast<long>(std::floor((S.hi[a] - S.lo[a]) / dp + 1e-9));
    return n;
}

void check_geometry(Simulation& sim, const BlockSystem& sys) {
    const double dp = sys.dp;
    const auto& walls = sim.shared<WallGeometry>("walls");
    const auto& all = sys.structures;
    double total = 0; // lattice points of the structures' boxes: an upper bound
    for (const auto& S : all) {
        const auto n = lattice(S, dp);
        total += double(n[0]) * double(n[1]) * double(n[2]);
    }
    sim.store().check_room(total, "the structures");
    for (std::size_t s = 0; s < all.size(); ++s) {
        const auto& S = all[s];
        const auto n = lattice(S, dp);
        for (int a = 0; a < 3; ++a)
            if (n[a] < S.split[a])
                throw Error(fmt::format("{}: structure '{}' is {} particles along {}, fewer "
                                        "than its split {} (dp = {:.6g})",
                                        S.line, S.name, n[a], "xyz"[a], S.split[a], dp));
        // Boxes only: meshes whose bounds overlap may still be apart (the particle check
        // after set-up sees them).
        for (std::size_t o = 0; o < s; ++o)
            if (!S.mesh && !all[o].mesh && (S.lo.array() < all[o].hi.array()).all() &&
                (all[o].lo.array() < S.hi.array()).all())
                throw Error(S.line + ": structure '" + S.name + "' overlaps structure '" +
                            all[o].name + "' (" + all[o].line + "): their boxes share a volume");
        std::vector<char> inside;
        if (S.mesh)
            inside = S.mesh->sample(S.lo, dp, n);
        const auto in = walls.overlap(S.lo, dp, n, 0.0, 1e9, S.mesh ? &inside : nullptr);
        if (!S.cut_by_walls && in.fraction > 0)
            throw Error(fmt::format("{}: structure '{}': {:.1f} % of it lies in wall "
                                    "material ({}): move it clear, or set cut_by_walls = true "
                                    "to remove that part",
                                    S.line, S.name, 100 * in.fraction, join(in.walls)));
        if (S.cut_by_walls && in.fraction == 1)
            throw Error(S.line + ": structure '" + S.name + "' lies entirely in wall material (" +
                        join(in.walls) + "): cut_by_walls would leave nothing of it");
    }
}

void create_particles(Simulation& sim, BlockSystem& sys, const SetupFields& f) {
    const double dp = sys.dp;
    auto& st = sim.store();
    std::uint32_t slot = 0;
    for (std::size_t s = 0; s < sys.structures.size(); ++s) {
        auto& S = sys.structures[s];
        S.first_body = static_cast<int>(sys.bodies.size());
        S.bodies = static_cast<int>(S.split[0] * S.split[1] * S.split[2]);
        const auto n = lattice(S, dp);
        const std::vector<char> in = S.mesh ? S.mesh->sample(S.lo, dp, n) : std::vector<char>();
        // Blocks in x-fastest order; each block's particles get consecutive slots.
        for (long bk = 0; bk < S.split[2]; ++bk)
            for (long bj = 0; bj < S.split[1]; ++bj)
                for (long bi = 0; bi < S.split[0]; ++bi) {
                    Body body;
                    body.structure = static_cast<int>(s);
                    body.cell = {bi, bj, bk};
                    body.slot_begin = slot;
                    const int id = static_cast<int>(sys.bodies.size());
                    auto range = [&](int a, long c) {
                        return std::pair<long, long>{c * n[a] / S.split[a],
                                                     (c + 1) * n[a] / S.split[a]};
                    };
                    const auto [i0, i1] = range(0, bi);
                    const auto [j0, j1] = range(1, bj);
                    const auto [k0, k1] = range(2, bk);
                    body.face = double(std::max(
                        {(i1 - i0) * (j1 - j0), (j1 - j0) * (k1 - k0), (i1 - i0) * (k1 - k0)}));
                    for (long k = k0; k < k1; ++k)
                        for (long j = j0; j < j1; ++j)
                            for (long i = i0; i < i1; ++i) {
                                if (S.mesh && !in[std::size_t((k * n[1] + j) * n[0] + i)])
                                    continue;
                                const Vec3d x = S.lo + dp * Vec3d(i + 0.5, j + 0.5, k + 0.5);
                                if (!sim.domain().inside(x))
                                    throw Error(sim.config().file() + ": structure '" + S.name +
                                                "' has particles outside the domain");
                                const Index p = st.add(Kind::block, x);
                                st.get<std::int32_t>(f.block_id)[p] = id;
                                st.get<std::int32_t>(f.slot)[p] = static_cast<std::int32_t>(slot++);
                            }
                    body.slot_end = slot;
                    if (body.slot_end == body.slot_begin)
                        throw Error(fmt::format(
                            "{}: block ({}, {}, {}) of structure '{}' has no particle: its "
                            "mesh leaves that cell of the split grid empty (split it coarser)",
                            S.line, bi, bj, bk, S.name));
                    sys.bodies.push_back(body);
                    sys.wrench.emplace_back();
                }
    }
}

namespace {

/// Wall and block particles near the structures, hashed in cells of dp.
class SolidGrid {
public:
    /// The wall particles (and, unless only_cut, the block particles) within 2 dp of the boxes
    /// of the structures (only_cut: of those with cut_by_walls).
    SolidGrid(const Simulation& sim, const BlockSystem& sys, bool only_cut)
        : lo_(sim.domain().lo), dp_(sys.dp) {
        const auto& st = sim.store();
        const auto kind = st.kinds();
        const auto pos = st.positions();
        Vec3d lo = Vec3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
        for (const auto& S : sys.structures)
            if (!only_cut || S.cut_by_walls) {
                lo = lo.cwiseMin(S.lo - Vec3d::Constant(2 * dp_));
                hi = hi.cwiseMax(S.hi + Vec3d::Constant(2 * dp_));
            }
        for (Index i = 0; i < st.size(); ++i)
            if ((kind[i] == kWall || (kind[i] == kBlock && !only_cut)) &&
                (pos[i].array() >= lo.array()).all() && (pos[i].array() <= hi.array()).all())
                grid_[key(cell(pos[i]))].push_back(i);
    }
    /// Calls f(j) for the particles of the grid in the 27 cells around x.
    template <class F> void near(const Vec3d& x, F f) const {
        const Cell c = cell(x);
        for (std::int64_t dz = -1; dz <= 1; ++dz)
            for (std::int64_t dy = -1; dy <= 1; ++dy)
                for (std::int64_t dx = -1; dx <= 1; ++dx) {
                    auto it = grid_.find(key({c[0] + dx, c[1] + dy, c[2] + dz}));
                    if (it != grid_.end())
                        for (Index j : it->second)
                            f(j);
                }
    }

private:
    using Cell = std::array<std::int64_t, 3>;
    Cell cell(const Vec3d& x) const {
        const Vec3d c = ((x - lo_) / dp_).array().floor();
        return {std::int64_t(c[0]), std::int64_t(c[1]), std::int64_t(c[2])};
    }
    static std::uint64_t key(const Cell& c) {
        // 21 bits per axis: domains up to 2 million dp long.
        auto u = [](std::int64_t v) { return std::uint64_t(v) & 0x1fffff; };
        return u(c[0]) | (u(c[1]) << 21) | (u(c[2]) << 42);
    }
    Vec3d lo_;
    double dp_;
    std::unordered_map<std::uint64_t, std::vector<Index>> grid_;
};

} // namespace

void cut_by_walls(Simulation& sim, BlockSystem& sys, const SetupFields& f) {
    bool any = false;
    for (const auto& S : sys.structures)
        any |= S.cut_by_walls;
    if (!any)
        return;
    const double dp = sys.dp;
    const SolidGrid walls(sim, sys, true);
    const auto& geometry = sim.shared<WallGeometry>("walls");
    auto& st = sim.store();
    const auto kind = st.kinds();
    const auto pos = st.positions();
    const auto bid = st.get<std::int32_t>(f.block_id);
    const double lim2 = dp * dp * (1 - 1e-6);
    std::vector<char> drop(st.size(), 0);
    for (Index i = 0; i < st.size(); ++i)
        if (kind[i] == kBlock && sys.structures[sys.bodies[bid[i]].structure].cut_by_walls) {
            // In wall material (below a terrain surface: farther from its particles than dp
            // when deeper than its layers) or closer than dp to a wall particle.
            drop[i] = geometry.contains(pos[i], 0.0);
            walls.near(pos[i], [&](Index j) { drop[i] |= (pos[i] - pos[j]).squaredNorm() < lim2; });
        }
    const std::size_t removed = sim.remove_particles([&](Index i) { return drop[i] != 0; });
    // Slots again consecutive per body, in the old order.
    const auto kind2 = st.kinds();
    auto slot = st.get<std::int32_t>(f.slot);
    const auto bid2 = st.get<std::int32_t>(f.block_id);
    std::vector<std::pair<std::int32_t, Index>> order;
    for (Index i = 0; i < st.size(); ++i)
        if (kind2[i] == kBlock)
            order.push_back({slot[i], i});
    std::sort(order.begin(), order.end());
    std::vector<std::uint32_t> count(sys.bodies.size(), 0);
    for (std::size_t s = 0; s < order.size(); ++s) {
        slot[order[s].second] = static_cast<std::int32_t>(s);
        ++count[bid2[order[s].second]];
    }
    std::uint32_t next = 0;
    for (std::size_t b = 0; b < sys.bodies.size(); ++b) {
        Body& body = sys.bodies[b];
        if (count[b] == 0)
            throw Error(sim.config().file() + ": block " + std::to_string(b) + " (cell " +
                        std::to_string(body.cell[0]) + ", " + std::to_string(body.cell[1]) + ", " +
                        std::to_string(body.cell[2]) + ") of structure '" +
                        sys.structures[body.structure].name +
                        "' lies entirely inside walls (cut_by_walls): change its split or box");
        body.slot_begin = next;
        next += count[b];
        body.slot_end = next;
    }
    log::info("blocks: cut {} block particles closer than dp to walls (cut_by_walls)", removed);
}

void find_surface(const ParticleStore& st, const BlockSystem& sys, const SetupFields& f,
                  ContactTables& ct) {
    const auto kind = st.kinds();
    const auto pos = st.positions();
    const auto slot = st.get<std::int32_t>(f.slot);
    const auto bid = st.get<std::int32_t>(f.block_id);
    std::vector<std::set<std::array<long, 3>>> lattice(sys.bodies.size());
    auto cell = [&](Index i) {
        const Vec3d c =
            ((pos[i] - sys.structures[sys.bodies[bid[i]].structure].lo) / sys.dp).array().floor();
        return std::array<long, 3>{long(c[0]), long(c[1]), long(c[2])};
    };
    std::size_t n = 0;
    for (Index i = 0; i < st.size(); ++i)
        if (kind[i] == kBlock) {
            lattice[bid[i]].insert(cell(i));
            ++n;
        }
    ct.surface.assign(n, 0);
    for (Index i = 0; i < st.size(); ++i)
        if (kind[i] == kBlock) {
            const auto c = cell(i);
            const auto& mine = lattice[bid[i]];
            for (int a = 0; a < 3 && !ct.surface[slot[i]]; ++a)
                for (long d : {-1L, 1L}) {
                    auto o = c;
                    o[a] += d;
                    ct.surface[slot[i]] |= !mine.count(o);
                }
        }
    ct.row.assign(n, -1);
    ct.nrows = 0;
    for (std::size_t s = 0; s < n; ++s)
        if (ct.surface[s])
            ct.row[s] = static_cast<std::int32_t>(ct.nrows++);
}

void check_overlaps(const Simulation& sim, const BlockSystem& sys, const SetupFields& f) {
    const auto& st = sim.store();
    const auto kind = st.kinds();
    const auto pos = st.positions();
    const auto bid = st.get<std::int32_t>(f.block_id);
    const SolidGrid grid(sim, sys, false);
    const double lim2 = sys.dp * sys.dp * (1 - 1e-6);
    for (Index i = 0; i < st.size(); ++i) {
        if (kind[i] != kBlock)
            continue;
        grid.near(pos[i], [&](Index j) {
            if (j == i || (kind[j] == kBlock && bid[j] == bid[i]) ||
                (pos[i] - pos[j]).squaredNorm() >= lim2)
                return;
            const auto& S = sys.structures[sys.bodies[bid[i]].structure];
            const std::string other =
                kind[j] == kWall
                    ? std::string("a wall")
                    : "structure '" + sys.structures[sys.bodies[bid[j]].structure].name + "'";
            throw Error(S.line + ": structure '" + S.name + "' overlaps " + other +
                        " (particles closer than dp): move it clear" +
                        (kind[j] == kWall ? " or set cut_by_walls = true" : ""));
        });
    }
}

std::size_t remove_fluid_inside(Simulation& sim, const BlockSystem& sys) {
    const auto& st = sim.store();
    const double e = 1e-9 * sys.dp, half = 0.5 * sys.dp;
    const auto kind = st.kinds();
    const auto pos = st.positions();
    return sim.remove_particles([&](Index i) {
        if (kind[i] != kFluid)
            return false;
        for (const auto& S : sys.structures)
            if ((pos[i].array() > S.lo.array() - half + e).all() &&
                (pos[i].array() < S.hi.array() + half - e).all())
                return true;
        return false;
    });
}

} // namespace sabo::blocks
