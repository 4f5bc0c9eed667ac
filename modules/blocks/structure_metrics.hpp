// What a hazard engineer asks of a structure under a debris flow, tracked over the run by the
// blocks module and written to run.json "metrics" (DESIGN.md "Outputs"):
// - front arrival: the first time the fluid's force on the structure reaches 1 % of its peak
//   (a splash that merely touches it does not count);
// - peak fluid force on the structure and when it happened;
// - deformation: how far the blocks moved relative to each other. For each pair of blocks that
//   are neighbours in the structure's split grid, the centre of one seen from the other's body
//   frame, against the same at t = 0: zero for any rigid motion of the whole structure
//   (sliding, tilting), the opening, sliding or turning of one block against its neighbour
//   otherwise. The largest over pairs and time is the structure's max deformation (m);
// - retained volume: the fraction of the fluid (by particle count, all fluid particles have
//   one mass) upstream of the structure at the end, "upstream" meaning behind the plane of its
//   most upstream point along its `flow_direction` at t = 0. Excluded fluid counts as gone.
#pragma once
#include "blocks/block_system.hpp"
#include "io/checkpoint.hpp"

#include <toml++/toml.h>

#include <cmath>
#include <limits>
#include <utility>
#include <vector>

namespace sabo {

class StructureMetrics {
public:
    static constexpr double kArrival = 0.01; ///< front arrival: |F| reaches this share of its peak

    /// After the bodies have their initial state. initial_fluid: fluid particles at t = 0.
    void initialize(const BlockSystem& sys, std::size_t initial_fluid) {
        initial_fluid_ = initial_fluid;
        per_.assign(sys.structures.size(), PerStructure{});
        for (std::size_t s = 0; s < sys.structures.size(); ++s) {
            const Structure& S = sys.structures[s];
            auto& m = per_[s];
            m.plane = std::numeric_limits<double>::infinity();
            for (int c = 0; c < 8; ++c) {
                const Vec3d corner((c & 1) ? S.hi[0] : S.lo[0], (c & 2) ? S.hi[1] : S.lo[1],
                                   (c & 4) ? S.hi[2] : S.lo[2]);
                m.plane = std::min(m.plane, corner.dot(S.flow));
            }
            for (int a = S.first_body; a < S.first_body + S.bodies; ++a)
                for (int b = a + 1; b < S.first_body + S.bodies; ++b) {
                    int steps = 0;
                    for (int k = 0; k < 3; ++k)
                        steps += std::abs(int(sys.bodies[a].cell[k] - sys.bodies[b].cell[k]));
                    if (steps == 1)
                        m.pairs.push_back({a, b, sys.bodies[a].offset(sys.bodies[b].R)});
                }
        }
    }

    /// After each corrector: t_rates is the time at which the step's fluid force was evaluated.
    void update(const BlockSystem& sys, double t_rates) {
        std::vector<Vec3d> force(per_.size(), Vec3d::Zero());
        for (std::size_t b = 0; b < sys.bodies.size(); ++b)
            force[sys.bodies[b].structure] += sys.wrench[b].F_fluid;
        for (std::size_t s = 0; s < per_.size(); ++s) {
            auto& m = per_[s];
            const double f = force[s].norm();
            // The rising part of the history: a later force can only raise the peak, so the
            // arrival is among the times at which the force was a new high.
            if (f > m.peak_force)
                m.rises.push_back({t_rates, f});
            if (f > m.peak_force) {
                m.peak_force = f;
                m.peak_time = t_rates;
            }
            for (const auto& p : m.pairs) {
                const Body& a = sys.bodies[p.a];
                const double d = (a.offset(sys.bodies[p.b].R) - p.d0).norm();
                m.max_deformation = std::max(m.max_deformation, d);
            }
        }
    }

    /// The fluid positions at the end (kind == fluid), and run.json's entries.
    template <class IsFluid, class Position>
    void report(const BlockSystem& sys, std::size_t n, IsFluid is_fluid, Position x,
                toml::table& metrics) const {
        toml::table per;
        double arrival = std::numeric_limits<double>::infinity(), deformation = 0;
        for (std::size_t s = 0; s < per_.size(); ++s) {
            const auto& m = per_[s];
            const Structure& S = sys.structures[s];
            std::size_t upstream = 0;
            for (std::size_t i = 0; i < n; ++i)
                if (is_fluid(i) && x(i).dot(S.flow) < m.plane)
                    ++upstream;
            toml::table t{{"peak_fluid_force", m.peak_force},
                          {"max_deformation", m.max_deformation},
                          {"retained_volume_fraction",
                           initial_fluid_ ? double(upstream) / double(initial_fluid_) : 0.0},
                          {"flow_direction", toml::array{S.flow[0], S.flow[1], S.flow[2]}}};
            if (m.peak_force > 0) {
                double first = m.peak_time;
                for (const auto& [tr, f] : m.rises)
                    if (f >= kArrival * m.peak_force) {
                        first = tr;
                        break;
                    }
                t.insert("front_arrival_time", first);
                t.insert("peak_fluid_force_time", m.peak_time);
                arrival = std::min(arrival, first);
            }
            deformation = std::max(deformation, m.max_deformation);
            if (s == 0)
                metrics.insert("retained_volume_fraction",
                               *t.get("retained_volume_fraction")->as_floating_point());
            per.insert(S.name, std::move(t));
        }
        if (per_.empty())
            return;
        metrics.insert("structures", std::move(per));
        metrics.insert("max_structure_deformation", deformation);
        if (std::isfinite(arrival))
            metrics.insert("front_arrival_time", arrival);
    }

    /// Checkpoints: the running maxima and the force history (the rest is set up again).
    void save(StateWriter& w) const {
        std::vector<double> peaks;
        std::vector<std::uint64_t> nrises;
        std::vector<std::pair<double, double>> rises;
        for (const auto& m : per_) {
            peaks.insert(peaks.end(), {m.peak_force, m.peak_time, m.max_deformation});
            nrises.push_back(m.rises.size());
            rises.insert(rises.end(), m.rises.begin(), m.rises.end());
        }
        w.put("metrics.peaks", peaks);
        w.put("metrics.nrises", nrises);
        w.put("metrics.rises", rises);
    }
    void load(const StateReader& r) {
        std::vector<double> peaks;
        std::vector<std::uint64_t> nrises;
        std::vector<std::pair<double, double>> rises;
        r.get("metrics.peaks", peaks);
        r.get("metrics.nrises", nrises);
        r.get("metrics.rises", rises);
        r.expect_size("metrics.nrises", nrises, per_.size());
        r.expect_size("metrics.peaks", peaks, 3 * per_.size());
        std::size_t k = 0;
        for (std::size_t s = 0; s < per_.size(); ++s) {
            auto& m = per_[s];
            m.peak_force = peaks[3 * s];
            m.peak_time = peaks[3 * s + 1];
            m.max_deformation = peaks[3 * s + 2];
            if (k + nrises[s] > rises.size())
                r.fail("metrics.rises", "is shorter than metrics.nrises says");
            m.rises.assign(rises.begin() + long(k), rises.begin() + long(k + nrises[s]));
            k += nrises[s];
        }
    }

private:
    struct Pair {
        int a, b;
        Vec3d d0; ///< b's centre in a's body frame at t = 0
    };
    struct PerStructure {
        double plane = 0; ///< flow . x of the structure's most upstream point
        double peak_force = 0, peak_time = 0, max_deformation = 0;
        std::vector<std::pair<double, double>> rises; ///< (t, |F|) at each new high of |F|
        std::vector<Pair> pairs;
    };

    std::vector<PerStructure> per_;
    std::size_t initial_fluid_ = 0;
};

} // namespace sabo
