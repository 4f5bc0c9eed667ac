// Gauges declared in the case ([[probe]]), sampled between steps into probes.csv: height (the
// water level over a point, where the fluid fraction falls to 0.5), top (the highest fluid
// particle over it), pressure and velocity (kernel-interpolated at a point), front (farthest
// fluid particle near the floor along an axis), profile (mean fluid velocity component in bins
// along an axis, e.g. across a channel), force (the fluid's force on a structure of the blocks
// module, read from its shared BlockSystem). The measurements are in gauges.hpp.
#include "blocks/block_system.hpp"
#include "module/registry.hpp"
#include "neighbor/kernel.hpp"
#include "probes/gauges.hpp"
#include "runtime/simulation.hpp"

#include <tbb/parallel_for.h>

#include <cstdio>
#include <map>

namespace sabo {
namespace {

struct Probe {
    std::string name, type;
    Vec3d at = Vec3d::Zero();
    int axis = 0;
    double floor = 0, contact = 0;
    int component = 0;       // profile: velocity component
    double from = 0, to = 0; // profile: binned range on `axis`
    int bins = 0;
    std::string structure; // force: its name, and its index once resolved
    int structure_index = -1;
    double max_value = -std::numeric_limits<double>::infinity();
};

class ProbesModule final : public Module {
public:
    std::string name() const override { return "probes"; }
    /// Reads the sph module's parameters (dp, h, ...) in configure().
    std::vector<std::string> dependencies() const override { return {"sph"}; }
    std::string description() const override {
        return "gauges: water level (height) and highest particle (top) over a point, pressure, "
               "velocity at points; surge front; velocity profile; force on a structure";
    }

    void configure(Simulation& sim, Section root) override {
        dp_ = sim.param("dp");
        kernel_ = WendlandC2(sim.param("h"));
        mass_ = sim.param("mass");
        for (auto& s : root.tables("probe")) {
            Probe p;
            p.name = s.string("name");
            p.type = s.choice(
                "type", {"height", "top", "pressure", "velocity", "front", "profile", "force"});
            if (p.type == "profile") {
                p.axis = s.choice("axis", {"x", "y", "z"}, "z")[0] - 'x';
                p.component = s.choice("component", {"x", "y", "z"}, "x")[0] - 'x';
                p.from = s.number("from", Range::any().because("m"));
                p.to = s.number("to", Range::any().because("m"));
                if (!(p.to > p.from))
                    s.fail("to", "must be greater than 'from'");
                p.bins = static_cast<int>(s.integer("bins", Range::ge(1).le(100000)));
            } else if (p.type == "force") {
                p.structure = s.string("structure");
                where_[p.name] = s.where("structure");
            } else if (p.type == "front") {
                const auto ax = s.choice("axis", {"x", "y", "z"}, "x");
                p.axis = ax[0] - 'x';
                p.floor = s.number("floor", Range::any().because("m"), sim.domain().lo[2]);
                p.contact = s.number("contact", Range::gt(0).because("m"), 2 * dp_);
            } else {
                p.at = s.vec3("position");
                // Height and top probes read the vertical through (x, y); a height probe's z is
                // the base its scan starts from, which may lie below the domain (under terrain).
                const bool line = p.type == "height" || p.type == "top";
                const Domain& d = sim.domain();
                if (line && d.periodic[2])
                    s.fail("type", "'" + p.type +
                                       "' reads a vertical line, which needs a closed z axis "
                                       "(domain.periodic)");
                for (int a = 0; a < (line ? 2 : 3); ++a)
                    if (!d.periodic[a] && !(p.at[a] >= d.lo[a] && p.at[a] <= d.hi[a]))
                        s.fail("position",
                               std::string("lies outside the domain along ") + "xyz"[a]);
            }
            for (const auto& q : probes_)
                if (q.name == p.name)
                    s.fail("name", "'" + p.name + "' is used by another probe");
            probes_.push_back(p);
        }
    }

    void initialize(Simulation& sim) override {
        // Structures exist once every module is configured, whatever the order of the modules.
        for (auto& p : probes_)
            if (p.type == "force") {
                const auto& sys = sim.shared<BlockSystem>("blocks");
                p.structure_index = sys.find(p.structure);
                if (p.structure_index < 0)
                    throw Error(
                        where_[p.name] + ": probe '" + p.name + "' names structure '" +
                        p.structure +
                        "', which is no [[structure]] (force probes need the blocks module)");
                blocks_ = &sys;
            }
        for (const auto& p : probes_)
            needs_cells_ |= p.type != "force";
        // The gauges look one cell around a point or line for particles within 2h of it.
        if (needs_cells_ && sim.grid().radius() < kernel_.support())
            throw Error("probes: the cell list's radius " + std::to_string(sim.grid().radius()) +
                        " m is below the kernel's support " + std::to_string(kernel_.support()) +
                        " m (the sph module sets it)");
    }

    void sample(Simulation& sim) override {
        if (probes_.empty() || !sim.writes_output())
            return;
        if (!csv_.is_open()) {
            std::vector<std::string> cols{"time_s"};
            for (const auto& p : probes_) {
                if (p.type == "height")
                    cols.push_back(p.name + "_height_m");
                if (p.type == "top")
                    cols.push_back(p.name + "_top_m");
                if (p.type == "pressure")
                    cols.push_back(p.name + "_pressure_Pa");
                if (p.type == "front")
                    cols.push_back(p.name + "_front_m");
                if (p.type == "velocity")
                    for (const char* c : {"_vx_m_s", "_vy_m_s", "_vz_m_s"})
                        cols.push_back(p.name + c);
                if (p.type == "force")
                    for (const char* c : {"_fx_N", "_fy_N", "_fz_N"})
                        cols.push_back(p.name + c);
                if (p.type == "profile")
                    for (int b = 0; b < p.bins; ++b) {
                        // <name>_<axis><bin centre>_m_s, e.g. u_z-0.048750_m_s
                        char c[64];
                        std::snprintf(c, sizeof c, "_%c%+.6f_m_s", "xyz"[p.axis],
                                      p.from + (b + 0.5) * (p.to - p.from) / p.bins);
                        cols.push_back(p.name + c);
                    }
            }
            csv_ = CsvWriter(sim.out_dir() / "probes.csv", cols, 9, sim.resumed_at());
        }
        const auto& st = sim.store();
        // Between steps the engine's cell list is not the particles' list: the corrector's
        // cells.bin binned the half-step positions r^{n+1/2} (the step then moved every fluid
        // particle on to r^{n+1}), before its exclude node marked the particles it excluded,
        // which are still in fluid slots; at t = 0 no step has binned anything yet. So the
        // probes have the current positions and kinds binned here (Simulation::rebin_cells), a
        // counting sort of the cost of cells.bin once a sample interval; the steps see what
        // they would have seen.
        const CellList& cl = needs_cells_ ? sim.rebin_cells() : sim.cells();
        const gauges::Particles parts{st.positions(), st.get<float>(st.id("rho")),
                                      st.get<float>(st.id("pressure")),
                                      st.get<Vec3f>(st.id("velocity")), mass_};
        // Each probe fills its own values (the slow ones, front and profile, are parallel
        // inside); the row and the maxima are then made in probe order.
        std::vector<std::vector<double>> values(probes_.size());
        tbb::parallel_for(std::size_t(0), probes_.size(),
                          [&](std::size_t k) { values[k] = measure(probes_[k], cl, parts); });
        std::vector<double> row{sim.time()};
        for (std::size_t k = 0; k < probes_.size(); ++k) {
            Probe& p = probes_[k];
            const std::vector<double>& v = values[k];
            row.insert(row.end(), v.begin(), v.end());
            // The maximum kept: of the value, of the speed for a velocity probe, of |F| for a
            // force probe, of the bin means for a profile.
            double m = -std::numeric_limits<double>::infinity();
            if (p.type == "velocity")
                m = std::sqrt(v[2] * v[2] + v[1] * v[1] + v[0] * v[0]);
            else if (p.type == "force")
                m = Vec3d(v[0], v[1], v[2]).norm();
            else
                for (double x : v)
                    if (std::isfinite(x))
                        m = std::max(m, x);
            if (std::isfinite(m))
                p.max_value = std::max(p.max_value, m);
        }
        csv_.row(row);
    }

    void save_state(const Simulation&, StateWriter& w) const override {
        std::vector<double> maxima;
        for (const auto& p : probes_)
            maxima.push_back(p.max_value);
        w.put("max_values", maxima);
    }

    void load_state(Simulation&, const StateReader& r) override {
        std::vector<double> maxima;
        r.get("max_values", maxima);
        r.expect_size("max_values", maxima, probes_.size());
        for (std::size_t i = 0; i < probes_.size(); ++i)
            probes_[i].max_value = maxima[i];
    }

    void report(const Simulation&, toml::table& m) override {
        if (probes_.empty())
            return;
        toml::table t;
        for (const auto& p : probes_)
            if (std::isfinite(p.max_value))
                t.insert(p.name + "_max", p.max_value);
        m.insert("probes", std::move(t));
    }

private:
    /// One probe's values, in its probes.csv columns' order.
    std::vector<double> measure(const Probe& p, const CellList& cl,
                                const gauges::Particles& parts) const {
        if (p.type == "height")
            return {gauges::level(cl, parts, kernel_, dp_, p.at[0], p.at[1], p.at[2])};
        if (p.type == "top")
            // Within h horizontally, plus half a particle: the height probe before the level.
            return {gauges::top(cl, parts, p.at[0], p.at[1], kernel_.h, 0.5 * dp_)};
        if (p.type == "front")
            return {gauges::front(cl, parts, p.axis, p.floor, p.contact, 0.5 * dp_)};
        if (p.type == "profile")
            return gauges::profile(cl, parts, p.axis, p.component, p.from, p.to, p.bins);
        if (p.type == "force") {
            // The fluid force of the latest half-step on the structure's blocks.
            Vec3d f = Vec3d::Zero();
            for (std::size_t b = 0; b < blocks_->bodies.size(); ++b)
                if (blocks_->bodies[b].structure == p.structure_index)
                    f += blocks_->wrench[b].F_fluid;
            return {f[0], f[1], f[2]};
        }
        // Shepard interpolation over fluid particles: sum f_j W V_j / sum W V_j.
        const gauges::PointSums s = gauges::shepard(cl, parts, kernel_, p.at);
        const double nan = std::numeric_limits<double>::quiet_NaN();
        if (p.type == "pressure")
            return {s.weight > 0 ? s.pressure / s.weight : nan};
        std::vector<double> v(3, nan);
        if (s.weight > 0)
            for (int c = 0; c < 3; ++c)
                v[c] = s.velocity[c] / s.weight;
        return v;
    }

    std::vector<Probe> probes_;
    std::map<std::string, std::string> where_; ///< force probes: file:line of their structure key
    const BlockSystem* blocks_ = nullptr;
    CsvWriter csv_;
    WendlandC2 kernel_;
    double dp_ = 0, mass_ = 1;
    bool needs_cells_ = false; ///< a probe other than force reads particles
};

} // namespace

void register_module_probes(Registry& r) {
    r.add("probes", [] { return std::make_unique<ProbesModule>(); });
}

} // namespace sabo
