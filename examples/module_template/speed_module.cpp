// The template module: a case key ([speed] scale), a field (`speed`, written to the snapshots),
// a node of the step graph (`speed.compute`, after the forces, in both half-steps) and a run.json
// metric (`max_speed`). Everything a node touches is declared, so the engine orders it in the
// graph and the checked build holds it to that.
#include "speed_kernel.hpp"

#include "module/registry.hpp"
#include "runtime/simulation.hpp"

#include <algorithm>

namespace {

class SpeedModule final : public sabo::Module {
public:
    std::string name() const override { return "speed"; }
    std::string description() const override {
        return "template module: the fluid's speed (times [speed] scale) as a field";
    }
    /// Reads [speed] scale (default 1). Unknown keys in [speed] are errors, like any module's.
    void configure(sabo::Simulation&, sabo::Section root) override {
        scale_ = root.table("speed").number("scale", sabo::Range::gt(0).because("factor"), 1.0);
    }
    void declare(sabo::Declarations& d) override {
        vel_ = d.field("velocity", {.type = sabo::FieldType::vec3f, .state = true, .output = true});
        speed_ = d.field("speed", {.type = sabo::FieldType::f32,
                                   .kinds = sabo::kind_bit(sabo::Kind::fluid),
                                   .output = true});
        kind_ = d.store().kind_field();
        d.node("compute", sabo::stage::kReduce)
            .reads(sabo::field_res("velocity"))
            .reads(sabo::field_res("kind"))
            .writes(sabo::field_res("speed"))
            .body = [this](sabo::NodeContext& c) {
            const double top =
                speed_template::speeds(c.read<std::uint8_t>(kind_), c.read<sabo::Vec3f>(vel_),
                                       scale_, c.write<float>(speed_));
            max_ = std::max(max_, top); // this node's own state: no other node reads it
        };
    }
    void report(const sabo::Simulation&, toml::table& m) override { m.insert("max_speed", max_); }
    void save_state(const sabo::Simulation&, sabo::StateWriter& w) const override {
        w.put("max", max_);
    }
    void load_state(sabo::Simulation&, const sabo::StateReader& r) override { r.get("max", max_); }

private:
    sabo::FieldId vel_ = 0, speed_ = 0, kind_ = 0;
    double scale_ = 1, max_ = 0;
};

} // namespace

// The two entry points `sabo --plugin` looks for.
extern "C" int sabo_plugin_abi() {
    return sabo::kPluginAbi;
}
extern "C" void sabo_plugin_register(sabo::Registry* r) {
    r->add("speed", [] { return std::make_unique<SpeedModule>(); });
}
