// Gauges declared in the case ([[probe]]), sampled between steps into probes.csv:
// height (free-surface elevation over a point), pressure and velocity (kernel-interpolated at a
// point), front (farthest fluid particle near the floor along an axis), profile (mean fluid
// velocity component in bins along an axis, e.g. across a channel), force (the fluid's force on
// a structure of the blocks module, read from its shared BlockSystem).
#include "blocks/block_system.hpp"
#include "module/registry.hpp"
#include "neighbor/kernel.hpp"
#include "runtime/simulation.hpp"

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
        return "gauges: height, pressure, velocity at points; surge front; velocity profile";
    }

    void configure(Simulation& sim, Section root) override {
        dp_ = sim.param("dp");
        kernel_ = WendlandC2(sim.param("h"));
        mass_ = sim.param("mass");
        for (auto& s : root.tables("probe")) {
            Probe p;
            p.name = s.string("name");
            p.type =
                s.choice("type", {"height", "pressure", "velocity", "front", "profile", "force"});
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
                // A height probe reads the surface over (x, y): its z does not matter.
                const Domain& d = sim.domain();
                for (int a = 0; a < (p.type == "height" ? 2 : 3); ++a)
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
    }

    void sample(Simulation& sim) override {
        if (probes_.empty() || !sim.writes_output())
            return;
        if (!csv_.is_open()) {
            std::vector<std::string> cols{"time_s"};
            for (const auto& p : probes_) {
                if (p.type == "height")
                    cols.push_back(p.name + "_height_m");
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
        const auto pos = st.positions();
        const auto kind = st.kinds();
        const auto rho = st.get<float>(st.id("rho"));
        const auto pr = st.get<float>(st.id("pressure"));
        const auto vel = st.get<Vec3f>(st.id("velocity"));
        const double r2max = kernel_.support() * kernel_.support();
        std::vector<double> row{sim.time()};
        constexpr auto kFluid = static_cast<std::uint8_t>(Kind::fluid);
        for (auto& p : probes_) {
            if (p.type == "profile") {
                // Mean of the velocity component over the fluid particles in each bin (NaN
                // for an empty bin); the maximum kept is the largest bin mean.
                std::vector<double> sum(p.bins, 0.0);
                std::vector<long> cnt(p.bins, 0);
                const double w = (p.to - p.from) / p.bins;
                for (std::size_t i = 0; i < st.size(); ++i) {
                    if (kind[i] != kFluid)
                        continue;
                    const double u = (pos[i][p.axis] - p.from) / w;
                    if (!(u >= 0 && u < p.bins))
                        continue;
                    const auto b = static_cast<std::size_t>(u);
                    sum[b] += vel[i][p.component];
                    ++cnt[b];
                }
                for (int b = 0; b < p.bins; ++b) {
                    row.push_back(cnt[b] ? sum[b] / double(cnt[b]) : NAN);
                    if (cnt[b])
                        p.max_value = std::max(p.max_value, row.back());
                }
                continue;
            }
            if (p.type == "force") {
                // The fluid force of the latest half-step on the structure's blocks.
                Vec3d f = Vec3d::Zero();
                for (std::size_t b = 0; b < blocks_->bodies.size(); ++b)
                    if (blocks_->bodies[b].structure == p.structure_index)
                        f += blocks_->wrench[b].F_fluid;
                for (int c = 0; c < 3; ++c)
                    row.push_back(f[c]);
                p.max_value = std::max(p.max_value, f.norm());
                continue;
            }
            if (p.type == "front") {
                double x = -std::numeric_limits<double>::infinity();
                for (std::size_t i = 0; i < st.size(); ++i)
                    if (kind[i] == kFluid && pos[i][2] - p.floor <= p.contact)
                        x = std::max(x, pos[i][p.axis] + 0.5 * dp_);
                row.push_back(std::isfinite(x) ? x : NAN);
            } else if (p.type == "height") {
                // Highest fluid particle within h horizontally, plus half a particle.
                double z = -std::numeric_limits<double>::infinity();
                const double r2h = kernel_.h * kernel_.h;
                for (std::size_t i = 0; i < st.size(); ++i) {
                    if (kind[i] != kFluid)
                        continue;
                    const double dx = pos[i][0] - p.at[0], dy = pos[i][1] - p.at[1];
                    if (dx * dx + dy * dy < r2h)
                        z = std::max(z, pos[i][2] + 0.5 * dp_);
                }
                row.push_back(std::isfinite(z) ? z : NAN);
            } else {
                // Shepard interpolation over fluid particles: sum f_j W V_j / sum W V_j.
                double wsum = 0, psum = 0;
                Vec3d vsum = Vec3d::Zero();
                for (std::size_t i = 0; i < st.size(); ++i) {
                    if (kind[i] != kFluid)
                        continue;
                    const double r2 = (pos[i] - p.at).squaredNorm();
                    if (r2 >= r2max)
                        continue;
                    const double wv = kernel_.w(std::sqrt(r2)) * mass_ / rho[i];
                    wsum += wv;
                    psum += wv * pr[i];
                    vsum += wv * vel[i].cast<double>();
                }
                if (p.type == "pressure") {
                    row.push_back(wsum > 0 ? psum / wsum : NAN);
                } else {
                    for (int c = 0; c < 3; ++c)
                        row.push_back(wsum > 0 ? vsum[c] / wsum : NAN);
                }
            }
            // Velocity probes keep the maximum speed, the others the maximum value.
            const double v = p.type == "velocity"
                                 ? std::sqrt(row[row.size() - 1] * row[row.size() - 1] +
                                             row[row.size() - 2] * row[row.size() - 2] +
                                             row[row.size() - 3] * row[row.size() - 3])
                                 : row.back();
            if (std::isfinite(v))
                p.max_value = std::max(p.max_value, v);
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
    std::vector<Probe> probes_;
    std::map<std::string, std::string> where_; ///< force probes: file:line of their structure key
    const BlockSystem* blocks_ = nullptr;
    CsvWriter csv_;
    WendlandC2 kernel_;
    double dp_ = 0, mass_ = 1;
};

} // namespace

void register_module_probes(Registry& r) {
    r.add("probes", [] { return std::make_unique<ProbesModule>(); });
}

} // namespace sabo
