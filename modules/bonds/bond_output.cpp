// The bonds' tallies and bonds.h5 (see bond_table.hpp).
#include "bonds/bond_table.hpp"

#include "io/output.hpp"

#include <algorithm>
#include <limits>
#include <map>
#include <numeric>
#include <optional>
#include <tuple>

namespace sabo::bonds {

std::vector<Counts> counts(const std::vector<Bond>& bonds, const std::vector<BondState>& states,
                           const std::vector<char>& bonded) {
    std::vector<Counts> out;
    std::vector<int> row(bonded.size(), -1);
    for (std::size_t s = 0; s < bonded.size(); ++s)
        if (bonded[s]) {
            row[s] = int(out.size());
            out.push_back({int(s)});
        }
    for (std::size_t i = 0; i < bonds.size(); ++i) {
        Counts& c = out[row[bonds[i].structure]];
        const auto& s = states[i];
        ++c.total;
        if (s.broken != BreakMode::none) {
            ++c.broken;
            if (c.first_break < 0 || s.break_time < c.first_break)
                c.first_break = s.break_time;
        } else if (s.up > 0) {
            ++c.yielded;
        } else {
            ++c.intact;
        }
    }
    return out;
}

std::vector<Interface> interfaces(const std::vector<Bond>& bonds,
                                  const std::vector<BondState>& states) {
    std::map<std::tuple<int, int, int>, Interface> by;
    for (std::size_t i = 0; i < bonds.size(); ++i) {
        const Bond& b = bonds[i];
        Interface& f = by[{b.structure, b.a, b.b}];
        f.structure = b.structure;
        f.a = b.a;
        f.b = b.b;
        f.shift = b.shift;
        ++f.total;
        const BondState& s = states[i];
        if (s.broken == BreakMode::none)
            continue;
        ++f.broken;
        ++(s.broken == BreakMode::tension ? f.tension : f.shear);
        f.first_break = f.first_break < 0 ? s.break_time : std::min(f.first_break, s.break_time);
        f.last_break = std::max(f.last_break, s.break_time);
    }
    std::vector<Interface> out;
    for (auto& [key, f] : by)
        out.push_back(f);
    return out;
}

double offset(const std::vector<Body>& bodies, const Interface& f) {
    const Body& A = bodies[f.a];
    if (f.b < 0)
        return (A.R - A.R0).norm();
    const Body& B = bodies[f.b];
    const Vec3d now = A.offset(B.R + f.shift);
    const Vec3d then = A.q_init.conjugate() * (B.R0 + f.shift - A.R0);
    return (now - then).norm();
}

std::string partner(int b) {
    return b < 0 ? std::string("the foundation") : "block " + std::to_string(b);
}

std::pair<double, std::size_t> first_break(const std::vector<BondState>& states) {
    std::pair<double, std::size_t> best{std::numeric_limits<double>::infinity(), 0};
    for (std::size_t i = 0; i < states.size(); ++i)
        if (states[i].broken != BreakMode::none && states[i].break_time < best.first)
            best = {states[i].break_time, i};
    return best;
}

void write_breaks(const std::filesystem::path& dir, double t, const std::vector<Bond>& bonds,
                  const std::vector<BondState>& state) {
    std::vector<std::size_t> order;
    for (std::size_t i = 0; i < state.size(); ++i)
        if (state[i].broken != BreakMode::none)
            order.push_back(i);
    std::stable_sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) {
        return state[x].break_time < state[y].break_time;
    });
    const std::size_t n = order.size();
    auto of = [&](auto value) {
        return [&, value](std::size_t r, std::size_t k) { return value(order[r], k); };
    };
    std::vector<SnapshotArray> arrays;
    arrays.push_back(make_array<double>(
        "time", n, 1, of([&](std::size_t i, std::size_t) { return state[i].break_time; })));
    arrays.push_back(make_array<double>("position", n, 3, of([&](std::size_t i, std::size_t k) {
                                            return state[i].break_position[int(k)];
                                        })));
    arrays.push_back(make_array<std::int32_t>(
        "structure", n, 1, of([&](std::size_t i, std::size_t) { return bonds[i].structure; })));
    arrays.push_back(make_array<std::int32_t>(
        "block_a", n, 1, of([&](std::size_t i, std::size_t) { return bonds[i].a; })));
    arrays.push_back(make_array<std::int32_t>(
        "block_b", n, 1, of([&](std::size_t i, std::size_t) { return bonds[i].b; })));
    arrays.push_back(make_array<std::uint64_t>(
        "particle_a", n, 1, of([&](std::size_t i, std::size_t) { return bonds[i].id_k; })));
    arrays.push_back(make_array<std::uint64_t>(
        "particle_b", n, 1, of([&](std::size_t i, std::size_t) { return bonds[i].id_l; })));
    arrays.push_back(make_array<std::uint8_t>("mode", n, 1, of([&](std::size_t i, std::size_t) {
                                                  return static_cast<std::uint8_t>(state[i].broken);
                                              })));
    arrays.push_back(make_array<std::int32_t>("connectivity", n, 1,
                                              [](std::size_t r, std::size_t) { return r; }));
    write_h5_arrays(dir / "bonds.h5", t, arrays);
    if (n == 0)
        return;
    XdmfPoints broken{"broken_bonds", "bonds.h5", n, std::nullopt, {}};
    for (const char* name : {"time", "structure", "block_a", "block_b", "mode"})
        for (const auto& a : arrays)
            if (a.name == name)
                broken.attributes.emplace_back(a.name, a.type, a.comps);
    write_file_atomic(dir / "bonds.xdmf", xdmf_points({broken}));
}

} // namespace sabo::bonds
